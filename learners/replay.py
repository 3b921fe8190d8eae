"""One way to run a replay stage (Algorithms 2 and 3), whatever compiles it.

``kernel_for(points, n_actions)`` returns a ``ReplayKernel``: the C kernel built for this approximator's
shape (``learners.native``) when a compiler works, else the numba kernel (``learners._replay``), which takes
any shape (and the only one with circular features). Each runs the paper's two orders (random samples,
trajectories in causal order) and the two of its Section V: trajectories backward, and prioritized by |δ|. Both read one ``ReplayData`` bundle — D's arrays, the step sizes, the temporal difference and
the grid — and update θ in place in one layout (``to_layout``: the last grid axis padded to
``theta_stride``), so the caller never knows which one runs. They give the same θ to rounding
(tests/learners check both against the numpy reference).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from learners import _replay, native
from learners.memory import SampleMemory
from learners.rbf import Approximator, theta_stride

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class ReplayData:
    """What a replay stage reads, as stable-baselines3's buffers hand ``ReplayBufferSamples`` over."""

    x: FloatArray
    """States x_k of the stored samples, (n, D)."""
    x_next: FloatArray
    """Next states x_{k+1}, (n, D)."""
    u_index: IntArray
    """Index of the applied action u_k in the action set, (n,)."""
    u_next_index: IntArray
    """Index of the action taken at x_{k+1} (SARSA's u′), (n,)."""
    r: FloatArray
    """Rewards r_{k+1}, (n,)."""
    terminal: NDArray[np.bool_]
    """Whether x_{k+1} ended the trial (no bootstrap), (n,)."""
    traj_start: IntArray
    """First sample of each stored trajectory (Algorithm 3), (L,)."""
    traj_len: IntArray
    """Samples in each stored trajectory, (L,)."""
    alpha: float
    """Learning rate α."""
    gamma: float
    """Discount factor γ."""
    sarsa: bool
    """SARSA's temporal difference (the next action taken) instead of Q-learning's max."""
    low: FloatArray
    """The grid's first centre per axis."""
    spacing: FloatArray
    """The grid step per axis (the paper's RBF radius at κ = 1)."""
    counts: IntArray
    """Centres per axis."""
    kappa: FloatArray
    """Sharpness per axis."""
    period: FloatArray
    """Per axis, the period in grid steps of a circular axis, 0 where it does not wrap."""

    @classmethod
    def of(
        cls, memory: SampleMemory, approx: Approximator, *, alpha: float, gamma: float, sarsa: bool
    ) -> ReplayData:
        n, L = memory.size, memory.n_traj
        return cls(
            memory.x[:n],
            memory.x_next[:n],
            memory.u_index[:n],
            memory.u_next_index[:n],
            memory.r[:n],
            memory.terminal[:n],
            memory.traj_start[:L],
            memory.traj_len[:L],
            alpha,
            gamma,
            sarsa,
            *approx.kernel_grid,
        )


def to_layout(theta: FloatArray, points: tuple[int, ...]) -> FloatArray:
    """Canonical θ (M, Π points) → a new (M, Π points[:-1], theta_stride) array, zero padded."""
    m, last = theta.shape[0], points[-1]
    out = np.zeros((m, theta.shape[1] // last, theta_stride(points)))
    out[:, :, :last] = theta.reshape(m, -1, last)
    return out


def from_layout(th: FloatArray, points: tuple[int, ...]) -> FloatArray:
    """The kernels' layout back to canonical θ (M, Π points)."""
    m = th.shape[0]
    return np.ascontiguousarray(th[:, :, : points[-1]]).reshape(m, -1)


@dataclass(frozen=True)
class PriorityRule:
    """How prioritized replay draws and weighs (Schaul et al. 2016, proportional variant)."""

    exponent: float
    """ω: a sample is drawn with probability ∝ (|δ| + floor)^ω (0 = uniform)."""
    correction: float
    """β: importance weight (p_min / p_s)^β on each update (0 = none, 1 = full correction)."""
    sweep: bool
    """After an update, refresh the priority of the sample that led into its state (prioritized sweeping)."""


def mean_weight(priorities: FloatArray, correction: float) -> float:
    """E_P[(p_min / p_s)^β] with P(s) = p_s / Σp: the mean of the max-normalised importance weights under
    the sampling distribution. Dividing α by it keeps the expected step at α (1 for β = 0)."""
    p = np.asarray(priorities, np.float64)
    if correction == 0.0 or p.size == 0:
        return 1.0
    return float(np.sum(p / p.sum() * (p.min() / p) ** correction))


@dataclass
class PriorityTrees:
    """Sum and min trees over the samples' priorities (leaves from ``len // 2``, root at 1), updated in place
    by a prioritized stage; built afresh from the current θ at each stage's start."""

    sums: FloatArray
    mins: FloatArray

    @classmethod
    def of(cls, priorities: FloatArray) -> PriorityTrees:
        return cls(*_replay.priority_trees(np.ascontiguousarray(priorities, np.float64)))

    def probabilities(self, n: int) -> FloatArray:
        """P(s) of the first n samples (for tests and displays)."""
        cap = self.sums.shape[0] // 2
        return np.asarray(self.sums[cap : cap + n] / self.sums[1])


class ReplayKernel(Protocol):
    """A replay stage on θ in ``to_layout``, updated in place; each returns the mean |δ| of its updates."""

    def replay_samples(self, th: FloatArray, order: IntArray, data: ReplayData) -> float:
        """Algorithm 2: one update per entry of ``order`` (sample indices)."""
        ...

    def replay_trajectories(
        self, th: FloatArray, traj_order: IntArray, data: ReplayData, *, backward: bool = False
    ) -> float:
        """Algorithm 3: each trajectory of ``traj_order`` replayed from its first sample to its last — or,
        ``backward``, from its last to its first."""
        ...

    def priorities(self, th: FloatArray, data: ReplayData, exponent: float) -> FloatArray:
        """(|δ_s| + floor)^ω of every stored sample under θ."""
        ...

    def replay_prioritized(
        self, th: FloatArray, draws: FloatArray, trees: PriorityTrees, data: ReplayData, rule: PriorityRule
    ) -> float:
        """One prioritized update per uniform draw in [0, 1) of ``draws``; ``trees`` updated in place."""
        ...


class NumbaReplay:
    """``learners._replay``: any shape, compiled by numba; the path without a C compiler."""

    def replay_samples(self, th: FloatArray, order: IntArray, data: ReplayData) -> float:
        return float(_replay.replay_samples(th, order, *_arguments(data)))

    def replay_trajectories(
        self, th: FloatArray, traj_order: IntArray, data: ReplayData, *, backward: bool = False
    ) -> float:
        return float(
            _replay.replay_trajectories(
                th, traj_order, data.traj_start, data.traj_len, *_arguments(data, backward)
            )
        )

    def priorities(self, th: FloatArray, data: ReplayData, exponent: float) -> FloatArray:
        d = data
        return np.asarray(
            _replay.initial_priorities(
                th,
                d.x,
                d.x_next,
                d.u_index,
                d.u_next_index,
                d.r,
                d.terminal,
                d.gamma,
                d.sarsa,
                d.low,
                d.spacing,
                d.counts,
                d.kappa,
                d.period,
                exponent,
            )
        )

    def replay_prioritized(
        self, th: FloatArray, draws: FloatArray, trees: PriorityTrees, data: ReplayData, rule: PriorityRule
    ) -> float:
        return float(
            _replay.replay_prioritized(
                th,
                draws,
                trees.sums,
                trees.mins,
                *_arguments(data, rule.exponent, rule.correction, rule.sweep),
            )
        )


def _arguments(d: ReplayData, *after: Any) -> tuple[Any, ...]:
    """The bundle in the numba kernels' argument order (numba takes arrays and scalars, not objects), then
    ``after``."""
    return (
        d.x,
        d.x_next,
        d.u_index,
        d.u_next_index,
        d.r,
        d.terminal,
        d.alpha,
        d.gamma,
        d.sarsa,
        d.low,
        d.spacing,
        d.counts,
        d.kappa,
        d.period,
        *after,
    )


def kernel_for(points: tuple[int, ...], n_actions: int, *, circular: bool = False) -> ReplayKernel:
    """The fastest kernel for this shape: C where it builds (``learners.native``), numba otherwise — and
    for circular features, which only the numba kernels form."""
    compiled = None if circular else native.kernel_for(points, n_actions)
    return compiled if compiled is not None else NumbaReplay()

"""One way to run a replay stage (Algorithms 2 and 3), whatever compiles it.

``kernel_for(points, n_actions)`` returns a ``ReplayKernel``: the C kernel built for this approximator's
shape (``learners.native``) when a compiler works, else the numba kernel (``learners._replay``), which takes
any shape. Both read one ``ReplayData`` bundle — D's arrays, the step sizes, the temporal difference and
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


class ReplayKernel(Protocol):
    """A replay stage on θ in ``to_layout``, updated in place; each returns the mean |δ| of its updates."""

    def replay_samples(self, th: FloatArray, order: IntArray, data: ReplayData) -> float:
        """Algorithm 2: one update per entry of ``order`` (sample indices)."""
        ...

    def replay_trajectories(self, th: FloatArray, traj_order: IntArray, data: ReplayData) -> float:
        """Algorithm 3: each trajectory of ``traj_order`` replayed from its first sample to its last."""
        ...


class NumbaReplay:
    """``learners._replay``: any shape, compiled by numba; the path without a C compiler."""

    def replay_samples(self, th: FloatArray, order: IntArray, data: ReplayData) -> float:
        return float(_replay.replay_samples(th, order, *_arguments(data)))

    def replay_trajectories(self, th: FloatArray, traj_order: IntArray, data: ReplayData) -> float:
        return float(
            _replay.replay_trajectories(th, traj_order, data.traj_start, data.traj_len, *_arguments(data))
        )


def _arguments(d: ReplayData) -> tuple[Any, ...]:
    """The bundle in the numba kernels' argument order (numba takes arrays and scalars, not objects)."""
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
    )


def kernel_for(points: tuple[int, ...], n_actions: int) -> ReplayKernel:
    """The fastest kernel for this shape: C where it builds (``learners.native``), numba otherwise."""
    compiled = native.kernel_for(points, n_actions)
    return compiled if compiled is not None else NumbaReplay()

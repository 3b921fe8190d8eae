"""The sample database D of Algorithm 1 as contiguous, growing arrays.

Each sample is (k, l, τ, x, u, x′, r) plus what replay needs: the index of u in the action set, the index
of the action taken at x′ (for SARSA) and whether x′ ended the trial. Features are formed from x and x′ on
the fly by the kernels, so D stays small enough to be replayed from cache.
Trajectories are contiguous runs of samples; ``traj_start``/``traj_len`` index them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _grow(a: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((n, *a.shape[1:]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


@dataclass
class Trajectory:
    """One collected trajectory, as handed to whoever stores it."""

    l: int
    first_k: int
    x: FloatArray
    u: FloatArray
    u_index: IntArray
    x_next: FloatArray
    r: FloatArray
    u_next_index: IntArray
    terminal: NDArray[np.bool_] | None = None
    outcome: str | None = None
    guided_steps: int = 0
    timing: dict[str, Any] | None = None
    """Timing statistics of a real-time rig trial (latency, jitter, missed deadlines)."""
    fault: str | None = None
    """Why the trial is not learned from (a rig went safe or its watchdog fired), or None."""
    applied_differs: NDArray[np.bool_] | None = None
    """Per sample, whether the plant applied another action than the one sent; None where the plant does
    not report what it applied (simulators, protocol-1 rigs)."""
    broken: NDArray[np.bool_] | None = None
    """Per sample, whether the transition was not one sampling period (a rig's state missed, its period
    off): stored, but kept out of the replay set. None: every one was."""

    @property
    def length(self) -> int:
        return int(self.r.shape[0])


@dataclass
class SampleMemory:
    state_dim: int
    action_dim: int
    capacity: int = 4096
    size: int = 0
    n_traj: int = 0
    k: IntArray = field(init=False)
    l: IntArray = field(init=False)
    tau: IntArray = field(init=False)
    x: FloatArray = field(init=False)
    u: FloatArray = field(init=False)
    u_index: IntArray = field(init=False)
    x_next: FloatArray = field(init=False)
    r: FloatArray = field(init=False)
    u_next_index: IntArray = field(init=False)
    terminal: NDArray[np.bool_] = field(init=False)
    traj_start: IntArray = field(init=False)
    traj_len: IntArray = field(init=False)

    def __post_init__(self) -> None:
        c = self.capacity
        self.k = np.zeros(c, np.int64)
        self.l = np.zeros(c, np.int64)
        self.tau = np.zeros(c, np.int64)
        self.x = np.zeros((c, self.state_dim))
        self.u = np.zeros((c, self.action_dim))
        self.u_index = np.zeros(c, np.int64)
        self.x_next = np.zeros((c, self.state_dim))
        self.r = np.zeros(c)
        self.u_next_index = np.zeros(c, np.int64)
        self.terminal = np.zeros(c, np.bool_)
        self.traj_start = np.zeros(64, np.int64)
        self.traj_len = np.zeros(64, np.int64)

    FIELDS = ("k", "l", "tau", "x", "u", "u_index", "x_next", "r", "u_next_index", "terminal")

    def _ensure(self, extra: int) -> None:
        need = self.size + extra
        if need > self.capacity:
            cap = max(need, 2 * self.capacity)
            for name in self.FIELDS:
                setattr(self, name, _grow(getattr(self, name), cap))
            self.capacity = cap
        if self.n_traj + 1 > self.traj_start.shape[0]:
            self.traj_start = _grow(self.traj_start, 2 * self.traj_start.shape[0])
            self.traj_len = _grow(self.traj_len, 2 * self.traj_len.shape[0])

    def add(self, traj: Trajectory) -> None:
        """The trajectory's samples join the replay set, but for its broken transitions (a sample that is not
        one sampling period is no example of x_{k+1} = f(x_k, u_k))."""
        keep = np.arange(traj.length) if traj.broken is None else np.flatnonzero(~traj.broken)
        n = int(keep.shape[0])
        self._ensure(n)
        s = slice(self.size, self.size + n)
        self.k[s] = traj.first_k + keep
        self.l[s] = traj.l
        self.tau[s] = keep
        self.x[s] = traj.x[keep]
        self.u[s] = traj.u[keep]
        self.u_index[s] = traj.u_index[keep]
        self.x_next[s] = traj.x_next[keep]
        self.r[s] = traj.r[keep]
        self.u_next_index[s] = traj.u_next_index[keep]
        self.terminal[s] = False if traj.terminal is None else traj.terminal[keep]
        self.traj_start[self.n_traj] = self.size
        self.traj_len[self.n_traj] = n
        self.n_traj += 1
        self.size += n

    def drop_oldest(self, n_traj: int) -> int:
        """Remove the first n_traj trajectories, compacting the arrays. Returns the samples removed."""
        n_traj = min(n_traj, self.n_traj)
        if n_traj <= 0:
            return 0
        cut = int(self.traj_start[n_traj]) if n_traj < self.n_traj else self.size
        keep = self.size - cut
        for name in self.FIELDS:
            arr = getattr(self, name)
            arr[:keep] = arr[cut : self.size].copy()
        self.size = keep
        remaining = self.n_traj - n_traj
        self.traj_start[:remaining] = self.traj_start[n_traj : self.n_traj] - cut
        self.traj_len[:remaining] = self.traj_len[n_traj : self.n_traj]
        self.n_traj = remaining
        return cut

    def replace_front(self, n_samples: int, block: dict[str, np.ndarray]) -> None:
        """Replace the first n_samples (whole trajectories) by one block of samples (e.g. prototypes)."""
        m = int(block["r"].shape[0])
        first_traj = int(np.searchsorted(self.traj_start[: self.n_traj], n_samples))
        self.drop_oldest(first_traj)
        self._ensure(m)
        for name in self.FIELDS:
            arr = getattr(self, name)
            arr[m : m + self.size] = arr[: self.size].copy()
            arr[:m] = block[name]
        self.traj_start[1 : self.n_traj + 1] = self.traj_start[: self.n_traj] + m
        self.traj_len[1 : self.n_traj + 1] = self.traj_len[: self.n_traj].copy()
        self.traj_start[0], self.traj_len[0] = 0, m
        self.n_traj += 1
        self.size += m

    def view(self) -> dict[str, np.ndarray]:
        """The filled part of every array (no copies)."""
        n = self.size
        return {
            "k": self.k[:n],
            "l": self.l[:n],
            "tau": self.tau[:n],
            "x": self.x[:n],
            "u": self.u[:n],
            "u_index": self.u_index[:n],
            "x_next": self.x_next[:n],
            "r": self.r[:n],
            "u_next_index": self.u_next_index[:n],
            "terminal": self.terminal[:n],
        }

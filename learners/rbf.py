"""Normalized Gaussian RBFs on an equidistant grid, replicated per discrete action (paper IV-A1).

φ̄_i(x) = exp(−Σ_d ((x_d − c_{i,d}) / b_d)²) / Σ_j exp(−Σ_d ((x_d − c_{j,d}) / b_d)²), with b_d the grid step.

The Gaussians are separable and so is their normaliser (Σ_j Π_d g_d = Π_d Σ_j g_d), so
φ̄(x) = ⊗_d ĝ_d(x_d) with ĝ_d the per-axis Gaussians divided by their sum. A sample is therefore stored
as Σ_d P_d per-axis *factors* (22 numbers for the pendulum) instead of Π_d P_d features (121): the replay
kernels rebuild φ̄ from them exactly, without an exponential.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from plants.spec import PlantSpec

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RBFGrid:
    """Centres and widths of the grid; ``points[d]`` centres from ``low[d]`` to ``high[d]`` inclusive."""

    low: FloatArray
    high: FloatArray
    points: tuple[int, ...]

    @classmethod
    def for_spec(cls, spec: PlantSpec, points: tuple[int, ...] | None = None) -> RBFGrid:
        points = tuple(points if points is not None else spec.rbf_points)
        if len(points) != spec.state_dim or any(p < 2 for p in points):
            raise ValueError(f"rbf_points: need {spec.state_dim} values ≥ 2, got {list(points)}")
        return cls(spec.state_low.copy(), spec.state_high.copy(), points)

    @property
    def n_state_features(self) -> int:
        return int(np.prod(self.points))

    @property
    def max_points(self) -> int:
        return max(self.points)

    @property
    def factor_width(self) -> int:
        """Row length of a factor array: the largest axis, zero-padded to a multiple of 4."""
        return -(-self.max_points // 4) * 4

    def centers(self) -> FloatArray:
        """(D, max_points) centres; unused slots are NaN."""
        out = np.full((len(self.points), self.max_points), np.nan)
        for d, p in enumerate(self.points):
            out[d, :p] = np.linspace(self.low[d], self.high[d], p)
        return out

    def widths(self) -> FloatArray:
        return np.array([(self.high[d] - self.low[d]) / (p - 1) for d, p in enumerate(self.points)])

    def counts(self) -> NDArray[np.int64]:
        return np.array(self.points, dtype=np.int64)


@numba.njit(cache=True)
def factors_into(
    x: np.ndarray, centers: np.ndarray, widths: np.ndarray, counts: np.ndarray, out: np.ndarray
) -> None:
    """Per-axis normalised Gaussians of x into ``out`` (D, max_points)."""
    for d in range(counts.shape[0]):
        total = 0.0
        for i in range(counts[d]):
            z = (x[d] - centers[d, i]) / widths[d]
            g = np.exp(-z * z)
            out[d, i] = g
            total += g
        for i in range(counts[d]):
            out[d, i] /= total
        for i in range(counts[d], out.shape[1]):
            out[d, i] = 0.0


@numba.njit(cache=True)
def expand_into(f: np.ndarray, counts: np.ndarray, phi: np.ndarray) -> None:
    """Dense φ̄ (Π_d P_d, first axis slowest) from per-axis factors, by repeated outer products."""
    size = 1
    phi[0] = 1.0
    for d in range(counts.shape[0]):
        p = counts[d]
        # fill backwards so the previous block is read before it is overwritten
        for a in range(size - 1, -1, -1):
            base = phi[a]
            for i in range(p - 1, -1, -1):
                phi[a * p + i] = base * f[d, i]
        size *= p


@numba.njit(cache=True)
def q_values_into(theta: np.ndarray, phi: np.ndarray, out: np.ndarray) -> None:
    """Q(x, u) = θ_uᵀ φ̄(x) for every discrete action u (θ has shape (M, P))."""
    for u in range(theta.shape[0]):
        acc = 0.0
        for i in range(phi.shape[0]):
            acc += theta[u, i] * phi[i]
        out[u] = acc


@numba.njit(cache=True)
def greedy(q: np.ndarray) -> int:
    """The first action attaining the max (the toolbox's tie rule)."""
    best = 0
    for u in range(1, q.shape[0]):
        if q[u] > q[best]:
            best = u
    return best


class Approximator:
    """φ(x, u): the grid's φ̄(x) in the block of action u, zeros elsewhere; θ has shape (M, P)."""

    def __init__(self, grid: RBFGrid, n_actions: int) -> None:
        self.grid = grid
        self.n_actions = n_actions
        self.centers = grid.centers()
        self.widths = grid.widths()
        self.counts = grid.counts()
        self._f = np.zeros((len(grid.points), grid.factor_width))
        self._phi = np.zeros(grid.n_state_features)
        self._q = np.zeros(n_actions)

    @property
    def n_features(self) -> int:
        return self.n_actions * self.grid.n_state_features

    def zeros(self) -> FloatArray:
        return np.zeros((self.n_actions, self.grid.n_state_features))

    def factors(self, x: FloatArray) -> FloatArray:
        out = np.zeros((len(self.grid.points), self.grid.factor_width))
        factors_into(np.ascontiguousarray(x, dtype=np.float64), self.centers, self.widths, self.counts, out)
        return out

    def features(self, x: FloatArray) -> FloatArray:
        """φ̄(x), dense."""
        phi = np.zeros(self.grid.n_state_features)
        expand_into(self.factors(x), self.counts, phi)
        return phi

    def q_values(self, theta: FloatArray, x: FloatArray) -> FloatArray:
        factors_into(
            np.ascontiguousarray(x, dtype=np.float64), self.centers, self.widths, self.counts, self._f
        )
        expand_into(self._f, self.counts, self._phi)
        q_values_into(theta, self._phi, self._q)
        return self._q.copy()

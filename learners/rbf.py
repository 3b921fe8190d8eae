"""Normalized Gaussian RBFs on an equidistant grid, replicated per discrete action (paper IV-A1).

φ̄_i(x) = exp(−Σ_d ((x_d − c_{i,d}) / b_d)²) / Σ_j exp(−Σ_d ((x_d − c_{j,d}) / b_d)²), with b_d the grid step.

The Gaussians are separable and so is their normaliser (Σ_j Π_d g_d = Π_d Σ_j g_d), so
φ̄(x) = ⊗_d ĝ_d(x_d) with ĝ_d the per-axis Gaussians divided by their sum. A sample is therefore stored
as Σ_d P_d per-axis *factors* (22 numbers for the pendulum) instead of Π_d P_d features (121): the replay
kernels rebuild φ̄ from the state with one exponential per axis (see ``axis_factors``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from plants.spec import PlantSpec

FloatArray = NDArray[np.float64]
_E2 = math.exp(-2.0)


@dataclass(frozen=True)
class RBFGrid:
    """Centres and widths of the grid; ``points[d]`` centres from ``low[d]`` to ``high[d]`` inclusive."""

    low: FloatArray
    high: FloatArray
    points: tuple[int, ...]
    kappa: float = 1.0
    """Sharpness: exp(−κ ((x − c)/step)²); 1 is the paper's radius = grid step."""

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
        """Grid step per axis (the RBF radius b of the paper when κ = 1)."""
        return np.array([(self.high[d] - self.low[d]) / (p - 1) for d, p in enumerate(self.points)])

    def kappas(self) -> FloatArray:
        return np.full(len(self.points), float(self.kappa))

    def counts(self) -> NDArray[np.int64]:
        return np.array(self.points, dtype=np.int64)


@numba.njit(cache=True, fastmath=True, inline="always")
def axis_factors(xd: float, low: float, spacing: float, p: int, kappa: float, out: np.ndarray) -> None:
    """Normalised Gaussians exp(−κ (z − i)²) of one axis at xd (z = (xd − low) / spacing), by the ratio
    recurrence g_{i+1}/g_i = exp(κ (2(z − i) − 1)) from the nearest centre: one exponential per axis,
    relative error ~1e-15. κ = 1 is the paper's radius (= grid step); a large κ makes the grid tabular."""
    z = (xd - low) / spacing
    i0 = min(max(math.floor(z + 0.5), 0), p - 1)
    # exp(−2κ): a constant the compiler folds for κ = 1 when inlined; computed once per call otherwise
    step = _E2 if kappa == 1.0 else math.exp(-2.0 * kappa)
    ratio_up = math.exp(kappa * (2.0 * (z - i0) - 1.0))
    out[i0] = 1.0
    total = 1.0
    g = 1.0
    ratio = ratio_up
    for i in range(i0 + 1, p):
        g *= ratio
        out[i] = g
        total += g
        ratio *= step
    g = 1.0
    ratio = step / ratio_up
    for i in range(i0 - 1, -1, -1):
        g *= ratio
        out[i] = g
        total += g
        ratio *= step
    inv = 1.0 / total
    for i in range(p):
        out[i] *= inv


@numba.njit(cache=True, fastmath=True, inline="always")
def factors_into(
    x: np.ndarray,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    out: np.ndarray,
) -> None:
    """Per-axis normalised Gaussians of x into ``out`` (D, factor_width); unused slots stay zero."""
    for d in range(counts.shape[0]):
        axis_factors(x[d], low[d], spacing[d], counts[d], kappa[d], out[d])


@numba.njit(cache=True, fastmath=True, inline="always")
def rest_weights(f: np.ndarray, counts: np.ndarray, w: np.ndarray) -> None:
    """Outer product of the factors of every axis but the last into w (first axis slowest)."""
    w[0] = 1.0
    size = 1
    for d in range(counts.shape[0] - 1):
        p = counts[d]
        for a in range(size - 1, -1, -1):
            base = w[a]
            for i in range(p - 1, -1, -1):
                w[a * p + i] = base * f[d, i]
        size *= p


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
        self.kappas = grid.kappas()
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
        factors_into(
            np.ascontiguousarray(x, dtype=np.float64),
            self.grid.low,
            self.widths,
            self.counts,
            self.kappas,
            out,
        )
        return out

    def features(self, x: FloatArray) -> FloatArray:
        """φ̄(x), dense."""
        phi = np.zeros(self.grid.n_state_features)
        expand_into(self.factors(x), self.counts, phi)
        return phi

    def q_values(self, theta: FloatArray, x: FloatArray) -> FloatArray:
        factors_into(
            np.ascontiguousarray(x, dtype=np.float64),
            self.grid.low,
            self.widths,
            self.counts,
            self.kappas,
            self._f,
        )
        expand_into(self._f, self.counts, self._phi)
        q_values_into(theta, self._phi, self._q)
        return self._q.copy()

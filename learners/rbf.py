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
IntArray = NDArray[np.int64]
_E2 = math.exp(-2.0)

VECTOR = 4
"""Doubles per SIMD vector the compiled kernels work in (AVX2: 4 × 64 bits)."""


@numba.njit(cache=True)
def vector_padded(n: int) -> int:
    """n rounded up to whole vectors: the row length of every padded array the kernels read (compiled, so
    the numba kernels call it too)."""
    return -(-n // VECTOR) * VECTOR


def theta_stride(points: tuple[int, ...]) -> int:
    """Row length of the last grid axis in the replay kernels' θ layout (``learners.replay.to_layout``):
    padded to whole vectors when that costs at most 10% more work (11 → 12 for the pendulum), else
    unpadded (5 stays 5)."""
    last = points[-1]
    padded = vector_padded(last)
    return padded if padded - last <= 0.1 * last else last


@dataclass(frozen=True)
class RBFGrid:
    """Centres and spacing of the grid; ``points[d]`` centres from ``low[d]`` to ``high[d]`` inclusive — or,
    on a circular axis, ``points[d]`` centres a step apart around the period [low, high), with distances
    measured around the circle (−π and +π are one angle)."""

    low: FloatArray
    high: FloatArray
    points: tuple[int, ...]
    kappa: float = 1.0
    """Sharpness: exp(−κ ((x − c)/step)²); 1 is the paper's radius = grid step."""
    circular: tuple[bool, ...] = ()
    """Per axis: True where the distance to a centre wraps around [low, high) (empty: no axis wraps)."""

    @classmethod
    def for_spec(
        cls, spec: PlantSpec, points: tuple[int, ...] | None = None, *, circular: bool = False
    ) -> RBFGrid:
        """The paper's grid for the plant (or ``points``); ``circular``: the axes the spec marks as wrapping
        angles get circular distances."""
        points = tuple(points if points is not None else spec.rbf_points)
        if len(points) != spec.state_dim or any(p < 2 for p in points):
            raise ValueError(f"rbf_points: need {spec.state_dim} values ≥ 2, got {list(points)}")
        wraps = tuple(bool(w) for w in spec.wraps) if circular else ()
        return cls(spec.state_low.copy(), spec.state_high.copy(), points, circular=wraps)

    def wraps(self, d: int) -> bool:
        return bool(self.circular) and self.circular[d]

    @property
    def n_state_features(self) -> int:
        return int(np.prod(self.points))

    @property
    def max_points(self) -> int:
        return max(self.points)

    @property
    def factor_width(self) -> int:
        """Row length of a factor array: the largest axis, zero-padded to whole vectors."""
        return vector_padded(self.max_points)

    def centers(self) -> FloatArray:
        """(D, max_points) centres; unused slots are NaN."""
        out = np.full((len(self.points), self.max_points), np.nan)
        step = self.spacing()
        for d, p in enumerate(self.points):
            if self.wraps(d):
                out[d, :p] = self.low[d] + step[d] * np.arange(p)
            else:
                out[d, :p] = np.linspace(self.low[d], self.high[d], p)
        return out

    def spacing(self) -> FloatArray:
        """Grid step per axis (the paper's RBF radius when κ = 1): the range over P − 1 steps, or the
        period over P on a circular axis."""
        return np.array(
            [
                (self.high[d] - self.low[d]) / (p if self.wraps(d) else p - 1)
                for d, p in enumerate(self.points)
            ]
        )

    def periods(self) -> FloatArray:
        """Per axis, the period in grid steps (P on a circular axis), 0 where the axis does not wrap."""
        return np.array([float(p) if self.wraps(d) else 0.0 for d, p in enumerate(self.points)])

    def kappas(self) -> FloatArray:
        return np.full(len(self.points), float(self.kappa))

    def counts(self) -> NDArray[np.int64]:
        return np.array(self.points, dtype=np.int64)


@numba.njit(cache=True, fastmath=True, inline="always")
def _circular_factors(z: float, p: int, kappa: float, period: float, out: np.ndarray) -> None:
    """Normalised exp(−κ m_i²), m_i = z − i taken around the circle into [−period/2, period/2)."""
    total = 0.0
    for i in range(p):
        m = z - i
        m -= period * math.floor(m / period + 0.5)
        g = math.exp(-kappa * m * m)
        out[i] = g
        total += g
    inv = 1.0 / total
    for i in range(p):
        out[i] *= inv


@numba.njit(cache=True, fastmath=True, inline="always")
def axis_factors(
    xd: float, low: float, spacing: float, p: int, kappa: float, period: float, out: np.ndarray
) -> None:
    """Normalised Gaussians exp(−κ (z − i)²) of one axis at xd (z = (xd − low) / spacing), by the ratio
    recurrence g_{i+1}/g_i = exp(κ (2(z − i) − 1)) from the nearest centre: one exponential per axis,
    relative error ~1e-15. κ = 1 is the paper's radius (= grid step); a large κ makes the grid tabular.
    ``period`` > 0 (grid steps): a circular axis, one exponential per centre of its wrapped distance."""
    z = (xd - low) / spacing
    if period > 0.0:
        _circular_factors(z, p, kappa, period, out)
        return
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
    period: np.ndarray,
    out: np.ndarray,
) -> None:
    """Per-axis normalised Gaussians of x into ``out`` (D, factor_width); unused slots stay zero."""
    for d in range(counts.shape[0]):
        axis_factors(x[d], low[d], spacing[d], counts[d], kappa[d], period[d], out[d])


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


@numba.njit(cache=True, nogil=True)  # a policy map's 160 000 rows: the server's other threads run meanwhile
def q_batch(
    theta: np.ndarray,
    X: np.ndarray,
    low: np.ndarray,
    spacing: np.ndarray,
    counts: np.ndarray,
    kappa: np.ndarray,
    period: np.ndarray,
    f_width: int,
) -> np.ndarray:
    """Q(x, u) = θ_uᵀ φ̄(x) for every row of X and every discrete action: shape (n, M)."""
    out = np.empty((X.shape[0], theta.shape[0]))
    f = np.zeros((counts.shape[0], f_width))
    phi = np.empty(theta.shape[1])
    for s in range(X.shape[0]):
        factors_into(X[s], low, spacing, counts, kappa, period, f)
        expand_into(f, counts, phi)
        for a in range(theta.shape[0]):
            acc = 0.0
            for i in range(phi.shape[0]):
                acc += theta[a, i] * phi[i]
            out[s, a] = acc
    return out


@numba.njit(cache=True)
def greedy(q: np.ndarray) -> int:
    """The first action attaining the max (the toolbox's tie rule)."""
    best = 0
    for u in range(1, q.shape[0]):
        if q[u] > q[best]:
            best = u
    return best


@numba.njit(cache=True)
def _greedy_rows(q: np.ndarray) -> np.ndarray:
    out = np.empty(q.shape[0], np.int64)
    for s in range(q.shape[0]):
        out[s] = greedy(q[s])
    return out


class Approximator:
    """φ(x, u): the grid's φ̄(x) in the block of action u, zeros elsewhere; θ has shape (M, P).

    Everything outside the kernels asks it questions (``q_values``, ``greedy``, ``features``) instead of
    unpacking the grid into the numba functions."""

    def __init__(self, grid: RBFGrid, n_actions: int) -> None:
        self.grid = grid
        self.n_actions = n_actions
        self.centers = grid.centers()
        self.spacing = grid.spacing()
        self.counts = grid.counts()
        self.kappas = grid.kappas()
        self.periods = grid.periods()
        self.kernel_grid: tuple[FloatArray, FloatArray, IntArray, FloatArray, FloatArray] = (
            grid.low,
            self.spacing,
            self.counts,
            self.kappas,
            self.periods,
        )
        """(low, spacing, counts, κ, period): the grid as the compiled kernels take it."""
        # asked once per plant step by the learner loop: the arguments of q_batch built once
        self._q_args = (*self.kernel_grid, grid.factor_width)

    @property
    def n_features(self) -> int:
        return self.n_actions * self.grid.n_state_features

    def zeros(self) -> FloatArray:
        return np.zeros((self.n_actions, self.grid.n_state_features))

    def factors(self, x: FloatArray) -> FloatArray:
        out = np.zeros((len(self.grid.points), self.grid.factor_width))
        factors_into(np.ascontiguousarray(x, dtype=np.float64), *self.kernel_grid, out)
        return out

    def features(self, x: FloatArray) -> FloatArray:
        """φ̄(x), dense."""
        phi = np.zeros(self.grid.n_state_features)
        expand_into(self.factors(x), self.counts, phi)
        return phi

    def q_values(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        """Q(x, u) for every action: (M,) for one state x, (n, M) for the rows of X."""
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            return q_batch(theta, np.ascontiguousarray(X).reshape(1, -1), *self._q_args)[0]
        return q_batch(theta, np.ascontiguousarray(X), *self._q_args)

    def greedy(self, theta: FloatArray, X: FloatArray) -> IntArray:
        """The greedy action index (first maximum, the toolbox's tie rule) of each row of X: (n,)."""
        return _greedy_rows(self.q_values(theta, np.atleast_2d(X)))

"""Fitted Q-iteration with extremely randomized trees (Ernst, Geurts & Wehenkel 2005; the paper's ref. [11]),
the non-parametric batch method its Section V asks ER to be compared with — at Ernst et al.'s settings by
default: M = 50 trees, n_min = 2 (fully grown), all inputs tried at each split, one ensemble per discrete
action on the state (or one on (x, u): ``fqi_ensembles = "joint"``).

Every ``fqi_every`` trajectories, up to ``fqi_iterations`` Q-iterations, each from the previous Q (the first
of a session from Q = 0, later ones warm-started from the last fit):

    y_s = r_s + γ max_u′ Q(x′_s, u′)   (r_s alone after a terminal sample)
    Q ← the ensembles fitted to (x_s, y_s) of each action's samples (or to ((x_s, u_s), y_s))

stopping early once the greedy action changes on fewer than ``fqi_plateau`` of the stored successor states
between iterations (the policy's plateau). Fitting the trees is what it costs: about 1 s per ensemble of 50 trees on
20 000 samples here, so a refit of 20 iterations on the pendulum's 60 000 samples takes about a minute.

θ is not the forest but what fits it again exactly: the last iteration's inputs, targets and seed
(``compact``: rows of (x, u index, y) under a header). Fully grown trees are ~100× bigger than that (50 trees
× 2 nodes a sample × 32 bytes), so snapshots, resumes and policy views keep θ, and a process that reads a θ
it has not fitted refits it once (``forests_of``, cached by a fingerprint in the header). The fitted forests
are packed into one float64 array each (``pack``) and read by a compiled evaluator (``forest_q``,
``forest_values``), so a greedy action costs microseconds, not a scikit-learn call. Every seed comes from the
session's Generator: a run is deterministic and resumes exactly.

Packed forest, rows of 4: row 0 = (trees, inputs, 0, 0); rows 1 … trees = (root row, 0, 0, 0); then one row
per node, (feature, threshold, left row, right row) — a leaf has feature −1 and its value as threshold. A
split sends an input left when float32(input) ≤ threshold, scikit-learn's rule.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numba
import numpy as np
from numpy.typing import NDArray

from learners.config import FQIConfig
from learners.memory import SampleMemory
from learners.rbf import _greedy_rows
from plants.spec import PlantSpec

if TYPE_CHECKING:
    from sklearn.ensemble import ExtraTreesRegressor

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

EMPTY = np.zeros((1, 4))
"""The packed forest of no trees, and the θ of no fit: Q = 0 everywhere (before the first fit)."""
HEADER = 2
"""Rows of a compact θ before its samples: (MAGIC, samples, seed, checksum), (joint, trees, n_min, 0)."""
MAGIC = -28.0
CACHED = 4
"""Fitted Q-functions a process keeps (a session's own, plus the few its policy views ask for)."""


@numba.njit(cache=True)
def _mean_leaf(theta: np.ndarray, inputs: np.ndarray, n_trees: int) -> float:
    """The mean over the packed forest's trees of the leaf each sends ``inputs`` to."""
    total = 0.0
    for t in range(n_trees):
        node = int(theta[1 + t, 0])
        while theta[node, 0] >= 0.0:
            if inputs[int(theta[node, 0])] <= theta[node, 1]:
                node = int(theta[node, 2])
            else:
                node = int(theta[node, 3])
        total += theta[node, 1]
    return total / n_trees


@numba.njit(cache=True)
def forest_q(theta: np.ndarray, X: np.ndarray, actions: np.ndarray) -> np.ndarray:
    """Q(x, u) of the packed forest for every row of X and every action: (n, M)."""
    n_trees = int(theta[0, 0])
    state_dim = X.shape[1]
    out = np.zeros((X.shape[0], actions.shape[0]))
    if n_trees == 0:
        return out
    inputs = np.empty(state_dim + actions.shape[1])
    for s in range(X.shape[0]):
        for d in range(state_dim):
            inputs[d] = np.float32(X[s, d])
        for a in range(actions.shape[0]):
            for d in range(actions.shape[1]):
                inputs[state_dim + d] = np.float32(actions[a, d])
            out[s, a] = _mean_leaf(theta, inputs, n_trees)
    return out


@numba.njit(cache=True)
def forest_values(theta: np.ndarray, X: np.ndarray) -> np.ndarray:
    """The packed forest's prediction for every row of X: (n,)."""
    n_trees = int(theta[0, 0])
    out = np.zeros(X.shape[0])
    if n_trees == 0:
        return out
    inputs = np.empty(X.shape[1])
    for s in range(X.shape[0]):
        for d in range(X.shape[1]):
            inputs[d] = np.float32(X[s, d])
        out[s] = _mean_leaf(theta, inputs, n_trees)
    return out


def pack(model: ExtraTreesRegressor) -> FloatArray:
    """The fitted ensemble as one array (the layout in the module's docstring)."""
    trees = [estimator.tree_ for estimator in model.estimators_]
    head = 1 + len(trees)
    rows = [np.array([[len(trees), model.n_features_in_, 0.0, 0.0]])]
    roots = np.zeros((len(trees), 4))
    offset = head
    nodes = []
    for t, tree in enumerate(trees):
        roots[t, 0] = offset
        leaf = tree.children_left < 0
        block = np.empty((tree.node_count, 4))
        block[:, 0] = np.where(leaf, -1.0, tree.feature)
        block[:, 1] = np.where(leaf, tree.value[:, 0, 0], tree.threshold)
        block[:, 2] = np.where(leaf, -1.0, tree.children_left + offset)
        block[:, 3] = np.where(leaf, -1.0, tree.children_right + offset)
        nodes.append(block)
        offset += tree.node_count
    return np.concatenate([*rows, roots, *nodes])


@dataclass(frozen=True)
class Fit:
    """What one Q-iteration is fitted to: enough to fit it again, bit for bit."""

    x: FloatArray
    u_index: IntArray
    y: FloatArray
    seed: int
    joint: bool
    trees: int
    n_min: int


def compact(fit: Fit) -> FloatArray:
    """θ of a fit: header rows, then (x, u index, y) per sample."""
    n, dims = fit.x.shape
    width = max(4, dims + 2)
    theta = np.zeros((HEADER + n, width))
    theta[0, :4] = (MAGIC, n, fit.seed, _checksum(fit.y))
    theta[1, :3] = (float(fit.joint), fit.trees, fit.n_min)
    theta[HEADER:, :dims] = fit.x
    theta[HEADER:, dims] = fit.u_index
    theta[HEADER:, dims + 1] = fit.y
    return theta


def _checksum(y: FloatArray) -> float:
    return float(np.sum(y * np.linspace(1.0, 2.0, y.shape[0]))) if y.size else 0.0


def _fingerprint(theta: FloatArray) -> tuple[float, ...] | None:
    if theta.shape[0] <= HEADER or theta[0, 0] != MAGIC:
        return None
    return tuple(float(v) for v in theta[0, 1:4]) + tuple(float(v) for v in theta[1, :3])


def unpack(theta: FloatArray, state_dim: int) -> Fit:
    n = int(theta[0, 1])
    rows = theta[HEADER : HEADER + n]
    return Fit(
        x=np.ascontiguousarray(rows[:, :state_dim]),
        u_index=rows[:, state_dim].astype(np.int64),
        y=np.ascontiguousarray(rows[:, state_dim + 1]),
        seed=int(theta[0, 2]),
        joint=bool(theta[1, 0]),
        trees=int(theta[1, 1]),
        n_min=int(theta[1, 2]),
    )


Forests = list[FloatArray]
"""A fitted Q: one packed forest per action, or one forest over (x, u) (``Fit.joint``)."""


def fit_forests(fit: Fit, actions: FloatArray) -> Forests:
    """Grow the ensembles of a fit (scikit-learn's ExtraTreesRegressor: every input tried at each split)."""
    # imported here: scikit-learn takes a second to import, which no other algorithm should pay
    from sklearn.ensemble import ExtraTreesRegressor

    def grow(inputs: FloatArray, targets: FloatArray, seed: int) -> FloatArray:
        if targets.size == 0:
            return EMPTY.copy()
        model = ExtraTreesRegressor(
            n_estimators=fit.trees, min_samples_split=fit.n_min, random_state=seed, n_jobs=1
        )
        return pack(model.fit(inputs, targets))

    if fit.joint:
        return [grow(np.concatenate([fit.x, actions[fit.u_index]], axis=1), fit.y, fit.seed)]
    return [grow(fit.x[fit.u_index == a], fit.y[fit.u_index == a], fit.seed + a) for a in range(len(actions))]


_FITTED: OrderedDict[tuple[float, ...], Forests] = OrderedDict()
"""The process's fitted Q-functions by θ's fingerprint, most recent last."""


def forests_of(theta: FloatArray, state_dim: int, actions: FloatArray) -> Forests | None:
    """The fitted forests θ stands for (fitted again if this process has not); None for Q = 0."""
    key = _fingerprint(theta)
    if key is None:
        # a θ stored before θ was the fit: the packed joint forest itself (its first row counts its trees)
        return (
            [theta] if theta.shape[1] == 4 and theta[0, 0] >= 1 and theta[0, 0] == int(theta[0, 0]) else None
        )
    if key in _FITTED:
        _FITTED.move_to_end(key)
        return _FITTED[key]
    return remember(theta, fit_forests(unpack(theta, state_dim), actions))


def remember(theta: FloatArray, forests: Forests) -> Forests:
    key = _fingerprint(theta)
    assert key is not None
    _FITTED[key] = forests
    while len(_FITTED) > CACHED:
        _FITTED.popitem(last=False)
    return forests


def q_of(forests: Forests | None, X: FloatArray, actions: FloatArray) -> FloatArray:
    """Q(x, u) for every row of X and every action: (n, M)."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    if forests is None:
        return np.zeros((X.shape[0], actions.shape[0]))
    if len(forests) == 1 and actions.shape[0] > 1:
        return forest_q(forests[0], X, actions)
    return np.stack([forest_values(f, X) for f in forests], axis=1)


class ForestQ:
    """The Q-function a θ stands for, asked the questions an ``Approximator`` answers."""

    def __init__(self, spec: PlantSpec) -> None:
        self.actions = np.ascontiguousarray(spec.actions, dtype=np.float64)
        self.n_actions = self.actions.shape[0]
        self.state_dim = spec.state_dim

    def zeros(self) -> FloatArray:
        return EMPTY.copy()

    def q_values(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        X = np.asarray(X, dtype=np.float64)
        forests = forests_of(theta, self.state_dim, self.actions)
        if X.ndim == 1:
            return q_of(forests, X.reshape(1, -1), self.actions)[0]
        return q_of(forests, X, self.actions)

    def greedy(self, theta: FloatArray, X: FloatArray) -> IntArray:
        return _greedy_rows(self.q_values(theta, np.atleast_2d(X)))


class FQILearner:
    online = False

    def __init__(self, cfg: FQIConfig, q: ForestQ, gamma: float, **_: Any) -> None:
        self.cfg = cfg
        self.q = q
        self.gamma = gamma
        self.theta = q.zeros()

    def begin_trajectory(self) -> None:
        pass

    def observe(self, *_args: Any, **_kwargs: Any) -> None:
        pass

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        if memory.n_traj % self.cfg.fqi_every != 0:
            return {"updates": 0, "samples": memory.size}
        v = memory.view()
        x, x_next, u_index = v["x"], v["x_next"], v["u_index"]
        bootstrap = self.gamma * ~v["terminal"]
        actions = self.q.actions
        forests = forests_of(self.theta, self.q.state_dim, actions)
        greedy_before: IntArray | None = None
        done = 0
        for _ in range(self.cfg.fqi_iterations):
            # Q at the successors gives the targets and, free, the greedy policy there: the plateau is
            # judged on the stored successor states (predicting through fully grown trees costs as much
            # as fitting them)
            q_next = q_of(forests, x_next, actions)
            if forests is not None:
                greedy_now = _greedy_rows(q_next)
                if greedy_before is not None and np.mean(greedy_now != greedy_before) < self.cfg.fqi_plateau:
                    break
                greedy_before = greedy_now
            y = v["r"] + bootstrap * q_next.max(axis=1)
            fit = Fit(
                x=np.array(x), u_index=np.array(u_index, np.int64), y=y, seed=int(rng.integers(2**31 - 1)),
                joint=self.cfg.fqi_ensembles == "joint", trees=self.cfg.trees, n_min=self.cfg.n_min,
            )  # fmt: skip
            forests = fit_forests(fit, actions)
            self.theta = compact(fit)
            remember(self.theta, forests)
            done += 1
        return {"updates": done, "samples": memory.size}

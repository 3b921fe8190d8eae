"""Fitted Q-iteration with extremely randomized trees (Ernst, Geurts & Wehenkel 2005; the paper's ref. [11]),
the non-parametric batch method its Section V asks ER to be compared with.

After each collected trajectory (like online LSPI), ``fqi_iterations`` times:

    y_s = r_s + γ max_u′ Q(x′_s, u′)   (r_s alone after a terminal sample)
    Q ← ExtraTreesRegressor fitted to ((x_s, u_s), y_s) over all samples in D

scikit-learn grows the trees; the fitted ensemble is then packed into one float64 array (``pack``) that
plays θ's part everywhere — the learner loop's policy, evaluations, snapshots, policy maps, rollouts — and
is read by a compiled evaluator (``forest_q``), so a greedy action costs microseconds, not a scikit-learn
call. The trees' seeds come from the session's Generator: a run is deterministic and resumes exactly.

Packed layout, rows of 4: row 0 = (trees, inputs, 0, 0); rows 1 … trees = (root row, 0, 0, 0); then one row
per node, (feature, threshold, left row, right row) — a leaf has feature −1 and its value as threshold. A
split sends an input left when float32(input) ≤ threshold, scikit-learn's rule.
"""

from __future__ import annotations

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
"""The packed forest of no trees: Q = 0 everywhere (before the first fit)."""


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
            total = 0.0
            for t in range(n_trees):
                node = int(theta[1 + t, 0])
                while theta[node, 0] >= 0.0:
                    if inputs[int(theta[node, 0])] <= theta[node, 1]:
                        node = int(theta[node, 2])
                    else:
                        node = int(theta[node, 3])
                total += theta[node, 1]
            out[s, a] = total / n_trees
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


class ForestQ:
    """The Q-function a packed forest stands for, asked the questions an ``Approximator`` answers."""

    def __init__(self, spec: PlantSpec) -> None:
        self.actions = np.ascontiguousarray(spec.actions, dtype=np.float64)
        self.n_actions = self.actions.shape[0]

    def zeros(self) -> FloatArray:
        return EMPTY.copy()

    def q_values(self, theta: FloatArray, X: FloatArray) -> FloatArray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 1:
            return forest_q(theta, np.ascontiguousarray(X).reshape(1, -1), self.actions)[0]
        return forest_q(theta, np.ascontiguousarray(X), self.actions)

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

    def observe(self, *_args: Any) -> None:
        pass

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        # imported here: scikit-learn takes a second to import, which no other algorithm should pay
        from sklearn.ensemble import ExtraTreesRegressor

        v = memory.view()
        inputs = np.concatenate([v["x"], self.q.actions[v["u_index"]]], axis=1)
        bootstrap = self.gamma * ~v["terminal"]
        for _ in range(self.cfg.fqi_iterations):
            y = v["r"] + bootstrap * self.q.q_values(self.theta, v["x_next"]).max(axis=1)
            model = ExtraTreesRegressor(
                n_estimators=self.cfg.trees,
                min_samples_leaf=self.cfg.min_samples_leaf,
                max_leaf_nodes=self.cfg.max_leaves,
                random_state=int(rng.integers(2**31 - 1)),
                n_jobs=1,
            )
            model.fit(inputs, y)
            self.theta = pack(model)
        return {"updates": self.cfg.fqi_iterations, "samples": memory.size}

"""Keeping the replay set bounded on long-running rigs (paper III-A): the N·l·T budget grows with D, so D
must be pruned — by removing old samples (suits slowly changing systems) or by clustering samples into
representative prototypes. Pruning applies to the learner's replay set only; whoever stores the raw
samples decides whether they are kept (the lab keeps them in SQLite).

Both policies are deterministic, so a resumed session that re-adds its trajectories prunes identically.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from learners.memory import SampleMemory
from plants.spec import PlantSpec

POLICIES = ("none", "oldest", "prototypes")


def prune(memory: SampleMemory, policy: str, cap: int, spec: PlantSpec) -> int:
    """Apply a policy when D holds more than ``cap`` samples. Returns the number of samples removed."""
    if policy == "none" or memory.size <= cap:
        return 0
    if policy == "oldest":
        # whole trajectories, oldest first, keeping at least the newest one
        excess = memory.size - cap
        ends = np.cumsum(memory.traj_len[: memory.n_traj])
        n_drop = min(int(np.searchsorted(ends, excess, side="left")) + 1, memory.n_traj - 1)
        return memory.drop_oldest(n_drop)
    if policy == "prototypes":
        return _cluster_oldest(memory, cap, spec)
    raise ValueError(f"prune: unknown policy {policy!r}; allowed: {list(POLICIES)}")


def _kmeans(points: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Labels after at most 10 Lloyd iterations from ``centers`` (scikit-learn's, on one thread: a worker
    has one core; its distance computations are chunked, so 20 000 samples do not need a 20 000² matrix)."""
    if centers.shape[0] == 1:
        return np.zeros(points.shape[0], np.int64)
    # imported here: scikit-learn takes a second to import, which sessions that never cluster should not pay
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        model = KMeans(centers.shape[0], init=centers, n_init=1, max_iter=10, tol=0.0, algorithm="lloyd")
        return np.asarray(model.fit(points).labels_, dtype=np.int64)


def _cluster_oldest(memory: SampleMemory, cap: int, spec: PlantSpec) -> int:
    """Cluster the oldest samples (all but the newest cap/2) into cap/4 prototypes: per action, k-means on
    (x, x′) scaled to the state box, deterministic initialisation (evenly spaced samples), 10 Lloyd
    iterations. D then holds about 3/4 of the cap, so the next clustering comes cap/4 samples later (not
    after every trajectory, each time re-clustering almost as many prototypes as it has points)."""
    newest = cap // 2
    ends = np.cumsum(memory.traj_len[: memory.n_traj])
    old_end = (
        int(ends[np.searchsorted(ends, memory.size - newest, side="left")]) if memory.size > newest else 0
    )
    old_end = min(old_end, int(ends[-2]) if memory.n_traj > 1 else 0)
    if old_end <= 0:
        return 0
    v = memory.view()
    scale = np.concatenate([spec.state_high - spec.state_low] * 2)
    points = np.concatenate([v["x"][:old_end], v["x_next"][:old_end]], axis=1) / scale
    budget = max(1, min(cap // 4, cap - (memory.size - old_end)))
    actions = v["u_index"][:old_end]
    out: dict[str, list[Any]] = {name: [] for name in SampleMemory.FIELDS}
    for a in np.unique(actions):
        idx = np.flatnonzero(actions == a)
        k = max(1, min(len(idx), round(budget * len(idx) / old_end)))
        centers = points[idx[np.linspace(0, len(idx) - 1, k).astype(int)]]
        labels = _kmeans(points[idx], centers)
        for c in range(k):
            members = idx[labels == c]
            if members.size == 0:
                continue
            out["x"].append(v["x"][members].mean(axis=0))
            out["x_next"].append(v["x_next"][members].mean(axis=0))
            out["u"].append(v["u"][members[0]])
            out["u_index"].append(np.int64(a))
            out["r"].append(v["r"][members].mean())
            out["u_next_index"].append(np.bincount(v["u_next_index"][members]).argmax())
            out["terminal"].append(v["terminal"][members].mean() >= 0.5)
            out["k"].append(v["k"][members].min())
            out["l"].append(np.int64(0))  # l = 0 marks a prototype
            out["tau"].append(np.int64(0))
    block = {name: np.array(values) for name, values in out.items()}
    removed = old_end - int(block["r"].shape[0])
    memory.replace_front(old_end, block)
    return removed

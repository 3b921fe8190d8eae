"""A learning step in the storage layout: the rows one step of a session adds (its trajectory with the
samples, its evaluations, the snapshot after it), encoded where the session runs, so that the lab that
commits them only checks and inserts bytes (a Ray node encodes its sessions' steps; the lab decodes
nothing). Pure encoding; no connection here."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from storage.blobs import blob, sample_row
from storage.records import SampleBlock, Snapshot

TrajectoryRow = tuple[Any, ...]
"""(l, first_k, length, start_state, outcome, timing, created_at, fault, actions): the trajectories table
without the session id."""
SamplesRow = tuple[Any, ...]
"""The samples table's row (``blobs.sample_row``) without the session id."""
EvaluationRow = tuple[Any, ...]
"""(l, interaction_time, average_return, returns, extra)."""
MetricRow = tuple[str, int, float]
"""(name, l, value): one scalar a learning stage reported."""
MAX_METRICS = 64
"""The most series one stage may add (a learner that reports a thousand scalars is refused, not stored)."""
SnapshotRow = tuple[Any, ...]
"""(l, interaction_time, theta, theta_shape, state, created_at, updates, exploration)."""


@dataclass
class StepRows:
    """What one step of a session adds to the record, ready to insert."""

    l: int
    trajectory: TrajectoryRow | None = None
    samples: SamplesRow | None = None
    evaluations: list[EvaluationRow] = field(default_factory=list)
    snapshot: SnapshotRow | None = None
    metrics: list[MetricRow] = field(default_factory=list)

    @property
    def nbytes(self) -> int:
        """The bytes of its blobs (what it costs to hold it: the rest is a few small fields)."""
        rows = [r for r in (self.trajectory, self.samples, self.snapshot) if r is not None]
        return 256 + sum(len(v) for row in rows for v in row if isinstance(v, (bytes, str)))

    def check(self) -> None:
        """Refuse a step whose rows do not fit the layout (a node sent something damaged or foreign): the
        blob sizes must agree with the counts, the trajectory with its samples."""
        if self.samples is not None:
            if self.trajectory is None or len(self.samples) != 14 or len(self.trajectory) != 9:
                raise ValueError(f"step {self.l}: its rows do not have the storage layout")
            l, _k0, n, sd, ad, x, u, xn, r, ui, uni, term, differs, broken = self.samples
            sizes = {
                "x": (x, n * sd * 8),
                "u": (u, n * ad * 8),
                "x_next": (xn, n * sd * 8),
                "r": (r, n * 8),
                "u_index": (ui, n * 4),
                "u_next_index": (uni, n * 4),
                "terminal": (term, n),
            }
            if differs is not None:
                sizes["applied_differs"] = (differs, n)
            if broken is not None:
                sizes["broken"] = (broken, n)
            for name, (value, size) in sizes.items():
                if not isinstance(value, bytes) or len(value) != size:
                    raise ValueError(f"step {self.l}: {name} is not {size} bytes")
            if l != self.l or self.trajectory[0] != l or self.trajectory[2] != n:
                raise ValueError(f"step {self.l}: its trajectory and samples disagree")
        for evaluation in self.evaluations:
            if len(evaluation) != 5 or not np.isfinite(evaluation[2]):
                raise ValueError(f"step {self.l}: an evaluation is damaged or not finite")
        if len(self.metrics) > MAX_METRICS:
            raise ValueError(f"step {self.l}: {len(self.metrics)} metrics, at most {MAX_METRICS}")
        for metric in self.metrics:
            if (
                len(metric) != 3
                or not isinstance(metric[0], str)
                or not 0 < len(metric[0]) <= 64
                or not isinstance(metric[2], float)
                or not np.isfinite(metric[2])
            ):
                raise ValueError(f"step {self.l}: a metric is damaged or not finite: {metric!r}"[:200])
        if self.snapshot is not None and (len(self.snapshot) != 8 or self.snapshot[0] != self.l):
            raise ValueError(f"step {self.l}: its snapshot does not have the storage layout")


def trajectory_rows(
    block: SampleBlock,
    *,
    outcome: str | None = None,
    timing: dict[str, Any] | None = None,
    actions: str | None = None,
) -> tuple[TrajectoryRow, SamplesRow]:
    """A trajectory and its samples as rows (``validate`` first: no NaN is stored)."""
    block.validate()
    start = blob(block.x[0] if block.count else np.zeros(block.x.shape[1]), "float64")
    trajectory = (
        block.l,
        block.first_k,
        block.count,
        start,
        outcome,
        None if timing is None else json.dumps(timing),
        time.time(),
        block.fault,
        actions,
    )
    return trajectory, sample_row(0, block)[1:]


def evaluation_row(
    *,
    l: int,
    interaction_time: float,
    average_return: float,
    returns: list[float],
    extra: dict[str, Any] | None,
) -> EvaluationRow:
    if not np.isfinite(average_return):
        raise ValueError(f"evaluation at l = {l}: average return is {average_return}")
    return (
        l,
        interaction_time,
        average_return,
        json.dumps(returns),
        None if extra is None else json.dumps(extra),
    )


def snapshot_row(snapshot: Snapshot) -> SnapshotRow:
    theta = np.asarray(snapshot.theta, dtype=np.float64)
    return (
        snapshot.l,
        snapshot.interaction_time,
        blob(theta, "float64"),
        json.dumps(list(theta.shape)),
        json.dumps(snapshot.state),
        time.time(),
        int(snapshot.updates),
        json.dumps(snapshot.exploration),
    )

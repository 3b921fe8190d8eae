"""One action on many sessions: ``POST /api/experiments/{id}/{action}``, ``POST /api/sweeps/{id}/{action}``
(every session of the experiment, of every point of the sweep) and ``POST /api/session-actions`` (a selection),
for start, pause, resume and stop; a selection also for delete, tag and untag (``backend.services.bulk``)."""

from __future__ import annotations

from typing import get_args

from fastapi import APIRouter, HTTPException

from backend.api.deps import ExperimentDep, LabDep, SweepDep
from backend.api.errors import invalid
from backend.api.schemas import BulkCreate, BulkOut, BulkSkipped
from backend.services import bulk
from backend.services.bulk import BulkAction, SelectionAction
from backend.state import LabState

router = APIRouter(tags=["bulk"])


def _run(lab: LabState, ids: list[int], action: SelectionAction, tag: str | None = None) -> BulkOut:
    try:
        result = bulk.act_on_selection(lab, ids, action, tag)
    except bulk.QueueFullError as exc:
        raise HTTPException(status_code=503, detail=str(exc), headers={"Retry-After": "30"}) from None
    return BulkOut(
        action=result.action,
        changed=result.changed,
        skipped=[BulkSkipped(session=s, reason=r) for s, r in result.skipped],
    )


def _experiment_sessions(lab: LabState, experiment_id: int) -> list[int]:
    return [s.id for s in lab.repo.list_sessions(experiment_id=experiment_id, limit=100_000)]


def _experiment_route(action: BulkAction) -> None:
    def experiment_action(exp: ExperimentDep, lab: LabDep) -> BulkOut:
        return _run(lab, _experiment_sessions(lab, exp.id), action)

    experiment_action.__doc__ = f"{action.capitalize()} every session of the experiment that allows it."
    router.post(
        f"/experiments/{{experiment_id}}/{action}", response_model=BulkOut, name=f"experiment_{action}"
    )(experiment_action)


def _sweep_route(action: BulkAction) -> None:
    def sweep_action(sweep: SweepDep, lab: LabDep) -> BulkOut:
        ids = [sid for point in sweep.points for sid in _experiment_sessions(lab, int(point["experiment"]))]
        return _run(lab, ids, action)

    sweep_action.__doc__ = f"{action.capitalize()} every session of every point of the sweep that allows it."
    router.post(f"/sweeps/{{sweep_id}}/{action}", response_model=BulkOut, name=f"sweep_{action}")(
        sweep_action
    )


# a route per action (not an {action} parameter: that would take POST …/curves as an action to refuse)
for _action in get_args(BulkAction):
    _experiment_route(_action)
    _sweep_route(_action)


@router.post("/session-actions", response_model=BulkOut)
def sessions_action(body: BulkCreate, lab: LabDep) -> BulkOut:
    """Start, pause, resume, stop or delete each of these sessions the action applies to, or add (tag) or
    remove (untag) a tag on each."""
    if len(set(body.ids)) != len(body.ids):
        invalid(("ids",), "each session once")
    tag = body.tag.strip() if body.tag is not None else None
    if (body.action in ("tag", "untag")) != (tag is not None):
        invalid(("tag",), "tag and untag take a tag; the other actions none")
    result = _run(lab, body.ids, body.action, tag)
    if result.changed:
        lab.hub.publish("sessions", {"type": "changed", "ids": result.changed})
    return result

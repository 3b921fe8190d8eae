"""What a session learned, in the forms the paper shows: every trial's outcome and timing (the
goalkeeper's catch rate over shots, a rig's timing), and a greedy rollout from a chosen state (Figs. 7, 11)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import Response

import plants
from backend.api.deps import (
    NUMBERS,
    ComputeDep,
    HeavySlot,
    OptionalIndex,
    RepoDep,
    SessionDep,
    snapshot_or_404,
)
from backend.api.errors import conflict, invalid_query
from backend.services import plant_identity
from backend.services.rollout import rollout_answer

router = APIRouter(prefix="/sessions", tags=["sessions"])


@router.get("/{session_id}/trajectories")
def list_trajectories(rec: SessionDep, repo: RepoDep) -> list[dict[str, Any]]:
    """Every stored trajectory's l, first k, length, outcome (goalkeeper: caught/goal/…), rig timing, and for a
    rig: whose word its actions are (``action_source``: ``applied``: the rig's, ``sent``: the lab's, protocol 1) and the
    ``fault`` that kept it out of replay (``learned_from`` false)."""
    return repo.trajectories(rec.id)


@router.get("/{session_id}/evaluations")
def list_evaluations(rec: SessionDep, repo: RepoDep) -> list[dict[str, Any]]:
    """Every evaluation of the greedy policy: the curve point with the return from each start state of X0,
    the horizon, and for the goalkeeper each evaluation shot's outcome."""
    return repo.evaluations(rec.id)


@router.get("/{session_id}/rollout")
def rollout(
    rec: SessionDep,
    repo: RepoDep,
    _slot: HeavySlot,
    compute: ComputeDep,
    start: Annotated[
        str, Query(pattern=NUMBERS, max_length=400, description="the start state, comma-separated")
    ],
    seconds: Annotated[float, Query(gt=0, le=120)] = 3.0,
    l: OptionalIndex = None,
) -> Response:
    """The greedy policy of the snapshot at l (default: the latest) from ``start`` (comma-separated state)
    on the simulated plant: t, states, actions, rewards and the discounted return."""
    snap = snapshot_or_404(repo, rec, l)
    refused = plant_identity.run_refusal(repo, rec)
    if refused is not None:
        conflict(refused)
    spec = plants.spec(rec.plant)
    try:
        state = [float(v) for v in start.split(",")]
    except ValueError:
        invalid_query(f"start: {spec.state_dim} comma-separated numbers, got {start!r}")
    if len(state) != spec.state_dim or not all(abs(v) < float("inf") for v in state):
        invalid_query(f"start: {spec.state_dim} finite numbers for {rec.plant}, got {start!r}")
    answer = compute.run(
        rollout_answer,
        rec.plant,
        rec.algorithm,
        rec.config,
        snap.theta,
        header={"l": snap.l, "interaction_time": snap.interaction_time},
        start=state,
        seconds=seconds,
    )
    return Response(answer, media_type="application/json")

"""What a session learned, in the forms the paper shows: every trial's outcome and timing (the
goalkeeper's catch rate over shots, a rig's timing), and a greedy rollout from a chosen state (Figs. 7, 11)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query

import plants
from backend.api.deps import OptionalIndex, RepoDep, SessionId
from backend.api.errors import not_found
from backend.api.routes.sessions import load, raise_query
from backend.services.rollout import greedy_rollout

router = APIRouter(prefix="/sessions", tags=["sessions"])


@router.get("/{session_id}/trajectories")
def list_trajectories(session_id: SessionId, repo: RepoDep) -> list[dict[str, Any]]:
    """Every stored trajectory's l, first k, length, outcome (goalkeeper: caught/goal/…), rig timing, and for a
    rig: whose word its actions are (``action_source``: ``applied``: the rig's, ``sent``: the lab's, protocol 1) and the
    ``fault`` that kept it out of replay (``learned_from`` false)."""
    load(repo, session_id)
    return repo.trajectories(session_id)


@router.get("/{session_id}/evaluations")
def list_evaluations(session_id: SessionId, repo: RepoDep) -> list[dict[str, Any]]:
    """Every evaluation of the greedy policy: the curve point with the return from each start state of X0,
    the horizon, and for the goalkeeper each evaluation shot's outcome."""
    load(repo, session_id)
    return repo.evaluations(session_id)


@router.get("/{session_id}/rollout")
def rollout(
    session_id: SessionId,
    repo: RepoDep,
    start: str,
    seconds: Annotated[float, Query(gt=0, le=120)] = 3.0,
    l: OptionalIndex = None,
) -> dict[str, Any]:
    """The greedy policy of the snapshot at l (default: the latest) from ``start`` (comma-separated state)
    on the simulated plant: t, states, actions, rewards and the discounted return."""
    rec = load(repo, session_id)
    snap = repo.latest_snapshot(session_id) if l is None else repo.snapshot_at(session_id, l)
    if snap is None:
        not_found(f"session {session_id} has no policy snapshot" + ("" if l is None else f" at l = {l}"))
    spec = plants.spec(rec.plant)
    try:
        state = [float(v) for v in start.split(",")]
    except ValueError:
        raise_query(f"start: {spec.state_dim} comma-separated numbers, got {start!r}")
    if len(state) != spec.state_dim or not all(abs(v) < float("inf") for v in state):
        raise_query(f"start: {spec.state_dim} finite numbers for {rec.plant}, got {start!r}")
    points = rec.config.get("rbf_points")
    try:
        out = greedy_rollout(rec.plant, snap.theta, state, seconds, None if points is None else tuple(points))
    except ValueError as exc:
        raise_query(f"start: {exc}")
    return {
        "l": snap.l,
        "interaction_time": snap.interaction_time,
        "t": [i * spec.ts for i in range(out.states.shape[0])],
        "states": out.states.tolist(),
        "actions": out.actions.tolist(),
        "rewards": out.rewards.tolist(),
        "return": out.discounted_return,
    }

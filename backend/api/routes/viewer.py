"""The viser 3D view: where it is, and what it plays (a stored trajectory or a greedy rollout), in the view
of the viewer (a browser tab) that asks."""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from fastapi import APIRouter, Query
from pydantic import BaseModel, ConfigDict, Field
from starlette.concurrency import run_in_threadpool

import plants
from backend.api.deps import LabDep, SessionDep, snapshot_or_404
from backend.api.errors import conflict, invalid, not_found
from backend.services import plant_identity
from backend.services.rollout import greedy_rollout
from backend.services.viewer import VIEWER_KEY
from learners.qfunction import q_function

router = APIRouter(tags=["viewer"])


class ViewRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")

    what: Literal["trajectory", "rollout", "live", "scene"] = Field(
        default="trajectory",
        description="replay a trajectory, play a greedy rollout, follow the running trial, or only set up "
        "the session's plant and hold it at its first evaluation start (scene)",
    )
    l: int | None = Field(default=None, ge=1, description="trajectory to replay (default: the latest)")
    state: list[float] | None = Field(
        default=None, description="rollout start state (default: the plant's first X0 state)"
    )
    seconds: float = Field(default=3.0, gt=0, le=30)
    viewer: str | None = Field(
        default=None,
        pattern=f"^{VIEWER_KEY.pattern}$",
        description="the viewer (a browser tab's own key, 8–64 letters, digits, - or _) whose view plays it; "
        "none: the shared view",
    )


ViewerKey = Annotated[
    str | None,
    Query(
        pattern=f"^{VIEWER_KEY.pattern}$", description="a viewer's key: its own view (none: the shared one)"
    ),
]


@router.get("/viewer")
async def viewer_info(lab: LabDep, viewer: ViewerKey = None) -> dict[str, Any]:
    """Where the viewer's view is served, its plant, its connected clients and what it plays."""
    info = await run_in_threadpool(lab.viewer.info, viewer or "")
    # the 3D view is served through the lab (backend/api/routes/viewer_proxy.py), behind its token
    url = lab.settings.viewer_url or ("/api/viewer/ui/" if viewer is None else f"/api/viewer/ui/v/{viewer}/")
    return {**info, "url": url}


@router.post("/sessions/{session_id}/view")
def view_session(rec: SessionDep, body: ViewRequest, lab: LabDep) -> dict[str, Any]:
    session_id, viewer = rec.id, body.viewer or ""
    refused = plant_identity.run_refusal(lab.repo, rec)
    if refused is not None and body.what != "trajectory":
        conflict(refused)
    if body.what == "live":
        return lab.viewer.follow(rec.plant, session_id, viewer=viewer)
    if body.what == "scene":
        start = plants.spec(rec.plant).x0_eval[0]
        return lab.viewer.pose(rec.plant, start, {"session": session_id, "what": "scene"}, viewer=viewer)
    if body.what == "trajectory":
        l = body.l if body.l is not None else rec.trajectories
        blocks = lab.repo.blocks(session_id, from_l=l, to_l=l)
        if not blocks:
            not_found(f"session {session_id} has no trajectory {l}")
        b = blocks[0]
        replay = np.vstack([b.x, b.x_next[-1:]])
        label = {"session": session_id, "what": "trajectory", "l": l}
        return lab.viewer.show(rec.plant, replay, label, viewer=viewer)
    snap = snapshot_or_404(lab.repo, rec)
    spec = plants.spec(rec.plant)
    start = body.state if body.state is not None else spec.x0_eval[0].tolist()
    if len(start) != spec.state_dim:
        invalid(("state",), f"state: {spec.state_dim} values for {rec.plant}, got {len(start)}")
    try:
        rollout = greedy_rollout(
            rec.plant, snap.theta, start, body.seconds, q_function(spec, rec.algorithm, rec.config)
        )
    except ValueError as exc:
        invalid(("state",), str(exc))
    label = {"session": session_id, "what": "rollout", "l": snap.l, "start": start}
    return lab.viewer.show(rec.plant, rollout.states, label, viewer=viewer)

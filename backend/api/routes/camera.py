"""The camera's stored frames: which trajectories of a session have them, and one trajectory's frames to
replay (``backend/services/camera_log.py`` keeps them as the live view showed them)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel, Field

from backend.api.deps import RepoDep, SessionDep, TrajectoryIndex
from backend.api.errors import not_found

router = APIRouter(prefix="/sessions", tags=["sessions"])


class CameraTrajectory(BaseModel):
    l: int
    frames: int = Field(description="frames kept of it (the live feed's rate: at most 30 a second)")


class CameraFrame(BaseModel):
    tau: int = Field(description="the sample of the trajectory the frame was taken at")
    jpeg: str = Field(description="the frame, JPEG in base64")
    visible: bool = Field(description="whether the detector saw the ball in it")
    pixel: list[float] | None = Field(
        description="where the detector found the ball, as fractions of the frame's width and height "
        "(a simulator's only: a rig reports the bearing)"
    )
    theta_b: float = Field(description="the ball's bearing θ_b the lab had at that sample [rad]")


class CameraReplay(BaseModel):
    session: int
    l: int
    frames: list[CameraFrame]


@router.get("/{session_id}/camera", response_model=list[CameraTrajectory])
def camera_trajectories(rec: SessionDep, repo: RepoDep) -> list[CameraTrajectory]:
    """The trajectories whose camera frames were kept, in order (none for a plant without a camera)."""
    return [CameraTrajectory(l=l, frames=n) for l, n in repo.camera_trajectories(rec.id)]


@router.get("/{session_id}/camera/{l}", response_model=CameraReplay)
def camera_replay(rec: SessionDep, l: TrajectoryIndex, repo: RepoDep) -> CameraReplay:
    """Trajectory l's frames, in the order they were taken."""
    frames = repo.camera_frames(rec.id, l)
    if frames is None:
        not_found(f"session {rec.id} kept no camera frames of trajectory {l}")
    return CameraReplay(session=rec.id, l=l, frames=[CameraFrame.model_validate(f) for f in frames])

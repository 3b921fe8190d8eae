"""Where learners meet storage: a learning session whose every event lands in the database, and a resume
that rebuilds the session from stored samples and its last snapshot."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

import numpy as np

from learners import LearningSession, Plant, resolve, simulated
from learners.events import Evaluated, Event, StageDone, TrajectoryCollected, TrialFaulted
from learners.loop import Observer
from learners.memory import Trajectory
from storage import Repository, SampleBlock, Snapshot


def to_block(traj: Trajectory) -> SampleBlock:
    return SampleBlock(
        l=traj.l,
        first_k=traj.first_k,
        x=traj.x,
        u=traj.u,
        x_next=traj.x_next,
        r=traj.r,
        u_index=traj.u_index,
        u_next_index=traj.u_next_index,
        terminal=traj.terminal if traj.terminal is not None else np.zeros(traj.length, np.bool_),
        applied_differs=traj.applied_differs,
        fault=traj.fault,
    )


def to_trajectory(block: SampleBlock) -> Trajectory:
    return Trajectory(
        l=block.l,
        first_k=block.first_k,
        x=block.x,
        u=block.u,
        u_index=block.u_index,
        x_next=block.x_next,
        r=block.r,
        u_next_index=block.u_next_index,
        terminal=block.terminal,
        applied_differs=block.applied_differs,
        fault=block.fault,
    )


def _json_ready(state: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in state.items() if k not in ("theta", "trace")}
    return json.loads(json.dumps(out, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))


class Recorder:
    """Subscribes to a session's events and writes them: trajectories with samples and evaluations;
    ``snapshot()`` after each whole step stores what a bit-exact resume needs."""

    def __init__(self, repo: Repository, session_id: int, session: LearningSession) -> None:
        self.repo = repo
        self.session_id = session_id
        self.session = session

    def __call__(self, event: Event) -> None:
        match event:
            case TrajectoryCollected(trajectory=traj):
                actions = (
                    None
                    if traj.timing is None
                    else ("applied" if traj.applied_differs is not None else "sent")
                )
                self.repo.add_trajectory(
                    self.session_id, to_block(traj), outcome=traj.outcome, timing=traj.timing, actions=actions
                )
            case Evaluated():
                extra: dict[str, Any] = {"horizon": event.horizon}
                if event.outcomes is not None:
                    extra["outcomes"] = event.outcomes
                if event.timing is not None:
                    extra["timing"] = event.timing
                self.repo.add_evaluation(
                    self.session_id,
                    l=event.l,
                    interaction_time=event.interaction_time,
                    average_return=event.mean_return,
                    returns=event.returns,
                    extra=extra,
                )
            case StageDone() | TrialFaulted():
                pass  # the snapshot after the step holds the stage's result; the fault is on the trajectory

    def snapshot(self) -> None:
        snap = self.session.snapshot()
        self.repo.add_snapshot(
            self.session_id,
            Snapshot(
                l=self.session.l,
                interaction_time=self.session.interaction_time,
                theta=snap["theta"],
                state=_json_ready(snap),
                updates=self.session.updates,
                exploration=_json_ready({"e": self.session.explorer.state()})["e"],
            ),
        )


def new_session(
    repo: Repository,
    *,
    plant: str,
    algorithm: str,
    overrides: dict[str, Any] | None = None,
    seed: int = 0,
    experiment_id: int | None = None,
) -> int:
    cfg = resolve(algorithm, plant, overrides)
    return repo.create_session(
        plant=plant, algorithm=algorithm, config=asdict(cfg), seed=seed, experiment_id=experiment_id
    )


def load_session(
    repo: Repository,
    session_id: int,
    plant: Plant | None = None,
    *,
    eval_states: np.ndarray | None = None,
    observer: Observer | None = None,
    progress: Callable[[float], None] | None = None,
) -> LearningSession:
    """The learning session as stored: fresh if nothing ran yet, otherwise resumed from its last snapshot
    with the samples of the trajectories up to it (later, unsnapshotted trajectories are collected again).
    The keywords are ``LearningSession``'s hooks."""
    rec = repo.get_session(session_id)
    cfg = resolve(rec.algorithm, rec.plant, {k: v for k, v in rec.config.items() if k != "rig"})
    session = LearningSession(
        plant if plant is not None else simulated(rec.plant),
        rec.algorithm,
        cfg,
        seed=rec.seed,
        eval_states=eval_states,
        observer=observer,
        progress=progress,
    )
    snap = repo.latest_snapshot(session_id)
    if snap is None:
        return session
    blocks = repo.blocks(session_id, to_l=snap.l)
    state = dict(snap.state)
    state["theta"] = snap.theta
    session.restore(state, [to_trajectory(b) for b in blocks])
    return session


def run_recorded(
    repo: Repository,
    session_id: int,
    *,
    plant: Plant | None = None,
    on_event: Callable[[Event], None] | None = None,
    stop_after: int | None = None,
) -> LearningSession:
    """Run (or resume) a stored session to its end, or until ``stop_after`` trajectories in total."""
    session = load_session(repo, session_id, plant)
    # Trajectories stored after the last snapshot are replaced by the resumed run.
    recorder = Recorder(repo, session_id, session)
    repo.discard_after(session_id, session.l)
    repo.set_status(session_id, "running")
    while not session.done and (stop_after is None or session.l < stop_after):

        def forward(event: Event) -> None:
            recorder(event)
            if on_event is not None:
                on_event(event)

        session.step(forward)
        recorder.snapshot()
    repo.set_status(session_id, "finished" if session.done else "paused")
    return session

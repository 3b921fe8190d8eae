"""Where learners meet storage: a learning session whose every event lands in the database, and a resume
that rebuilds the session from stored samples and its last snapshot.

A resume is two steps, so that a session can be rebuilt where the database is not (a Ray node):
``stored_job`` reads what it needs from the file into a ``SessionJob``, ``build_session`` makes the
``LearningSession`` from that alone."""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

import plants
from learners import LearningSession, Plant, resolve, simulated
from learners.events import Evaluated, Event, StageDone, TrajectoryCollected, TrialFaulted
from learners.loop import Observer
from learners.memory import Trajectory
from storage import Repository, SampleBlock, Snapshot
from storage.steps import StepRows, evaluation_row, trajectory_rows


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
        broken=traj.broken,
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
        broken=block.broken,
        fault=block.fault,
    )


def _json_ready(state: dict[str, Any]) -> dict[str, Any]:
    out = {k: v for k, v in state.items() if k not in ("theta", "trace")}
    return json.loads(json.dumps(out, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))


def snapshot_record(session: LearningSession) -> Snapshot:
    """What a bit-exact resume needs after the session's latest step, as storage takes it."""
    snap = session.snapshot()
    return Snapshot(
        l=session.l,
        interaction_time=session.interaction_time,
        theta=snap["theta"],
        state=_json_ready(snap),
        updates=session.updates,
        exploration=_json_ready({"e": session.exploration_state()})["e"],
    )


def add_event_rows(rows: StepRows, event: Event) -> None:
    """What an event of a step adds to the step's rows: a trajectory with its samples, an evaluation."""
    match event:
        case TrajectoryCollected(trajectory=traj):
            actions = (
                None if traj.timing is None else ("applied" if traj.applied_differs is not None else "sent")
            )
            rows.trajectory, rows.samples = trajectory_rows(
                to_block(traj), outcome=traj.outcome, timing=traj.timing, actions=actions
            )
        case Evaluated():
            extra: dict[str, Any] = {"horizon": event.horizon}
            if event.outcomes is not None:
                extra["outcomes"] = event.outcomes
            if event.timing is not None:
                extra["timing"] = event.timing
            if event.compute is not None:
                extra["compute"] = event.compute
            if event.updates is not None:
                extra["updates"] = event.updates
            rows.evaluations.append(
                evaluation_row(
                    l=event.l,
                    interaction_time=event.interaction_time,
                    average_return=event.mean_return,
                    returns=event.returns,
                    extra=extra,
                )
            )
        case StageDone(metrics=metrics):
            # every scalar the stage reported, a series of the session (what a node sends too)
            rows.metrics.extend(
                (str(name)[:64], event.l, float(value)) for name, value in list(metrics.items())[:64]
            )
        case TrialFaulted():
            pass  # the fault is on the trajectory


class Recorder:
    """Subscribes to a session's events and writes them: trajectories with samples and evaluations;
    ``snapshot()`` after each whole step stores what a bit-exact resume needs. Every write carries the
    run's ``epoch``: once another run owns the session, the next write raises ``storage.FencedError`` and
    nothing of it is stored."""

    def __init__(
        self,
        repo: Repository,
        session_id: int,
        session: LearningSession | None = None,
        *,
        epoch: int | None = None,
    ) -> None:
        self.repo = repo
        self.session_id = session_id
        self.session = session
        self.epoch = epoch

    def __call__(self, event: Event) -> None:
        rows = StepRows(event.l)
        add_event_rows(rows, event)
        if rows.trajectory is not None or rows.evaluations or rows.metrics:
            self.repo.add_steps(self.session_id, [rows], epoch=self.epoch)

    def snapshot(self) -> None:
        assert self.session is not None, "a recorder of a session that runs elsewhere stores no snapshots"
        self.repo.add_snapshot(self.session_id, snapshot_record(self.session), epoch=self.epoch)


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
    entry = plants.entry(plant)
    return repo.create_session(
        plant=plant,
        algorithm=algorithm,
        config=asdict(cfg),
        seed=seed,
        experiment_id=experiment_id,
        plant_identity={**entry.identity(), "spec": entry.spec.to_dict()},
    )


@dataclass
class SessionJob:
    """Everything a session needs to run or resume, read from the database: what to run, and the last
    snapshot with the trajectories up to it (later, unsnapshotted ones are collected again)."""

    session_id: int
    plant: str
    algorithm: str
    config: dict[str, Any]
    seed: int
    snapshot: Snapshot | None = None
    trajectories: list[Trajectory] = field(default_factory=list)
    plant_fingerprint: str | None = None
    """The fingerprint of the plant the session was created on: a node with another one refuses it."""
    plant_definition: dict[str, Any] | None = None
    """The plant file's table, where the plant is one (a Ray node registers it from this)."""

    @property
    def resumes_at(self) -> int:
        """The trajectory index it resumes after (0: from the start)."""
        return 0 if self.snapshot is None else self.snapshot.l


def stored_job(repo: Repository, session_id: int) -> SessionJob:
    rec = repo.get_session(session_id)
    config = {k: v for k, v in rec.config.items() if k != "rig"}
    job = SessionJob(session_id, rec.plant, rec.algorithm, config, rec.seed)
    job.plant_fingerprint = rec.plant_fingerprint
    if rec.plant in plants.names():
        definition = plants.entry(rec.plant).definition
        job.plant_definition = None if definition is None else dict(definition)
    job.snapshot = repo.latest_snapshot(session_id)
    if job.snapshot is not None:
        job.trajectories = [to_trajectory(b) for b in repo.blocks(session_id, to_l=job.snapshot.l)]
    return job


def node_refusal(job: SessionJob, node: str) -> str | None:
    """Why this process cannot run the job's plant (it lacks the plug-in, or has another fingerprint), or
    None. A plant file's plant that is missing is registered from the job's table first."""
    if job.plant not in plants.names() and job.plant_definition is not None:
        try:
            plants.register_definition(
                job.plant_definition, origin=plants.Origin("plant file", "(from the lab)", "")
            )
        except ValueError as exc:
            return f"node {node}: plant {job.plant!r} does not register here: {exc}"
    if job.plant not in plants.names():
        return f"node {node}: plant {job.plant!r} is not registered (install its plug-in there, or ERLAB_PLUGINS)"
    here = plants.entry(job.plant).fingerprint
    if job.plant_fingerprint is not None and here != job.plant_fingerprint:
        return (
            f"node {node}: plant {job.plant!r} has fingerprint {here[:12]} there, the session's is "
            f"{job.plant_fingerprint[:12]}"
        )
    return None


def build_session(
    job: SessionJob,
    plant: Plant | None = None,
    *,
    eval_states: np.ndarray | None = None,
    observer: Observer | None = None,
    progress: Callable[[float], None] | None = None,
) -> LearningSession:
    """The learning session of a job, restored to its snapshot. The keywords are ``LearningSession``'s
    hooks."""
    session = LearningSession(
        plant if plant is not None else simulated(job.plant),
        job.algorithm,
        resolve(job.algorithm, job.plant, job.config),
        seed=job.seed,
        eval_states=eval_states,
        observer=observer,
        progress=progress,
    )
    if job.snapshot is not None:
        state = dict(job.snapshot.state)
        state["theta"] = job.snapshot.theta
        session.restore(state, job.trajectories)
    return session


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
    with the samples of the trajectories up to it."""
    return build_session(
        stored_job(repo, session_id), plant, eval_states=eval_states, observer=observer, progress=progress
    )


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

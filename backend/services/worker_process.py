"""What runs inside a learner worker process: open the session (and its rig, for a real plant), run
Algorithm 1 step by step until it finishes or is paused or stopped, record every event in storage under
the run's epoch, and send each event's summary (and a ≤ 30 Hz state feed) back over the worker's own
channel (``worker_link``)."""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from multiprocessing.synchronize import Event as MpEvent
from typing import Any

from backend.frames import jpeg_base64
from backend.rigs.remote import Halted, RigConflict, RigError, RigHold, RigOffline
from backend.services import plant_identity
from backend.services.worker_link import Outbox, bind_to_server
from learners._guard import PluginError
from learners.config import ConfigError
from learners.events import Evaluated, Event, StageDone, TrajectoryCollected, TrialFaulted
from storage import DiskFullError, FencedError, Repository, StorageError


def summarize(event: Event) -> dict[str, Any]:
    """What goes over the wire for an event (no sample arrays)."""
    match event:
        case TrajectoryCollected(trajectory=traj):
            return {
                "l": event.l,
                "length": traj.length,
                "outcome": traj.outcome,
                "return": event.discounted_return,
                "interaction_time": event.interaction_time,
                "samples": event.samples,
                "ended_at": event.ended_at,
                "exploration": event.exploration,
            }
        case Evaluated():
            # with what else a curve may be drawn against: updates so far, the session's compute seconds
            return {**event.point, "updates": event.updates, "wall": (event.compute or {}).get("wall")}
        case TrialFaulted(reason=reason):
            return {"fault": reason}
        case StageDone():
            fields = ("updates", "total_updates", "seconds", "mean_abs_td", "samples")
            return {k: getattr(event, k) for k in fields if getattr(event, k) is not None}


@dataclass(frozen=True)
class RigLink:
    """How a worker reaches rigs: the endpoints to connect to (the lab's own router, or the deployment's)
    with the Zenoh mode and credentials for them, the key prefix, the offline timeout, and the real-time
    priority of its control loop during trials (backend.rigs.realtime; 0 = normal)."""

    connect: tuple[str, ...] = ()
    mode: str = "peer"
    user: str | None = None
    password: str | None = field(default=None, repr=False)
    prefix: str = "erlab/rigs"
    timeout: float = 1.0
    priority: int = 50
    missed_limit: float = 0.05


EXIT_INFRASTRUCTURE = 75
"""The exit code of a worker whose run broke for a cause outside the session (its storage, the OS, memory):
the pool resumes such a session once by itself."""
EXIT_FENCED = 71
"""The exit code of a worker whose run was fenced out (another run owns the session): it wrote nothing more."""
EXIT_DISK_FULL = 74
"""The exit code of a worker whose run met a full disk: the session fails (a resume would meet it again
until space is freed), and the pool, which frees the disk's reserve, records it when the worker could not."""
"""The exit code of a worker whose run was fenced out (another run owns the session): it wrote nothing more."""
MAX_SIMULATED_FAULTS = 3
"""Trajectories in a row a simulated plant may fault before its session fails."""


class PlantRunError(Exception):
    """A simulated plant that keeps producing what cannot be learned from (non-finite data, exceptions)."""


FAILS = (ConfigError, RigError, PlantRunError, PluginError)
"""Errors a resume would repeat: the session fails. Anything else interrupts it, resumable."""
INFRASTRUCTURE = (StorageError, OSError, MemoryError)


@dataclass(frozen=True)
class WorkerJob:
    """What a worker is told at its start: the session, the run epoch the server took for it (every write
    carries it), and who its server is."""

    db_path: str
    session_id: int
    epoch: int
    server_pid: int
    death_signal: int | None
    link: RigLink = field(default_factory=RigLink)


def worker_main(job: WorkerJob, pause: MpEvent, stop: MpEvent, channel: Any, lifeline: Any) -> None:
    """Run or resume one session until it finishes, or pause/stop is asked (checked between steps; on a rig,
    a stop also ends whatever the rig is doing at once: ``RemotePlant`` checks it before every command and
    action). ``channel`` is this worker's own pipe to the server; ``lifeline`` ends when the server does."""
    from backend.recording import Recorder, load_session
    from learners.kernels import compute_backend

    session_id, epoch = job.session_id, job.epoch
    remote: Any = None

    def orphaned() -> None:  # the server is gone: nothing may drive its rig now
        stop.set()
        if remote is not None:
            remote.go_safe_quietly(latch=False)

    bind_to_server(job.server_pid, lifeline, death_signal=job.death_signal, on_orphaned=orphaned)
    events = Outbox(channel)
    # Learning is batch work: let the server, its streams and real-time rig loops go first.
    with contextlib.suppress(OSError):
        os.nice(5)
    repo = Repository(job.db_path)
    exit_code = 0

    def finish(status: str, error: str | None = None, paused_by: str | None = None) -> None:
        # the server may have marked the session stopped already (the emergency stop): a stop is final
        if stop.is_set():
            status, error, paused_by = "stopped", None, None
        written = repo.set_status(
            session_id, status, error=error, paused_by=paused_by, unless=("stopped",), epoch=epoch
        )
        if not written:
            return  # stopped by the server, which said so already
        message: dict[str, Any] = {"status": status}
        if error is not None:
            message["error"] = error
        if paused_by is not None:
            message["paused_by"] = paused_by
        events.put(("status", session_id, message))

    try:
        rec = repo.get_session(session_id)
        refused = plant_identity.run_refusal(repo, rec)
        if refused is not None:
            raise PlantRunError(refused)
        plant = None
        eval_states = None
        if rec.source.startswith("rig:"):
            remote = _open_rig(rec.source[4:], rec.config.get("rig", {}), job.link, stop)
            plant = remote
            if remote.spec.x0_eval_real is not None:
                eval_states = remote.spec.x0_eval_real  # the paper's real-system evaluation set

        def progress(fraction: float) -> None:
            events.put(("stage_progress", session_id, {"l": session.l, "fraction": fraction}))

        session = load_session(
            repo,
            session_id,
            plant,
            eval_states=eval_states,
            observer=StateFeed(session_id, events),
            progress=progress,
        )
        repo.add_to_placement(
            session_id, {"backend": compute_backend(rec.algorithm, rec.config, session.spec)}, epoch=epoch
        )
        if remote is not None:
            session.warm_up()
            remote.arm()  # this run was asked for by a user (or resumes after the rig came back)
        repo.discard_after(session_id, session.l, epoch=epoch)
        if not repo.set_status(session_id, "running", unless=("stopped",), epoch=epoch):
            raise Halted("stopped before it ran")
        events.put(("status", session_id, {"status": "running", "trajectories": session.l}))
        recorder = Recorder(repo, session_id, session, epoch=epoch)
        final, reason, cause = "finished", None, None
        faults = 0
        while not session.done:
            if stop.is_set():
                final = "stopped"
                break
            if pause.is_set():
                final, cause = "paused", "user"
                break

            def forward(event: Event) -> None:
                recorder(event)
                events.put((event.kind, session_id, summarize(event)))

            session.last_fault = None
            if remote is not None:
                remote.pending_hold = None
            session.step(forward)
            recorder.snapshot()
            events.put(
                ("snapshot", session_id, {"l": session.l, "interaction_time": session.interaction_time})
            )
            if remote is None:
                # a simulated plant's fault (a NaN, an exception in a plug-in's env): that trial is not
                # learned from; repeated, the session fails naming the plant, the trajectory and the step
                faults = faults + 1 if session.last_fault is not None else 0
                if faults >= MAX_SIMULATED_FAULTS:
                    raise PlantRunError(
                        f"plant {rec.plant}: trajectory {session.l}: {session.last_fault} "
                        f"({faults} trajectories in a row faulted)"
                    )
                continue
            hold = session.last_fault or remote.pending_hold
            if hold is not None:
                final, reason, cause = "paused", hold, "rig"
                break
        finish(final, reason, cause)
    except Halted:
        exit_code = _finish_quietly(finish, "stopped")
    except RigConflict as exc:
        exit_code = _finish_quietly(finish, "paused", str(exc), "rig_conflict")
    except RigOffline as exc:
        # committed trajectories stay; the trial that was running is not stored (it had no learning stage)
        exit_code = _finish_quietly(finish, "paused", str(exc), "rig_offline")
    except RigHold as exc:
        exit_code = _finish_quietly(finish, "paused", str(exc), "rig")
    except FencedError:
        exit_code = EXIT_FENCED  # another run owns the session now: this one writes nothing more
    except Exception as exc:  # a failing session must say why, not take the pool down
        reason = f"{type(exc).__name__}: {exc}"
        status = "failed" if isinstance(exc, (*FAILS, DiskFullError)) else "interrupted"
        exit_code = EXIT_INFRASTRUCTURE if isinstance(exc, INFRASTRUCTURE) else 0
        code = _finish_quietly(finish, status, reason)
        if isinstance(exc, DiskFullError) and code != EXIT_FENCED:
            exit_code = EXIT_DISK_FULL  # the pool records it if this worker could not
        elif code:
            # the database itself failed: the pool hears why, and marks the session when it can
            events.put(("status", session_id, {"status": status, "error": reason}))
            exit_code = code if code == EXIT_FENCED else EXIT_INFRASTRUCTURE
    finally:
        if remote is not None:
            remote.go_safe_quietly(latch=stop.is_set())
            with contextlib.suppress(Exception):
                remote.close()
                remote.session.close()  # an open Zenoh session would keep the process from exiting
        with contextlib.suppress(Exception):
            repo.close()
        events.close()
    if exit_code:
        sys.exit(exit_code)


def _finish_quietly(finish: Any, *args: Any) -> int:
    """``finish`` for a run that ended by an exception: 0 when its status was written, else the exit code
    that says why not (fenced out, or the storage failed)."""
    try:
        finish(*args)
        return 0
    except FencedError:
        return EXIT_FENCED
    except Exception:
        return EXIT_INFRASTRUCTURE


def _open_rig(rig_id: str, options: dict[str, Any], link: RigLink, stop: MpEvent) -> Any:
    from backend.rigs.realtime import RealtimeScheduling
    from backend.rigs.remote import RemotePlant
    from backend.zenoh_peer import ZenohPeer

    peer = ZenohPeer(connect=list(link.connect), mode=link.mode, user=link.user, password=link.password)
    peer.open()
    if peer.session is None:
        raise RigOffline(f"rig {rig_id} offline: {peer.error}")
    try:
        return RemotePlant(
            peer.session,
            rig_id,
            prefix=link.prefix,
            timeout=link.timeout,
            teleport=bool(options.get("teleport", False)),
            realtime=RealtimeScheduling(link.priority),
            halt=stop,
            missed_limit=link.missed_limit,
        )
    except RigError:
        with contextlib.suppress(Exception):
            peer.close()
        raise
    except Exception as exc:
        with contextlib.suppress(Exception):
            peer.close()
        raise RigError(f"rig {rig_id}: {exc}") from exc


class StateFeed:
    """The live plant state (and camera frame) of the running trial, at most FEED_HZ messages a second."""

    FEED_HZ = 30.0

    def __init__(self, session_id: int, events: Any) -> None:
        self.session_id = session_id
        self.events = events
        self.last = 0.0

    def __call__(self, l: int, tau: int, x: Any, u: Any, r: float, info: dict[str, Any]) -> None:
        frame = info.get("frame_jpeg", info.get("frame"))
        jpeg = None if frame is None else jpeg_base64(frame)
        if jpeg is not None:
            # every sample's frame, for the trajectory's replay (the plant's own rate: 25 a second for the
            # goalkeeper, however fast the simulation runs; the live feed below is wall-clock throttled)
            self.events.put(("camera_frame", self.session_id, camera_frame(l, tau, x, jpeg, info)))
        now = time.monotonic()
        if now - self.last < 1.0 / self.FEED_HZ:
            return
        self.last = now
        message: dict[str, Any] = {
            "l": l,
            "tau": tau,
            "x": x.tolist(),
            "u": u.tolist(),
            "r": r,
            "t": time.time(),
        }
        # a simulator's rendered frame, or a rig's JPEG as it sent it
        if jpeg is not None:
            message["frame_jpeg"] = jpeg
            message["ball_visible"] = bool(info.get("ball_visible", False))
            if info.get("ball_pixel") is not None:
                message["ball_pixel"] = list(info["ball_pixel"])
        self.events.put(("state", self.session_id, message))


def camera_frame(l: int, tau: int, x: Any, jpeg: str, info: dict[str, Any]) -> dict[str, Any]:
    """One sample's camera frame as the lab keeps it (backend/services/camera_log.py)."""
    pixel = info.get("ball_pixel")
    return {
        "l": l,
        "tau": tau,
        "jpeg": jpeg,
        "visible": bool(info.get("ball_visible", False)),
        "pixel": None if pixel is None else [float(v) for v in pixel],
        "theta_b": float(x[0]),
    }

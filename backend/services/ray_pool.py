"""The Ray executor: simulated sessions run as Ray actors on a cluster, one CPU each, while the lab stays
the one writer of its SQLite file.

For each session the lab reads what a resume needs (``recording.stored_job``), starts a ``SessionActor``
(``ray_worker.py``) with it, and a lab thread drains the actor's outbox, committing every trajectory (one
transaction, as a local worker does), evaluation and snapshot, and forwarding each event's summary to the
pool's monitor, which publishes it as for a local worker. Rig sessions stay on the lab's local workers:
they must be near the rig's network (docs: a Ray node that declares ``rig:<id>`` as a custom resource is
the way to place one near its rig).

The lab's queue semantics hold: sessions wait in the lab's queue, in submission order, until the cluster
has a CPU free (its CPU count, read every few seconds); pause and stop are messages the actor checks
between steps. A node lost mid-session (the actor's process killed, or the node removed) leaves the
committed trajectories and snapshots; the session is marked interrupted and queued again, and resumes on
another node from them, bit-exact. A lost connection to the cluster does the same for every running
session, and the queue waits until the cluster answers again.
"""

from __future__ import annotations

import logging
import os
import signal
import threading
import time
from pathlib import Path
from typing import Any

from backend.lifecycle import lifecycle
from backend.recording import stored_job
from backend.services.hub import EventHub
from backend.services.ingest import OUTBOX_BYTES, Ingest, drain_session
from backend.services.worker_process import RigLink
from backend.services.workers import BATCH, WorkerPool, _Running
from plants.registry import plugin_environment
from storage import FencedError, NotFoundError, Repository

log = logging.getLogger(__name__)

# Without this, any Ray call made while the lab is not connected (a drain, a kill, a resource read between a
# lost head and the next join) starts Ray's auto-init, which attaches the lab as a *driver* to whatever
# cluster this machine last ran, possibly the dead one, and blocks there for minutes (seen: a session's
# thread stuck, the lab never joining its head again). The lab connects only through ``connect``.
os.environ.setdefault("RAY_ENABLE_AUTO_CONNECT", "0")

BLAS_ONE_THREAD = {var: "1" for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
"""As the local workers: one CPU per session, so one BLAS thread."""
RESOURCES_EVERY = 2.0
"""Seconds between reads of the cluster's CPU count (and checks that it answers)."""
RESET_SECONDS = 2.0
"""How long the lab waits for an idle actor to answer before it starts a fresh one for a waiting session."""
IDLE_ACTOR_SECONDS = 10.0
"""How long an actor whose session ended waits for the next one (a fresh actor costs 1-2 s to start and
import the learners) before it is ended and its CPU given back to the cluster."""


def connect(address: str | None, *, num_cpus: int | None = None) -> None:
    """Join the Ray cluster at ``address`` as a Ray Client ('ray://host:10001': the lab outlives the head
    and joins again when it is back; ``Settings`` refuses a driver address), or start a local instance on
    loopback when it is empty. Token authentication stays as the cluster has it: the token is read from
    ``RAY_AUTH_TOKEN`` / ``RAY_AUTH_TOKEN_PATH`` / ``~/.ray`` by Ray itself."""
    import ray

    if ray.is_initialized():
        return
    # ray.init takes SIGTERM and SIGINT for itself (an exit at once): the server's own handlers, which let
    # the pool mark its sessions interrupted on the way out, stay
    kept = _signal_handlers()
    try:
        if address:
            ray.init(address=address, namespace="erlab", log_to_driver=False)
        else:
            ray.init(
                num_cpus=num_cpus,
                namespace="erlab",
                include_dashboard=False,
                log_to_driver=False,
                _node_ip_address="127.0.0.1",
            )
    finally:
        for signum, handler in kept.items():
            signal.signal(signum, handler)


def _signal_handlers() -> dict[int, Any]:
    if threading.current_thread() is not threading.main_thread():
        return {}  # only the main thread may set them (and ray.init sets none elsewhere)
    return {signum: signal.getsignal(signum) for signum in (signal.SIGTERM, signal.SIGINT)}


class _ActorFlag:
    """A pause or stop for a session on a Ray node: kept here, and told to its actor."""

    def __init__(self, run: RaySessionRun, which: str) -> None:
        self._run, self._which = run, which
        self._set = threading.Event()

    def set(self) -> None:
        self._set.set()
        self._run.tell(self._which)

    def is_set(self) -> bool:
        return self._set.is_set()


def _kill(actor: Any) -> None:
    import ray

    try:
        ray.kill(actor)
    except Exception:  # the actor or the cluster is gone already
        log.debug("kill of an actor", exc_info=True)


class RaySessionRun:
    """One session on a Ray node, seen from the lab: the actor, and the thread that drains it into the
    database. It quacks like a worker process (``is_alive``, ``join``, ``exitcode``) for the pool."""

    def __init__(self, pool: RayPool, session_id: int) -> None:
        self.pool = pool
        self.session_id = session_id
        self.pause = _ActorFlag(self, "pause")
        self.stop = _ActorFlag(self, "stop")
        self.requeue = False
        self.epoch: int | None = None
        self.placement: dict[str, Any] = {"executor": "ray", "node": None, "host": None}
        self._actor: Any = None
        self._actor_lock = threading.Lock()
        self._exitcode: int | None = None
        self._thread = threading.Thread(target=self._drive, name=f"erlab-ray-{session_id}", daemon=True)

    # --- the worker face ---------------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    @property
    def pid(self) -> int | None:
        pid = self.placement.get("pid")
        return int(pid) if pid is not None else None

    @property
    def exitcode(self) -> int | None:
        return self._exitcode

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def join(self, timeout: float | None = None) -> None:
        self._thread.join(timeout)

    def terminate(self) -> None:
        self.tell("stop")
        with self._actor_lock:
            actor = self._actor
        if actor is not None:
            import ray

            ray.kill(actor)

    def tell(self, which: str) -> None:
        with self._actor_lock:
            actor = self._actor
        if actor is not None:
            getattr(actor, which).remote()

    # --- the lab thread ----------------------------------------------------------------------------
    def _drive(self) -> None:
        import ray
        from ray.exceptions import RayActorError, RayError

        repo, sid = self.pool.repo, self.session_id
        reusable = False
        try:
            # a run of its own: a drain of an earlier run of this session (a node thought lost that is still
            # alive) can commit nothing from now on
            self.epoch = epoch = repo.begin_run(sid)
            job = stored_job(repo, sid)
            repo.discard_after(
                sid, job.resumes_at, epoch=epoch
            )  # what ran after the last snapshot runs again
            with self._actor_lock:
                self._actor = self.pool.take_actor()
                actor = self._actor
            if self.stop.is_set() or self.pause.is_set():
                self.tell("stop" if self.stop.is_set() else "pause")
            result_ref = actor.run.remote(job)
            self.placement = ray.get(actor.where.remote(job.plant, job.algorithm, job.config))
            # the session's record says where each run of it went (a resume may go to another node)
            repo.set_placement(sid, self.placement, epoch=epoch)
            self._status("running", trajectories=job.resumes_at, placement=self.placement)
            drain_session(
                self.pool.ingest,
                sid,
                epoch,
                lambda wait, gather: ray.get(actor.drain.remote(wait, gather)),
                lambda: bool(ray.wait([result_ref], timeout=0)[0]),
            )
            status, error = ray.get(result_ref)
            self._note_backpressure()
            reusable = status != "failed"  # a session that raised leaves its actor in a state unknown
            self._finish(status, error)
        except RayActorError as exc:
            self._lost(f"its Ray worker was lost ({type(exc).__name__}); it resumes from its last snapshot")
        except (RayError, ConnectionError) as exc:
            self._lost(f"the lab lost the Ray cluster ({type(exc).__name__}); it resumes when it is back")
        except NotFoundError:
            pass  # deleted meanwhile
        except FencedError:
            self.tell("stop")  # another run owns the session: this one commits nothing more
        except Exception as exc:
            log.exception("ray session %s", sid)
            self._finish("failed", f"{type(exc).__name__}: {exc}")
        finally:
            with self._actor_lock:
                actor, self._actor = self._actor, None
            if actor is not None:
                if reusable:
                    self.pool.give_back(actor)
                else:
                    _kill(actor)
            self.pool.ingest.forget(sid)
            self._exitcode = 0

    def _note_backpressure(self) -> None:
        """Say in the session's log how long it waited for the lab, if it did (its live status said it
        while it ran: ``ingest`` of the session)."""
        load = self.pool.ingest.session(self.session_id)
        if load is not None and load["waited_s"] > 0:
            self.pool.repo.log_event(
                self.session_id,
                "warning",
                "backpressure",
                f"waited {load['waited_s']:.1f} s for the lab to commit its steps (the lab was behind)",
                load,
            )

    def _status(self, status: str, **data: Any) -> None:
        if self.pool.repo.set_status(self.session_id, status, unless=("stopped",), epoch=self.epoch):
            self.pool.events.put(("status", self.session_id, {"status": status, **data}))
        else:  # stopped by the server before it ran: the actor ends at its first check
            self.stop.set()

    def _finish(self, status: str, error: str | None) -> None:
        """As a local worker ends: the server's 'stopped' is final, a pause says whose."""
        if self.stop.is_set():
            status, error = "stopped", None
        paused_by = "user" if status == "paused" else None
        if not self.pool.repo.set_status(
            self.session_id, status, error=error, paused_by=paused_by, unless=("stopped",), epoch=self.epoch
        ):
            return
        message: dict[str, Any] = {"status": status}
        if error is not None:
            message["error"] = error
        if paused_by is not None:
            message["paused_by"] = paused_by
        self.pool.events.put(("status", self.session_id, message))

    def _lost(self, reason: str) -> None:
        if self.stop.is_set() or self.pause.is_set():
            self._finish("stopped" if self.stop.is_set() else "paused", None)
            return
        if self.pool.repo.set_status(
            self.session_id, "interrupted", error=reason, unless=("stopped",), epoch=self.epoch
        ):
            self.pool.events.put(("status", self.session_id, {"status": "interrupted", "error": reason}))
            self.requeue = True
        self.pool.cluster_suspect()


class RayPool(WorkerPool):
    """A ``WorkerPool`` whose simulated sessions run on a Ray cluster (rig sessions on local workers)."""

    def __init__(
        self,
        db_path: Path,
        repo: Repository,
        hub: EventHub,
        *,
        address: str | None,
        size: int | None = None,
        link: RigLink | None = None,
        outbox_bytes: int = OUTBOX_BYTES,
    ) -> None:
        self.address = address
        self.outbox_bytes = outbox_bytes
        self._cluster_cpus = 0
        self._wake = threading.Event()
        self._idle: list[tuple[Any, float]] = []
        self._idle_lock = threading.Lock()
        self._joined = threading.Event()
        self._unreachable_since: float | None = None
        self._join_error: str | None = None
        if not address:
            connect(None, num_cpus=size or os.cpu_count() or 1)  # the lab's own instance: here, at once
            self._joined.set()
            self._refresh_cpus()
        # before the pool starts: a session it resumes at once commits through it
        self.ingest = Ingest(repo, lambda sid, notices: self._events.put((BATCH, sid, {"notices": notices})))
        super().__init__(db_path, repo, hub, size=size, link=link)
        # a cluster is joined by the watcher: a lab whose cluster does not answer yet starts all the same,
        # serves, queues its sessions, and joins when the cluster appears
        self._watch = threading.Thread(target=self._watch_cluster, name="erlab-ray-watch", daemon=True)
        self._watch.start()

    @property
    def events(self) -> Any:
        return self._events

    # --- room on the cluster ------------------------------------------------------------------------
    def _refresh_cpus(self) -> int:
        """Read the cluster's CPUs (0 while it does not answer); outside the pool's lock, a call to the
        cluster may take a while."""
        try:
            import ray

            self._cluster_cpus = int(ray.cluster_resources().get("CPU", 0))
        except Exception:
            self._cluster_cpus = 0
        return self._cluster_cpus

    def _on_ray(self) -> int:
        return sum(1 for r in self._running.values() if not r.source.startswith("rig:"))

    def _has_room(self, source: str) -> bool:
        if source.startswith("rig:"):
            rigs = sum(1 for r in self._running.values() if r.source.startswith("rig:"))
            return rigs < self.size
        return self._on_ray() < self._cluster_cpus

    def _any_room(self) -> bool:
        return True  # the rig and the cluster sessions have room of their own: look through the queue

    def _launch(self, session_id: int, experiment_id: int | None, source: str) -> _Running:
        if source.startswith("rig:"):
            return super()._launch(session_id, experiment_id, source)
        run = RaySessionRun(self, session_id)
        run.start()
        return _Running(
            run,
            run.pause,
            run.stop,
            experiment_id,
            source,
            requeue=lambda: run.requeue,
            placement=run.placement,
        )

    def placement(self, session_id: int) -> dict[str, Any] | None:
        with self._lock:
            running = self._running.get(session_id)
        if running is None:
            return None
        if isinstance(running.process, RaySessionRun):
            return dict(running.process.placement)
        return None if running.placement is None else dict(running.placement)

    def ingest_of(self, session_id: int) -> dict[str, Any] | None:
        return self.ingest.session(session_id)

    def state(self) -> dict[str, Any]:
        out = super().state()
        out["executor"] = "ray"
        out["cluster_cpus"] = self._cluster_cpus
        out["cluster"] = "joined" if self._joined.is_set() and self._cluster_cpus else "unreachable"
        out["ingest"] = self.ingest.report()
        return out

    def problems(self) -> list[str]:
        out = super().problems()
        since = self._unreachable_since
        if since is not None:
            why = f": {self._join_error}" if self._join_error else ""
            out.append(
                f"the Ray cluster at {self.address} has not answered for {time.monotonic() - since:.0f} s{why}; "
                "simulated sessions wait in the queue until it does"
            )
        return out

    # --- actors: started once, reused by the sessions after --------------------------------------------
    def take_actor(self) -> Any:
        """An idle actor, reset for a new session, or a new one. An idle actor that does not answer within
        ``RESET_SECONDS`` (lost with its node) is ended at once, so that it holds no CPU a waiting session
        needs, and the next is tried."""
        import ray

        from backend.services.ray_worker import SessionActor

        while True:
            with self._idle_lock:
                if not self._idle:
                    break
                actor, _ = self._idle.pop()
            try:
                ray.get(actor.reset.remote(), timeout=RESET_SECONDS)
                return actor
            except Exception:  # lost with its node meanwhile: try the next, or start one
                _kill(actor)
        remote = ray.remote(SessionActor).options(
            num_cpus=1,
            max_concurrency=4,
            max_restarts=0,
            # the lab's plug-ins and plant files reach the actor as they reach a local worker
            runtime_env={"env_vars": {**BLAS_ONE_THREAD, **plugin_environment()}},
        )
        return remote.remote(self.outbox_bytes)

    def give_back(self, actor: Any) -> None:
        with self._idle_lock:
            self._idle.append((actor, time.monotonic()))
        self._start_waiting()  # the next session in the queue may take it

    def _end_idle(self, older_than: float) -> None:
        now = time.monotonic()
        with self._idle_lock:
            ending = [a for a, since in self._idle if now - since >= older_than]
            self._idle = [(a, since) for a, since in self._idle if now - since < older_than]
        for actor in ending:
            _kill(actor)

    # --- the cluster's health -----------------------------------------------------------------------
    def cluster_suspect(self) -> None:
        """A session lost its node or the cluster: read the resources again now."""
        self._wake.set()

    def _watch_cluster(self) -> None:
        """Joins the cluster (again and again until it answers), then every few seconds: the CPU count
        (sessions queued for want of room start when there is), and the connection (joined again when
        the cluster came back)."""
        if not self._joined.is_set():
            self._unreachable_since = time.monotonic()
        while not self._closing:
            if not self._joined.is_set() or (self._refresh_cpus() == 0 and self.address):
                if self._unreachable_since is None:
                    self._unreachable_since = time.monotonic()
                self._rejoin()
                if self._refresh_cpus() > 0:
                    self._joined.set()
                    self._unreachable_since, self._join_error = None, None
            self._start_waiting()
            self._end_idle(IDLE_ACTOR_SECONDS)
            self._wake.wait(RESOURCES_EVERY)
            self._wake.clear()

    def _rejoin(self) -> None:
        import ray

        with self._idle_lock:
            self._idle.clear()  # the actors of the old connection are gone with it
        try:
            ray.shutdown()
            connect(self.address)
            lifecycle("ray.joined", address=self.address)
        except Exception as exc:
            self._join_error = f"{type(exc).__name__}: {str(exc)[:200]}"
            log.warning("Ray cluster at %s does not answer: %s", self.address, exc)

    def shutdown(self, timeout: float = 30.0) -> None:
        super().shutdown(timeout)
        self._wake.set()
        self._end_idle(0.0)
        import ray

        try:
            ray.shutdown()  # leaves a cluster the lab joined; ends the local instance it started
        except Exception:
            log.warning("ray.shutdown", exc_info=True)

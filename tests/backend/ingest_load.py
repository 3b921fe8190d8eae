"""Synthetic sessions that feed the lab's ingest path as Ray actors do, without a cluster: cheap enough that
200 of them fit on this machine.

Producer processes (``producers``) each host a share of the sessions. Each session has the actors' own
bounded outbox (``ingest.StepOutbox``), filled by a thread at a chosen rate with pendulum-sized steps in
the storage layout (300 samples, θ of 3 × 121, a snapshot state like a real one); the lab's side connects
to it over loopback and runs the lab's own loop (``ingest.drain_session``: the same drains, the same
``Ingest.commit``, the same group-committed transactions) with one thread per session, as the Ray
executor does. Only the transport differs: a ``multiprocessing`` connection (pickle) instead of a Ray call
(Ray's pickle with out-of-band buffers).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import queue
import resource
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Client, Connection, Listener
from typing import Any

import numpy as np

from backend.services.hub import EventHub
from backend.services.ingest import (
    OUTBOX_BYTES,
    SNAPSHOT_EVERY_STEPS,
    Drained,
    Ingest,
    Notice,
    SessionStep,
    StepOutbox,
    drain_session,
)
from storage import Repository, Snapshot
from storage.steps import StepRows, evaluation_row, snapshot_row, trajectory_rows
from tests.storage.helpers import block as sample_block

SAMPLES = 300
EVALUATE_EVERY = 8


@dataclass(frozen=True)
class Load:
    sessions: int
    steps: int
    """Steps per session."""
    rate: float | None = None
    """Steps a second per session (a paper pendulum session makes ~38); None: as fast as the lab takes them."""
    producers: int = 2
    outbox_bytes: int = OUTBOX_BYTES
    snapshot_every: int = SNAPSHOT_EVERY_STEPS
    """A snapshot with every snapshot_every-th step (and the last), as the Ray actor makes them."""


@dataclass
class Result:
    sessions: int
    steps: int
    seconds: float
    lab_cpu_seconds: float
    commit_ms_p50: float
    commit_ms_p99: float
    lab_rss_peak_mb: float
    lab_in_flight_peak_bytes: int
    outbox_peak_bytes: int
    """The largest any session's outbox held (on the producers' side)."""
    max_lag_s: float
    max_waiting: int
    """The most sessions the report showed waiting for the lab at once."""
    producer_cpu_seconds: float = 0.0
    """What the producer processes used (they share the machine with the lab)."""
    reports: list[dict[str, Any]] = field(default_factory=list)

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds

    @property
    def cpu_ms_per_step(self) -> float:
        return 1e3 * self.lab_cpu_seconds / max(self.steps, 1)


def template_step(l: int, rng: np.random.Generator) -> tuple[StepRows, bytes]:
    block = sample_block(l, SAMPLES, seed=int(rng.integers(2**31)))  # a pendulum trajectory
    trajectory, samples = trajectory_rows(block)
    state = {
        "l": l,
        "k": l * SAMPLES,
        "rng": {"state": {"state": 2**120, "inc": 2**100}},
        "curve": [[0.0, -2000.0]] * 20,
    }
    snap = snapshot_row(Snapshot(l, l * 1.5, rng.normal(size=(3, 121)), state, l * 3000, {"epsilon": 0.3}))
    return StepRows(l, trajectory, samples, [], snap), snap[2]


def _copy(row: tuple[Any, ...]) -> tuple[Any, ...]:
    # a blob object of its own per step, as a real one has (pickle would send a shared one only once)
    return tuple(bytes(memoryview(v)) if isinstance(v, bytes) else v for v in row)


def synthetic_step(template: StepRows, theta: bytes, l: int, load: Load) -> SessionStep:
    """Step l of a synthetic session: copies of the template's blobs (cheap to make), its own l."""
    assert template.trajectory is not None and template.samples is not None and template.snapshot is not None
    t, s, snap = template.trajectory, _copy(template.samples), template.snapshot
    rows = StepRows(
        l,
        (l, (l - 1) * SAMPLES, *t[2:]),
        (l, (l - 1) * SAMPLES, *s[2:]),
        [
            evaluation_row(
                l=l, interaction_time=l * 1.5, average_return=-1500.0, returns=[-1500.0] * 36, extra=None
            )
        ]
        if l % EVALUATE_EVERY == 0
        else [],
        (l, l * 1.5, bytes(memoryview(theta)), *snap[3:])
        if l % load.snapshot_every == 0 or l == load.steps
        else None,
    )
    notices = [
        ("trajectory", {"l": l, "length": SAMPLES, "return": -100.0, "interaction_time": l * 1.5}),
        ("stage", {"updates": 3000}),
    ]
    if rows.snapshot is not None:
        notices.append(("snapshot", {"l": l, "interaction_time": l * 1.5}))
    return SessionStep(rows, notices)


def _feed(outbox: StepOutbox, load: Load, done: threading.Event, peak: list[int]) -> None:
    rng = np.random.default_rng(os.getpid())
    template, theta = template_step(1, rng)
    start = time.monotonic()
    for l in range(1, load.steps + 1):
        if load.rate is not None:
            delay = start + l / load.rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        outbox.put_step(synthetic_step(template, theta, l, load))
        peak[0] = max(peak[0], outbox.held_bytes)
    outbox.end()
    done.set()


def _serve(conn: Connection, load: Load) -> None:
    """One session, as its actor: fed by a thread, drained by the lab's requests."""
    outbox = StepOutbox(limit_bytes=load.outbox_bytes)
    done = threading.Event()
    peak = [0]
    threading.Thread(target=_feed, args=(outbox, load, done, peak), daemon=True).start()
    with contextlib.suppress(EOFError, OSError):
        while True:
            wait, gather = conn.recv()
            finished = done.is_set()  # before the drain: what it leaves is drained after
            drained = outbox.drain(wait, gather)
            conn.send((drained, finished, peak[0]))


def producer_main(address: tuple[str, int], authkey: bytes, count: int, load: Load) -> None:
    with Listener(address, authkey=authkey) as listener:
        threads = []
        for _ in range(count):
            conn = listener.accept()
            thread = threading.Thread(target=_serve, args=(conn, load), daemon=True)
            thread.start()
            threads.append(thread)
        for thread in threads:
            thread.join()


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def run_load(
    repo: Repository,
    load: Load,
    *,
    free_port: Any,
    before: Callable[[], None] | None = None,
    during: Callable[[Ingest], None] | None = None,
) -> Result:
    """Run ``load`` through a fresh ``Ingest`` on ``repo`` and measure the lab's side of it. ``before``:
    called once the producers are connected, before the lab drains them (a fault to begin with);
    ``during``: run on a thread of its own while the sessions run (to watch)."""
    # the lab's path for what a commit publishes: a queue, and a monitor thread that hands each message to
    # the event hub (with no subscriber: the cost of fan-out to browsers is the hub's, not the ingest's)
    hub, messages = EventHub(), queue.Queue[tuple[int, list[Notice]] | None]()

    def monitor() -> None:
        while (message := messages.get()) is not None:
            sid, notices = message
            for kind, data in notices:
                hub.publish(f"session:{sid}", {"type": kind, "session": sid, **data})

    monitor_thread = threading.Thread(target=monitor, daemon=True)
    monitor_thread.start()
    ingest = Ingest(repo, lambda sid, notices: messages.put((sid, notices)))
    sids = [
        repo.create_session(plant="pendulum", algorithm="er-q-samples", config={}, seed=i)
        for i in range(load.sessions)
    ]
    epochs = {sid: repo.begin_run(sid) for sid in sids}
    authkey = secrets.token_bytes(16)
    shares = [sids[i :: load.producers] for i in range(load.producers)]
    ctx = mp.get_context("spawn")
    procs, addresses = [], []
    for share in shares:
        address = ("127.0.0.1", free_port())
        proc = ctx.Process(target=producer_main, args=(address, authkey, len(share), load), daemon=True)
        proc.start()
        procs.append(proc)
        addresses.append(address)
    conns: dict[int, Connection] = {}
    for share, address in zip(shares, addresses, strict=True):
        for sid in share:
            for _ in range(200):
                try:
                    conns[sid] = Client(address, authkey=authkey)
                    break
                except ConnectionRefusedError:
                    time.sleep(0.05)
    peaks: dict[int, int] = {}
    errors: list[BaseException] = []

    def drive(sid: int) -> None:
        conn = conns[sid]
        finished = [False]

        def drain(wait: float, gather: float) -> Drained:
            conn.send((wait, gather))
            drained, finished[0], peaks[sid] = conn.recv()
            return drained

        try:
            drain_session(ingest, sid, epochs[sid], drain, lambda: finished[0])
        except BaseException as exc:
            errors.append(exc)
        finally:
            conn.close()

    reports: list[dict[str, Any]] = []
    rss = [_rss_mb()]
    stop = threading.Event()

    def watch() -> None:
        while not stop.wait(0.5):
            reports.append(ingest.report())
            rss[0] = max(rss[0], _rss_mb())

    watcher = threading.Thread(target=watch, daemon=True)
    children0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu0, t0 = time.process_time(), time.perf_counter()
    watcher.start()
    if before is not None:
        before()
    threads = [threading.Thread(target=drive, args=(sid,), daemon=True) for sid in sids]
    for thread in threads:
        thread.start()
    if during is not None:
        fault = threading.Thread(target=during, args=(ingest,), daemon=True)
        fault.start()
    for thread in threads:
        thread.join()
    if during is not None:
        fault.join()
    seconds, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    stop.set()
    watcher.join()
    messages.put(None)
    monitor_thread.join()
    for proc in procs:
        proc.join(10)
        if proc.is_alive():
            proc.kill()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    producer_cpu = children.ru_utime + children.ru_stime - children0.ru_utime - children0.ru_stime
    if errors:
        raise errors[0]
    final = ingest.report()
    return Result(
        sessions=load.sessions,
        steps=ingest.steps_total,
        seconds=seconds,
        lab_cpu_seconds=cpu,
        commit_ms_p50=final["commit_ms_p50"],
        commit_ms_p99=final["commit_ms_p99"],
        lab_rss_peak_mb=rss[0],
        lab_in_flight_peak_bytes=ingest.peak_in_flight_bytes,
        outbox_peak_bytes=max(peaks.values(), default=0),
        max_lag_s=max((r["lag_s"] for r in reports), default=final["lag_s"]),
        max_waiting=max((r["waiting_for_lab"] for r in reports), default=0),
        reports=reports,
        producer_cpu_seconds=producer_cpu,
    )

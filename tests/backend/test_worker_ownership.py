"""Who owns a session, under the crashes users meet: real servers, real worker processes, real signals.

- A worker SIGKILLed while its channel is blocked (the server's reader stalled by SIGSTOP until a pipe is
  full, the state the one shared queue wedged the pool in: a killed writer holding its lock, and every
  later worker's exit waiting for that lock — checked against the old pool: "every worker reaped" failed)
  must not freeze the pool: every queued session still runs, the killed ones resume by themselves.
- The server SIGKILLed alone: its workers end by themselves within the bound, nothing writes after it,
  and a restarted server resumes the sessions bit-exact.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path

import httpx
import numpy as np

from backend.services.worker_link import ORPHAN_EXIT_SECONDS
from storage import Repository
from tests.conftest import start_server, stop_server
from tests.polling import poll_until, wait_status, wait_trajectories


def create(client: httpx.Client, **body: object) -> int:
    response = client.post("/api/sessions", json={"algorithm": "er-q-samples", **body})
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


def worker_pids(client: httpx.Client) -> dict[int, int]:
    return {int(s): int(p) for s, p in client.get("/api/health").json()["workers"]["pids"].items()}


def blocked_on_its_pipe(pid: int) -> bool:
    """Whether a thread of the process sleeps in a pipe write (its channel is full): the kernel's word."""
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except FileNotFoundError:
        return False
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/wchan") as fh:
                if "pipe" in fh.read():
                    return True
        except FileNotFoundError:
            continue
    return False


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(") ")[-1][0] != "Z"
    except FileNotFoundError:
        return False


def test_workers_killed_while_their_channels_are_full_never_wedge_the_pool(tmp_path: Path) -> None:
    srv = start_server(tmp_path / "lab", extra_env={"ERLAB_WORKERS": "2"})
    try:
        with srv.client() as client:
            # goalkeeper sessions: their state feed carries camera frames, which fill a pipe in a fraction
            # of a second once nobody reads it
            body = {"plant": "goalkeeper", "trajectories": 30, "params": {"eval_every": 15}}
            sids = [create(client, seed=i, **body) for i in range(4)]
            for sid in sids:
                assert client.post(f"/api/sessions/{sid}/start").status_code == 200
            pids = poll_until(lambda: len(p := worker_pids(client)) == 2 and p, 60, "two workers running")
            for sid in pids:
                wait_trajectories(client, sid, 1, timeout=60)
            os.kill(srv.process.pid, signal.SIGSTOP)  # the server's readers stall
            try:
                poll_until(
                    lambda: any(blocked_on_its_pipe(pid) for pid in pids.values()),
                    20,
                    "a worker blocked writing to a full channel (under a shared queue: holding its lock)",
                )
                for pid in pids.values():
                    os.kill(pid, signal.SIGKILL)
            finally:
                os.kill(srv.process.pid, signal.SIGCONT)
            for sid in sids:
                done = wait_status(client, sid, ("finished", "failed"), timeout=180)
                assert done["status"] == "finished", done
                assert done["progress"]["trajectories"] == 30
            for sid in pids:  # the killed ones: interrupted with the reason, resumed by the lab
                said = [e["message"] for e in client.get(f"/api/sessions/{sid}/events").json()]
                assert "interrupted: worker process ended with signal 9" in said, said
                assert "resumed by the lab after its worker died" in said
            # every slot given back (a finished worker is reaped as it exits)
            health = poll_until(
                lambda: (h := client.get("/api/health").json())["workers"]["running"] == [] and h,
                15,
                "every worker reaped",
            )
            assert health["status"] == "ok" and health["workers"]["status"] == "ok"
    finally:
        stop_server(srv)


def test_a_killed_server_leaves_no_writer_and_its_sessions_resume_bit_exact(tmp_path: Path) -> None:
    params = {"plant": "pendulum", "seed": 8, "trajectories": 300, "params": {"eval_every": 50}}
    srv = start_server(tmp_path / "a", extra_env={"ERLAB_WORKERS": "2"})
    try:
        with srv.client() as client:
            sid = create(client, **params)
            reference = create(client, **params)
            client.post(f"/api/sessions/{sid}/start")
            wait_trajectories(client, sid, 4, timeout=120)
            pid = worker_pids(client)[sid]
        srv.process.kill()  # the server alone: its worker is left as it was
        srv.process.wait()
        poll_until(lambda: not alive(pid), ORPHAN_EXIT_SECONDS + 1, "the orphaned worker gone")
    finally:
        if srv.process.poll() is None:
            stop_server(srv)
    with Repository(tmp_path / "a" / "erlab.db") as repo:
        stored = repo.get_session(sid).trajectories
    srv2 = start_server(tmp_path / "a")
    try:
        with srv2.client() as client:
            left = client.get(f"/api/sessions/{sid}").json()
            assert left["status"] == "interrupted" and left["progress"]["trajectories"] == stored
            assert left["error"] == "the server stopped while this session ran"
            assert client.post(f"/api/sessions/{sid}/resume").status_code == 200
            client.post(f"/api/sessions/{reference}/start")
            done = wait_status(client, sid, ("finished", "failed"), timeout=240)
            assert done["status"] == "finished", done
            wait_status(client, reference, ("finished",), timeout=240)
            assert (
                client.get(f"/api/sessions/{sid}/curve").json()
                == client.get(f"/api/sessions/{reference}/curve").json()
            )
            kinds = [e["kind"] for e in client.get(f"/api/sessions/{sid}/events").json()]
            assert kinds.count("placement") == 2  # two runs, one after the other
    finally:
        stop_server(srv2)
    with Repository(tmp_path / "a" / "erlab.db") as repo:
        a, b = repo.latest_snapshot(sid), repo.latest_snapshot(reference)
        assert a is not None and b is not None and a.l == b.l == 300
        np.testing.assert_array_equal(a.theta, b.theta)
        np.testing.assert_array_equal(repo.load_samples(sid)["x"], repo.load_samples(reference)["x"])
        assert repo.load_samples(sid)["k"].tolist() == list(range(300 * 300))


def test_a_pool_that_cannot_start_its_workers_says_degraded_and_recovers(tmp_path: Path) -> None:
    """Out of file descriptors (a real limit, set on the server with prlimit): the queued session cannot
    get its channel, and /api/health says degraded with the reason instead of "ok"; once the limit is
    back, the pool starts it by itself."""
    import resource

    srv = start_server(tmp_path / "lab", extra_env={"ERLAB_WORKERS": "1"})
    limits = resource.prlimit(srv.process.pid, resource.RLIMIT_NOFILE)
    try:
        with srv.client() as client:
            body = {"plant": "pendulum", "trajectories": 300, "params": {"eval_every": 100}}
            running, waiting = (
                create(client, **body),
                create(client, plant="pendulum", seed=1, trajectories=2),
            )
            client.post(f"/api/sessions/{running}/start")
            wait_trajectories(client, running, 2, timeout=60)
            client.post(f"/api/sessions/{waiting}/start")
            assert client.get("/api/health").json()["status"] == "ok"
            open_fds = len(os.listdir(f"/proc/{srv.process.pid}/fd"))
            resource.prlimit(srv.process.pid, resource.RLIMIT_NOFILE, (open_fds, limits[1]))
            os.kill(worker_pids(client)[running], signal.SIGKILL)  # its slot frees: the queue moves
            degraded = poll_until(
                lambda: (h := client.get("/api/health").json())["status"] == "degraded" and h,
                30,
                "health degraded",
            )
            assert "cannot start a worker" in degraded["problems"][0]
            assert "Too many open files" in degraded["problems"][0]
            # No reason without the token. Asked over the client's open connection: at this limit the
            # server has no descriptor to accept a new one with (a fresh connection was reset in CI).
            anonymous = client.build_request("GET", "/api/health")
            del anonymous.headers["authorization"]
            public = client.send(anonymous).json()
            assert public["status"] == "degraded" and public.get("problems") is None
            resource.prlimit(srv.process.pid, resource.RLIMIT_NOFILE, limits)
            assert wait_status(client, waiting, ("finished",), timeout=60)["progress"]["trajectories"] == 2
            assert client.get("/api/health").json()["status"] == "ok"
    finally:
        resource.prlimit(srv.process.pid, resource.RLIMIT_NOFILE, limits)
        stop_server(srv)

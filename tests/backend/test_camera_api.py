"""Issue 29, point 10: the camera was live only (a finished goalkeeper session showed a blank panel). The
frames the live feed carried are kept per trajectory, in a real lab on a real SQLite file, and a finished
trajectory's frames come back in order, each a JPEG, with the detection the lab had."""

from __future__ import annotations

import base64
from collections.abc import Iterator

import pytest

from tests.conftest import LabServer, start_server, stop_server
from tests.polling import poll_until, wait_status


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("camera"))
    yield srv
    stop_server(srv)


def test_a_finished_trajectorys_frames_are_kept_and_replayed(server: LabServer) -> None:
    with server.client() as client:
        body = {"plant": "goalkeeper", "algorithm": "er-sarsa-samples", "trajectories": 4}
        sid = client.post("/api/sessions", json=body).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_status(client, sid, ("finished",), timeout=120)
        kept = poll_until(
            lambda: client.get(f"/api/sessions/{sid}/camera").json() or None, 10, "the frames stored", 0.1
        )
        assert {t["l"] for t in kept} <= {1, 2, 3, 4} and all(t["frames"] >= 1 for t in kept), kept
        replay = client.get(f"/api/sessions/{sid}/camera/{kept[-1]['l']}")
        assert replay.status_code == 200, replay.text
        frames = replay.json()["frames"]
        assert len(frames) == kept[-1]["frames"]
        assert [f["tau"] for f in frames] == sorted(f["tau"] for f in frames)
        assert all(base64.b64decode(f["jpeg"])[:2] == b"\xff\xd8" for f in frames)  # each a JPEG
        print("frames per trajectory", [t["frames"] for t in kept])
        pendulum = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}
        ).json()
        assert client.get(f"/api/sessions/{pendulum['id']}/camera").json() == []
        missing = client.get(f"/api/sessions/{pendulum['id']}/camera/1")
        assert missing.status_code == 404 and "no camera frames" in missing.text
        assert client.get(f"/api/sessions/{sid}/camera/-1").status_code == 422
        assert client.get(f"/api/sessions/{sid}/camera/99999999999999999999").status_code == 422
        assert client.delete(f"/api/sessions/{sid}").status_code == 204
        assert client.get(f"/api/sessions/{sid}/camera").status_code == 404

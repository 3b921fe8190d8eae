"""The run table for thousands of runs, through the real server on a real SQLite file: sorted by any column
or setting across every page, grouped by a setting or tag with each group's means, a selection deleted or
tagged in one call, only the rows a page shows re-read (``?ids=``), and a stream that names what changed
instead of the page polling the list. Bad keys are refused with the parameter named, never a 500."""

from __future__ import annotations

import json
import statistics
from collections.abc import Iterator

import httpx
import pytest
from websockets.sync.client import connect

from tests.conftest import TOKEN, LabServer, start_server, stop_server
from tests.run_table_data import ALPHAS, latest_return, write_finished_runs

RUNS = 30  # 30 runs: a page of 10 holds a third of them, so a sort has to be the server's


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    """A lab on a database that already holds 30 finished runs (tests/run_table_data.py)."""
    data_dir = tmp_path_factory.mktemp("run_table")
    write_finished_runs(data_dir / "erlab.db", RUNS)
    srv = start_server(data_dir)
    yield srv
    stop_server(srv)


def page(client: httpx.Client, **params: object) -> dict[str, object]:
    answer = client.get("/api/sessions", params=params)
    assert answer.status_code == 200, answer.text
    return answer.json()  # type: ignore[no-any-return]


def test_a_sort_by_a_setting_or_a_return_spans_every_page(server: LabServer) -> None:
    with server.client() as client:
        first = page(client, sort="setting.alpha", dir="desc", limit=10)
        second = page(client, sort="setting.alpha", dir="desc", limit=10, offset=10)
        alphas = [s["config"]["alpha"] for s in [*first["items"], *second["items"]]]  # type: ignore[index]
        assert alphas == sorted(alphas, reverse=True) and alphas[0] == 0.5
        assert first["sort"] == "setting.alpha" and first["descending"] is True and first["total"] == RUNS
        best = page(client, sort="latest", dir="desc", limit=3)["items"]
        assert [s["progress"]["latest_return"] for s in best] == [-710.0, -720.0, -730.0]  # type: ignore[index]
        worst = page(client, sort="latest", dir="asc", limit=1)["items"][0]  # type: ignore[index]
        assert worst["progress"]["latest_return"] == -1000.0
        by_seed = page(client, sort="seed", dir="asc", limit=5, offset=25)["items"]
        assert [s["seed"] for s in by_seed] == [25, 26, 27, 28, 29]  # type: ignore[index]
        assert page(client, order="newest", limit=1)["items"][0]["id"] == RUNS  # type: ignore[index]


@pytest.mark.parametrize(
    ("params", "said"),
    [
        ({"sort": "setting.alpha')--"}, "sort"),
        ({"sort": "password"}, "sort"),
        ({"ids": "1,two"}, "ids"),
        ({"ids": ",".join(str(i) for i in range(1, 202))}, "ids"),
        ({"dir": "sideways"}, "dir"),
    ],
)
def test_bad_sort_keys_and_ids_are_refused_by_name(
    server: LabServer, params: dict[str, str], said: str
) -> None:
    with server.client() as client:
        answer = client.get("/api/sessions", params=params)
        assert answer.status_code == 422 and said in answer.text, answer.text
        assert client.get("/api/health").json()["status"] in ("ok", "degraded")


def test_groups_by_a_setting_or_a_tag_carry_their_means(server: LabServer) -> None:
    latest = {i + 1: latest_return(i) for i in range(RUNS)}
    with server.client() as client:
        answer = client.get("/api/session-groups", params={"by": "setting.alpha"})
        assert answer.status_code == 200, answer.text
        groups = {g["value"]: g for g in answer.json()["groups"]}
        assert sorted(groups) == list(ALPHAS) and answer.json()["total"] == RUNS
        for k, alpha in enumerate(ALPHAS):
            mine = [latest[i + 1] for i in range(RUNS) if i % len(ALPHAS) == k]
            group = groups[alpha]
            assert group["runs"] == len(mine) and group["statuses"] == {"finished": len(mine)}
            assert group["latest_mean"] == pytest.approx(statistics.mean(mine))
            assert group["latest_sd"] == pytest.approx(statistics.stdev(mine))
        tags = {
            g["value"]: g["runs"]
            for g in client.get("/api/session-groups", params={"by": "tag"}).json()["groups"]
        }
        assert tags == {"paper": 10, None: 20}
        # the filters apply: only the tagged runs, by α
        tagged = client.get("/api/session-groups", params={"by": "setting.alpha", "tag": "paper"}).json()
        assert sum(g["runs"] for g in tagged["groups"]) == 10 == tagged["total"]
        for by in ("setting.x'y", "config", ""):
            refused = client.get("/api/session-groups", params={"by": by})
            assert refused.status_code == 422, refused.text


def test_a_selection_is_tagged_untagged_and_deleted_in_one_call_each(server: LabServer) -> None:
    with server.client() as client:
        created = [
            client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()["id"]
            for _ in range(3)
        ]
        tagged = client.post("/api/session-actions", json={"ids": created, "action": "tag", "tag": "sweep-b"})
        assert tagged.status_code == 200, tagged.text
        assert tagged.json()["changed"] == created
        again = client.post(
            "/api/session-actions", json={"ids": created[:1], "action": "tag", "tag": "sweep-b"}
        )
        assert again.json()["changed"] == [] and "has tag" in again.json()["skipped"][0]["reason"]
        shown = page(client, ids=",".join(map(str, created)), order="newest")
        assert [s["id"] for s in shown["items"]] == created[::-1]  # type: ignore[index]
        assert all(s["tags"] == ["sweep-b"] for s in shown["items"])  # type: ignore[union-attr]
        untagged = client.post(
            "/api/session-actions", json={"ids": created[:2], "action": "untag", "tag": "sweep-b"}
        )
        assert untagged.json()["changed"] == created[:2]
        client.post(f"/api/sessions/{created[2]}/start")
        deleted = client.post("/api/session-actions", json={"ids": created, "action": "delete"})
        assert deleted.status_code == 200, deleted.text
        assert deleted.json()["changed"] == created[:2]
        assert deleted.json()["skipped"][0]["session"] == created[2]
        assert client.get(f"/api/sessions/{created[0]}").status_code == 404
        client.post(f"/api/sessions/{created[2]}/stop")
        for body in (
            {"ids": created[2:], "action": "tag"},
            {"ids": created[2:], "action": "stop", "tag": "x"},
            {"ids": created[2:], "action": "tag", "tag": "a,b"},
        ):
            refused = client.post("/api/session-actions", json=body)
            assert refused.status_code == 422 and "tag" in refused.text, refused.text


def test_the_stream_names_changed_rows_and_new_runs(server: LabServer) -> None:
    host = server.url.removeprefix("http://")
    with (
        server.client() as client,
        connect(
            f"ws://{host}/api/sessions/stream", additional_headers={"Authorization": f"Bearer {TOKEN}"}
        ) as ws,
    ):
        hello = json.loads(ws.recv(timeout=10))
        assert hello["type"] == "membership"
        sid = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()[
            "id"
        ]
        grown = json.loads(ws.recv(timeout=10))
        assert grown == {"type": "membership", "newest": sid, "count": hello["count"] + 1}
        client.patch(f"/api/sessions/{sid}", json={"name": "watched"})
        assert json.loads(ws.recv(timeout=10)) == {"type": "changed", "ids": [sid]}
        client.post(f"/api/sessions/{sid}/start")
        seen: set[str] = set()
        while "finished" not in seen:  # its status changes and trajectories arrive as ids, nothing more
            message = json.loads(ws.recv(timeout=60))
            assert message["type"] in ("changed", "membership"), message
            if message["type"] == "changed":
                assert message["ids"] == [sid]
                seen.add(client.get(f"/api/sessions/{sid}").json()["status"])
    with pytest.raises(Exception, match="4401"), connect(f"ws://{host}/api/sessions/stream") as stranger:
        stranger.recv(timeout=10)

"""Runs a researcher can organise: a name, tags and notes on a session, stored, editable in any status,
searchable server-side across every page of the run table; bad words are refused with the field named."""

from __future__ import annotations

from collections.abc import Iterator

import httpx
import pytest

from tests.conftest import LabServer, start_server, stop_server


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("annotations"))
    yield srv
    stop_server(srv)


def test_a_run_is_named_tagged_and_annotated_and_found_by_them(server: LabServer) -> None:
    with server.client() as client:
        payload = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2}
        ids = [client.post("/api/sessions", json=payload).json()["id"] for _ in range(3)]
        named = client.patch(
            f"/api/sessions/{ids[0]}",
            json={"name": "  baseline α 0.1 ", "tags": ["paper", "grid 11x11", "paper"], "notes": "50% ε"},
        )
        assert named.status_code == 200, named.text
        body = named.json()
        assert body["name"] == "baseline α 0.1" and body["tags"] == ["paper", "grid 11x11"]
        assert body["notes"] == "50% ε" and body["status"] == "created"
        client.patch(f"/api/sessions/{ids[1]}", json={"tags": ["paper"]})
        assert client.patch(f"/api/sessions/{ids[1]}", json={"notes": "kept"}).json()["tags"] == ["paper"]
        listed = lambda **q: [s["id"] for s in client.get("/api/sessions", params=q).json()["items"]]  # noqa: E731
        assert listed(tag="paper") == ids[:2]
        assert listed(q="baseline") == [ids[0]] and listed(q="BASELINE 0.1") == [ids[0]]
        assert listed(q="50%") == [ids[0]] and listed(q="%") == [ids[0]]  # a % is a character, not a wildcard
        assert listed(q="kept pendulum") == [ids[1]]
        # a setting by its stored value, as the run table's search box takes it
        assert listed(q="alpha=0.1 T=300") == ids and listed(q="alpha=0.2") == []
        assert listed(q="circular_features=false paper") == ids[:2]
        assert listed(q="alpha')=1--") == []  # a word that is no setting's name is only text
        assert client.get("/api/sessions", params={"tag": "paper"}).json()["total"] == 2
        cleared = client.patch(f"/api/sessions/{ids[0]}", json={"name": "", "tags": []}).json()
        assert cleared["name"] is None and cleared["tags"] == [] and cleared["notes"] == "50% ε"
        client.post(f"/api/sessions/{ids[2]}/start")
        assert client.patch(f"/api/sessions/{ids[2]}", json={"name": "while it runs"}).status_code == 200
    # a stranger can neither rename a run nor read its words
    stranger = httpx.patch(f"{server.url}/api/sessions/{ids[1]}", json={"name": "mine"}, timeout=10)
    assert stranger.status_code == 401
    assert httpx.get(f"{server.url}/api/sessions", params={"q": "kept"}, timeout=10).status_code == 401
    with server.client() as client:
        assert client.get(f"/api/sessions/{ids[1]}").json()["name"] is None


@pytest.mark.parametrize(
    ("body", "where"),
    [
        ({"tags": ["a,b"]}, "tags"),
        ({"tags": [""]}, "tags"),
        ({"tags": ["x" * 41]}, "tags"),
        ({"tags": [str(i) for i in range(21)]}, "tags"),
        ({"tags": None}, "tags"),
        ({"notes": None}, "notes"),
        ({"name": "n" * 201}, "name"),
        ({"notes": "n" * 10_001}, "notes"),
        ({"status": "finished"}, "status"),  # not the user's to set
    ],
)
def test_bad_words_are_refused_with_the_field_named(
    server: LabServer, body: dict[str, object], where: str
) -> None:
    with server.client() as client:
        sid = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()[
            "id"
        ]
        answer = client.patch(f"/api/sessions/{sid}", json=body)
        assert answer.status_code == 422 and where in answer.text, answer.text
        assert client.get(f"/api/sessions/{sid}").json()["tags"] == []  # nothing stored
        assert client.patch("/api/sessions/999999", json={"name": "x"}).status_code == 404

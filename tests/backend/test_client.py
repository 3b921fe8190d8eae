"""The Python client, ``erlab.Lab``, against a real lab (uvicorn on loopback, spawned workers, its SQLite
file), and nothing else: an experiment created, waited for on the stream and read as frames; sessions
filtered by a setting and by a result on the server; 1 200 stored runs paged through lazily; tags, deletes,
and the typed errors a script handles."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

import erlab
from tests.conftest import REPO, LabServer, free_port, start_server, stop_server
from tests.run_table_data import ALPHAS, latest_return, write_finished_runs

STORED = 1200


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    data = tmp_path_factory.mktemp("client")
    write_finished_runs(data / "erlab.db", STORED)  # real rows, written before the lab opens the file
    srv = start_server(data)
    yield srv
    stop_server(srv)


@pytest.fixture
def lab(server: LabServer) -> Iterator[erlab.Lab]:
    with erlab.Lab(server.url, server.token) as lab:
        yield lab


def test_an_experiment_is_created_waited_for_and_read_as_frames(lab: erlab.Lab) -> None:
    exp = lab.create_experiment(
        "client",
        "pendulum",
        ["er-q-samples", "q-lambda"],
        runs=2,
        trajectories=3,
        params={"eval_every": 1, "T": 100},
    )
    assert len(exp.sessions) == 4
    exp.wait(timeout=240)
    assert {s.status for s in exp.sessions} == {"finished"}
    curves = exp.curves().to_frame()
    assert set(curves["algorithm"]) == {"er-q-samples", "q-lambda"}
    assert (curves["runs"] == 2).all() and (curves["ci_low"] <= curves["mean"]).all()
    runs = exp.runs().to_frame()
    assert len(runs) == 4 * 4 and set(runs["seed"]) == {0, 1}  # four points a run: l = 0, 1, 2, 3
    session = exp.sessions[0]
    curve = session.curve()
    assert list(curve["l"]) == [0, 1, 2, 3] and np.all(np.isfinite(curve["return"]))
    samples = session.samples()
    assert samples["x"].shape == (300, 2) and samples["r"].shape == (300,)
    assert session.trajectories().rows == 3
    metrics = session.metrics().to_frame()
    assert {"updates", "epsilon", "replay_size"} <= set(metrics["name"])
    assert session.provenance["plant_origin"]["kind"] == "built-in" and session.provenance["host"]


def test_sessions_are_filtered_on_the_server_by_settings_and_results(lab: erlab.Lab) -> None:
    stored = [
        s for s in lab.sessions(where="alpha>=0.3 final_return>-900", experiment=None, status="finished")
    ]
    expected = {i + 1 for i in range(STORED) if ALPHAS[i % len(ALPHAS)] >= 0.3 and latest_return(i) > -900}
    assert {s.id for s in stored} >= expected and all(s.config["alpha"] >= 0.3 for s in stored)
    assert lab.sessions(where=["alpha=0.2"], algorithm="er-q-samples").count() >= STORED // 4
    with pytest.raises(erlab.InvalidError, match="compares with a number"):
        lab.sessions(where="alpha>high").count()


def test_thousands_of_sessions_are_paged_lazily(lab: erlab.Lab) -> None:
    query = lab.sessions(tag="paper", page=150, sort="id")
    first = next(iter(query))
    assert first.id == 1  # the first page only was read for it
    frame = query.to_frame()
    assert len(frame) == query.count() == len(range(0, STORED, 3))
    assert frame["id"].is_monotonic_increasing and "config.alpha" in frame.columns
    everything = sum(1 for _ in lab.sessions(page=500))
    assert everything >= STORED


def test_a_session_is_run_tagged_and_deleted(lab: erlab.Lab) -> None:
    session = lab.create_session(
        "pendulum", "er-q-samples", params={"T": 50, "eval_every": 1}, trajectories=2, start=True
    )
    points = list(session.live_curve())
    assert [p["l"] for p in points] == [0, 1, 2]
    assert session.wait().status == "finished"
    session.annotate(name="client run").tag("kept", "client")
    assert lab.session(session.id).tags == ["kept", "client"] and session.name == "client run"
    session.untag("kept")
    assert session.tags == ["client"]
    assert lab.sessions(tag="client").count() == 1
    session.delete()
    with pytest.raises(erlab.NotFoundError, match=f"session {session.id} does not exist"):
        lab.session(session.id)


def test_errors_are_typed_and_carry_the_labs_message(lab: erlab.Lab, server: LabServer) -> None:
    with pytest.raises(erlab.NotFoundError, match="does not exist"):
        lab.session(999_999)
    with pytest.raises(erlab.InvalidError, match="alpha") as bad:
        lab.create_session("pendulum", "er-q-samples", params={"alpha": 7})
    assert bad.value.status == 422
    with pytest.raises(erlab.InvalidError, match="unknown plant"):
        lab.create_session("no-such-plant", "er-q-samples")
    finished = next(iter(lab.sessions(status="finished")))
    with pytest.raises(erlab.ConflictError, match="finished"):
        finished.start()
    with erlab.Lab(server.url, "a-wrong-token") as stranger, pytest.raises(erlab.UnauthorizedError):
        stranger.sessions().count()
    started = time.monotonic()
    with (
        erlab.Lab(f"http://127.0.0.1:{free_port()}", "t") as nobody,
        pytest.raises(erlab.UnreachableError, match="no lab answers"),
    ):
        nobody.plants()
    assert time.monotonic() - started < 30  # three tries, not a hang


def test_the_token_is_found_in_a_local_labs_login_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from erlab._http import find_token

    (tmp_path / "login-url").write_text("http://127.0.0.1:8000/?token=from-the-file\n")
    monkeypatch.delenv("ERLAB_TOKEN", raising=False)
    monkeypatch.setenv("ERLAB_DATA_DIR", str(tmp_path))
    assert find_token(None, "http://127.0.0.1:8000") == "from-the-file"
    assert find_token(None, "http://lab.example:8000") is None  # another host's lab: not this file's token
    monkeypatch.setenv("ERLAB_TOKEN", "from-the-environment")
    assert find_token(None, "http://127.0.0.1:8000") == "from-the-environment"
    assert find_token("given", "http://127.0.0.1:8000") == "given"


def test_the_clients_routes_and_fields_are_the_apis() -> None:
    """The client's models checked against the lab's OpenAPI document: every route it calls exists with the
    method it uses, and every field its objects read is in the answer's schema."""
    import re

    from backend.app import create_app
    from backend.config import Settings

    doc = create_app(Settings(zenoh_enabled=False)).openapi()
    source = "\n".join((REPO / "erlab" / name).read_text() for name in ("_client.py", "_objects.py"))
    called = set(re.findall(r'"(GET|POST|PATCH|DELETE)", f?"(/api/[^"?]*)', source))
    called |= {("GET", p) for p in re.findall(r'\._http\.get\(\s*f?"(/api/[^"?]*)', source)}
    called |= {("POST", p) for p in re.findall(r'\._http\.post\(\s*f?"(/api/[^"?]*)', source)}
    assert len(called) > 25

    def matches(template: str, path: str) -> bool:
        a, b = template.strip("/").split("/"), path.strip("/").split("/")
        # a segment the client fills in (an id, an action) stands for a parameter or any literal of the API's
        return len(a) == len(b) and all(x == y or x.startswith("{") for x, y in zip(a, b, strict=True))

    for method, template in sorted(called):
        template = re.sub(r"\{[^}]*\}", "{x}", template)
        found = [p for p in doc["paths"] if matches(template, re.sub(r"\{[^}]*\}", "{x}", p))]
        assert any(method.lower() in doc["paths"][p] for p in found), f"{method} {template}: not in the API"
    schemas = doc["components"]["schemas"]
    objects = (REPO / "erlab" / "_objects.py").read_text()
    for cls, schema in (("Session", "SessionOut"), ("Experiment", "ExperimentOut"), ("Sweep", "SweepOut")):
        body = objects[objects.index(f"class {cls}:") :]
        body = body[: body.find("\nclass ", 1)] if "\nclass " in body[1:] else body
        read = set(re.findall(r'self\.data(?:\.get\(|\[)"(\w+)"', body))
        assert read, cls
        assert read <= set(schemas[schema]["properties"]), (cls, read - set(schemas[schema]["properties"]))
    assert {"items", "total"} <= set(schemas["SessionPage"]["properties"])

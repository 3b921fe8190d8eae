"""A real uvicorn server on a loopback port answers health and plants, and serves the dashboard."""

from __future__ import annotations

import httpx

from backend import __version__
from tests.conftest import LabServer


def test_health_reports_version_and_database_with_the_token(lab_server: LabServer) -> None:
    assert httpx.get(f"{lab_server.url}/api/health").json() == {"status": "ok", "version": __version__}
    with lab_server.client() as client:
        body = client.get("/api/health").json()
        assert body["status"] == "ok"
        assert body["version"] == __version__
    assert body["database"].endswith("erlab.db")
    assert str(lab_server.data_dir) in body["database"]
    assert body["workers"]["size"] >= 1
    assert body["zenoh"]["state"] == "open" and body["zenoh"]["listen"][0].startswith("tcp/127.0.0.1:")


def test_root_serves_the_dashboard_after_login(lab_server: LabServer) -> None:
    assert httpx.get(f"{lab_server.url}/").status_code == 401
    with httpx.Client(follow_redirects=True) as client:
        response = client.get(f"{lab_server.url}/?token={lab_server.token}")
        assert response.status_code == 200
        assert "<title>ER Lab</title>" in response.text
        assert client.get(f"{lab_server.url}/api/plants").status_code == 200  # the cookie now opens the API
    assert httpx.get(f"{lab_server.url}/?token=wrong").status_code == 401
    # a person's browser gets a page saying what to do, not raw JSON (issue 19, point 10)
    html = {"Accept": "text/html,application/xhtml+xml"}
    wrong = httpx.get(f"{lab_server.url}/?token=wrong", headers=html)
    assert wrong.status_code == 401 and wrong.headers["content-type"].startswith("text/html")
    assert "wrong token" in wrong.text and "login URL" in wrong.text and lab_server.token not in wrong.text
    missing = httpx.get(f"{lab_server.url}/", headers=html)
    assert missing.status_code == 401 and "<h1>ER Lab: log in</h1>" in missing.text
    assert (
        httpx.get(f"{lab_server.url}/api/plants", headers=html).json()["detail"] == "missing or wrong token"
    )


def test_plants_route_lists_specs(lab_server: LabServer) -> None:
    body = lab_server.client().get("/api/plants").json()
    assert [p["name"] for p in body] == ["pendulum", "manipulator", "goalkeeper"]
    pendulum = body[0]
    assert pendulum["ts"] == 0.005 and pendulum["trial_steps"] == 300
    assert len(pendulum["x0_eval"]) == 36


def test_unknown_plant_is_404(lab_server: LabServer) -> None:
    response = lab_server.client().get("/api/plants/nosuch")
    assert response.status_code == 404
    assert "allowed" in response.json()["detail"]


def test_openapi_is_served(lab_server: LabServer) -> None:
    schema = lab_server.client().get("/openapi.json").json()
    assert "/api/health" in schema["paths"]

"""A real uvicorn server on a loopback port answers health and plants, and serves the dashboard."""

from __future__ import annotations

import httpx

from backend import __version__
from tests.conftest import LabServer


def test_health_reports_version_and_database(lab_server: LabServer) -> None:
    body = httpx.get(f"{lab_server.url}/api/health").json()
    assert body["status"] == "ok"
    assert body["version"] == __version__
    assert body["database"].endswith("erlab.db")
    assert str(lab_server.data_dir) in body["database"]
    assert body["zenoh"]["state"] == "open"


def test_root_serves_the_dashboard(lab_server: LabServer) -> None:
    response = httpx.get(f"{lab_server.url}/")
    assert response.status_code == 200
    assert "<title>ER Lab</title>" in response.text


def test_plants_route_lists_specs(lab_server: LabServer) -> None:
    body = httpx.get(f"{lab_server.url}/api/plants").json()
    assert [p["name"] for p in body] == ["pendulum", "manipulator", "goalkeeper"]
    pendulum = body[0]
    assert pendulum["ts"] == 0.005 and pendulum["trial_steps"] == 300
    assert len(pendulum["x0_eval"]) == 36


def test_unknown_plant_is_404(lab_server: LabServer) -> None:
    response = httpx.get(f"{lab_server.url}/api/plants/nosuch")
    assert response.status_code == 404
    assert "allowed" in response.json()["detail"]


def test_openapi_is_served(lab_server: LabServer) -> None:
    schema = httpx.get(f"{lab_server.url}/openapi.json").json()
    assert "/api/health" in schema["paths"]

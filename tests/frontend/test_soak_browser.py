"""A live session page left open stays bounded: its event listeners, DOM nodes and heap do not grow with the
updates it draws (the trajectory panels were rebuilt up to twice a second and never destroyed: ~1 160
listeners a minute). The suite soaks for ERLAB_SOAK_TRAJECTORIES trajectories of a live goalkeeper session
(default 60, a quarter of a minute here); `ERLAB_SOAK_TRAJECTORIES=2000 pytest tests/frontend/test_soak_browser.py`
is the 10-minute soak."""

from __future__ import annotations

import os

import pytest
from playwright.sync_api import CDPSession, Page, expect

from tests.conftest import LabServer
from tests.polling import poll_until, wait_trajectories

pytestmark = pytest.mark.browser
SOAK = int(os.environ.get("ERLAB_SOAK_TRAJECTORIES", "60"))


def metrics(cdp: CDPSession) -> dict[str, float]:
    cdp.send("HeapProfiler.collectGarbage")
    return {m["name"]: m["value"] for m in cdp.send("Performance.getMetrics")["metrics"]}


def test_a_live_session_page_keeps_listeners_nodes_and_heap_bounded(page: Page, server: LabServer) -> None:
    with server.client() as client:
        payload = {"plant": "goalkeeper", "algorithm": "er-sarsa-samples", "trajectories": 20_000}
        sid = client.post("/api/sessions", json=payload).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        page.goto(f"{server.url}/#/session/{sid}")
        expect(page.locator("#session-status")).to_have_text("running", timeout=30_000)
        cdp = page.context.new_cdp_session(page)
        cdp.send("Performance.enable")
        start = wait_trajectories(client, sid, 10, timeout=120)["progress"]["trajectories"]
        before = metrics(cdp)
        poll_until(
            lambda: (
                client.get(f"/api/sessions/{sid}").json()["progress"]["trajectories"] >= start + SOAK or None
            ),
            60 + SOAK,
            f"{SOAK} more trajectories drawn",
            0.5,
        )
        after = metrics(cdp)
        client.post(f"/api/sessions/{sid}/pause")
    grown = {k: after[k] - before[k] for k in ("JSEventListeners", "Nodes", "JSHeapUsedSize")}
    print(f"over {SOAK} trajectories: {grown}")
    assert grown["JSEventListeners"] < 100, grown
    assert grown["Nodes"] < 1000, grown
    assert grown["JSHeapUsedSize"] < 8 * 2**20, grown

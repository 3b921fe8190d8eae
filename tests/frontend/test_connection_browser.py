"""A page that tells the truth about the server: when the lab dies under an open session page a banner says
the connection is lost (the header stops saying "ok"); when it is back the page re-syncs to what the server
says now (the run it showed as running is interrupted: resume, not pause); and when the lab comes back with
another token the page goes to the log-in page instead of failing quietly."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, expect, sync_playwright

from tests.conftest import LabServer, start_server, stop_server
from tests.frontend.browser_support import CHROMIUM, FLAGS, VIEWPORT
from tests.polling import wait_status, wait_trajectories

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


def test_an_outage_is_shown_the_page_resyncs_after_it_and_a_new_token_leads_to_the_log_in(
    browser: Browser, tmp_path: Path
) -> None:
    server = start_server(tmp_path / "lab")
    port = int(server.url.rsplit(":", 1)[1])
    again: LabServer | None = None
    try:
        with server.client() as client:
            payload = {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 5000}
            sid = client.post("/api/sessions", json=payload).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            wait_trajectories(client, sid, 1, timeout=60)
        # its own context: the console errors of requests to a dead server are what this test provokes
        context = browser.new_context(viewport=VIEWPORT)
        page = context.new_page()
        page.goto(f"{server.url}/?token={server.token}")
        page.goto(f"{server.url}/#/session/{sid}")
        expect(page.locator("#session-status")).to_have_text("running", timeout=15_000)
        expect(page.locator("#connection-banner")).to_be_hidden()
        server.process.kill()  # a crash: no goodbye to the page
        server.process.wait()
        expect(page.locator("#connection-banner")).to_be_visible(timeout=10_000)
        expect(page.locator("#connection-banner")).to_contain_text("Lost the connection")
        expect(page.locator("#status")).to_have_attribute("data-state", "error", timeout=10_000)
        again = start_server(tmp_path / "lab", port=port)
        with again.client() as client:
            wait_status(client, sid, ("interrupted",), timeout=30)
        expect(page.locator("#connection-banner")).to_be_hidden(timeout=15_000)
        expect(page.locator("#session-status")).to_have_text("interrupted", timeout=15_000)
        expect(page.locator("#session-controls button[data-action=resume]")).to_be_visible()
        expect(page.locator("#session-controls button[data-action=pause]")).to_have_count(0)
        stop_server(again)
        again = start_server(tmp_path / "lab", port=port, extra_env={"ERLAB_TOKEN": "another-token-entirely"})
        expect(page).to_have_title("ER Lab: log in", timeout=45_000)  # a lab starting on a loaded machine
        context.close()
    finally:
        if server.process.poll() is None:
            stop_server(server)
        if again is not None and again.process.poll() is None:
            stop_server(again)

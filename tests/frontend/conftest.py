"""Fixtures of the browser tests: a real lab server per module, Debian's headless Chromium driven by
Playwright, and a page that fails its test on any console error it was not told to expect."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect, sync_playwright

from tests.conftest import LabServer, start_server, stop_server
from tests.frontend.browser_support import CHROMIUM, FLAGS, VIEWPORT


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    srv = start_server(tmp_path_factory.mktemp("ui"))
    yield srv
    stop_server(srv)


@pytest.fixture(scope="module")
def browser() -> Iterator[Browser]:
    assert Path(CHROMIUM).exists(), "run `make test`: it installs Debian's chromium"
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        yield b
        b.close()


@pytest.fixture
def page(browser: Browser, server: LabServer) -> Iterator[Page]:
    context = browser.new_context(viewport=VIEWPORT)
    pg = context.new_page()
    errors: list[str] = []
    pg.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    pg.goto(f"{server.url}/?token={server.token}")  # the login URL sets the cookie
    expect(pg.locator("#status[data-state='ok']")).to_be_visible(timeout=15_000)
    yield pg
    # a test that provokes an error answer on purpose lists its status in ALLOWED_STATUS
    allowed = getattr(pg, "allowed_status", set())
    unexpected = [e for e in errors if not any(f"status of {code}" in e for code in allowed)]
    assert unexpected == [], unexpected
    context.close()

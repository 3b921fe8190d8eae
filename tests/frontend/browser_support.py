"""What the browser tests share beside their fixtures: Chromium's flags and the screenshots."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from playwright.sync_api import Page, ViewportSize

from tests.conftest import REPO

CHROMIUM = "/usr/bin/chromium"
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--no-first-run",
]
ARTIFACTS = REPO / "test-artifacts"
VIEWPORT: ViewportSize = {"width": 1440, "height": 900}
"""The README's screenshots are taken at this size (`make screenshots` copies them to docs/screenshots)."""


def shot(page: Page, name: str) -> None:
    """A full-page screenshot in test-artifacts/, and in $ERLAB_SCREENSHOTS if set (`make screenshots`)."""
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    if os.environ.get("ERLAB_SCREENSHOTS"):
        target = Path(os.environ["ERLAB_SCREENSHOTS"])
        target.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, target / path.name)

"""A plant and a learner the lab did not ship, in the browser: the documented plug-in package's td-zero on
its cart (both found by their entry points) — the session page renders its maps, its trajectories, a badge
with the plant's origin and fingerprint, and charts td-zero's own TD error like the return; the compare
view overlays that series for two runs. The 3D view falls back to its generic scene without an error."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect

from tests.conftest import LabServer, start_server, stop_server
from tests.frontend.browser_support import shot
from tests.plugin_support import install_documented_plugin
from tests.polling import wait_status

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    site = install_documented_plugin(tmp_path_factory.mktemp("site"))
    srv = start_server(tmp_path_factory.mktemp("ui-plugins"), extra_env={"PYTHONPATH": str(site)})
    yield srv
    stop_server(srv)


def run(server: LabServer, seed: int) -> int:
    body = {
        "plant": "cart",
        "algorithm": "td-zero",
        "seed": seed,
        "trajectories": 6,
        "params": {"T": 60, "eval_every": 2},
    }
    with server.client() as client:
        created = client.post("/api/sessions", json=body)
        assert created.status_code == 201, created.text
        sid = int(created.json()["id"])
        client.post(f"/api/sessions/{sid}/start")
        assert wait_status(client, sid, ("finished", "failed"), timeout=120)["status"] == "finished"
    return sid


def test_a_plug_in_learner_on_a_plug_in_plant_has_its_page_and_its_own_series(
    page: Page, server: LabServer
) -> None:
    first, second = run(server, 0), run(server, 1)
    page.goto(f"{server.url}/#/session/{first}")
    expect(page.locator("#plant-badge")).to_contain_text("plugin my-plant 0.1.0", timeout=15_000)
    expect(page.locator("#policy-map")).to_have_attribute("data-l", "6", timeout=30_000)
    expect(page.locator("#trajectory")).to_have_attribute("data-l", "6", timeout=30_000)
    expect(page.locator("#trajectory-states")).to_contain_text("x")
    metrics = page.locator("#metrics")
    expect(metrics).to_have_attribute(
        "data-names", "td_error,epsilon,replay_size,stage_seconds,td_error_max,updates", timeout=15_000
    )
    chart = page.locator("#metrics-chart")
    expect(chart).to_have_attribute("data-metric", "td_error")
    expect(chart).to_have_attribute("data-metric-points", "6")
    page.select_option("#metric-name", "updates")
    expect(chart).to_have_attribute("data-metric", "updates")
    expect(chart.locator("canvas").first).to_be_visible()
    # the 3D view poses the cart in its generic scene (a rail per state dimension), not a KeyError
    expect(page.locator("#viewer")).to_have_attribute("data-plant", "cart", timeout=15_000)
    page.click("#view-trajectory")
    expect(page.locator("#viewer-note")).to_have_attribute("data-playing", "trajectory", timeout=15_000)
    shot(page, "plugin-session")
    page.goto(f"{server.url}/#/compare?ids={first},{second}")
    compared = page.locator("#metrics-chart")
    expect(compared).to_have_attribute("data-metric", "td_error", timeout=15_000)
    expect(compared).to_have_attribute("data-metric-points", "12")
    expect(compared).to_have_attribute("data-series", "2")  # two runs overlaid

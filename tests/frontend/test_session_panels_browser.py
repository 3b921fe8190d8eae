"""A session's panels in the browser (issue 19, points 4, 5, 7, 8, 9): maps with axes, keys and pickers;
curves with smoothing, a log scale and a grouped legend; a panel per quantity; the camera on the detected
ball and on a rig; the 3D view on the session's own plant from the start."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from tests.backend.rig_support import start_rig, wait_online
from tests.conftest import LabServer
from tests.frontend.browser_support import shot
from tests.polling import poll_until, wait_status

pytestmark = pytest.mark.browser


def run_session(server: LabServer, body: dict[str, object]) -> int:
    with server.client() as client:
        created = client.post("/api/sessions", json=body)
        assert created.status_code == 201, created.text
        sid = int(created.json()["id"])
        client.post(f"/api/sessions/{sid}/start")
        assert wait_status(client, sid, ("finished", "failed"), timeout=180)["status"] == "finished"
    return sid


def canvas_image(page: Page, selector: str) -> str:
    return str(page.eval_on_selector(selector, "c => c.toDataURL()"))


def test_manipulator_maps_have_axes_keys_both_torques_and_dimension_pickers(
    page: Page, server: LabServer
) -> None:
    body = {
        "plant": "manipulator",
        "algorithm": "er-q-samples",
        "trajectories": 2,
        "params": {"T": 100, "eval_every": 2},
    }
    sid = run_session(server, body)
    page.goto(f"{server.url}/#/session/{sid}")
    # the two joint torques in maps of their own, and max-Q, all after the last trajectory
    for canvas in ("#policy-map", "#policy-map-1", "#q-map"):
        expect(page.locator(canvas)).to_have_attribute("data-l", "2", timeout=30_000)
    maps = page.locator(".maps")
    expect(maps.locator("h4")).to_have_text(["greedy tau1 [Nm]", "greedy tau2 [Nm]", "max Q"])
    # d3 axes with ticks, labelled with the state's names and units
    axes = maps.locator("svg.map-axes").first
    expect(axes).to_contain_text("theta1 [rad]")
    expect(axes).to_contain_text("theta1_dot [rad/s]")
    assert axes.locator("g.tick").count() >= 8
    # a legend of the discrete actions per torque, a colour bar with its own axis for max-Q
    keys = maps.locator("ul.map-key")
    expect(keys.nth(0)).to_contain_text("+1.5 Nm")
    expect(keys.nth(0)).to_contain_text("-1.5 Nm")
    expect(keys.nth(1)).to_contain_text("+1 Nm")
    colour_bar = maps.locator("svg.map-key")
    expect(colour_bar).to_have_attribute("aria-label", re.compile(r"max Q: from -?\d"))
    assert colour_bar.locator("g.tick").count() >= 3
    assert page.locator("#policy-map").get_attribute("aria-label", timeout=1000)
    # the visited states, thinned: at most 600 of the 200 samples' every k-th
    marks = int(maps.get_attribute("data-marks") or 0)
    assert 0 < marks <= 600
    expect(page.locator("#map-caption")).to_contain_text("visited states")
    before = canvas_image(page, "#policy-map")
    page.uncheck("#map-visited")
    expect(page.locator("#map-caption")).not_to_contain_text("visited states", timeout=10_000)
    assert maps.get_attribute("data-marks") is None and canvas_image(page, "#policy-map") != before
    # four state dimensions: pick θ2 for the vertical axis; θ̇1 and θ̇2 are then held at values one sets
    page.select_option("#map-vertical", "2")
    expect(axes.first).to_contain_text("theta2 [rad]", timeout=10_000)
    expect(page.locator("#map-fixed-1")).to_be_visible()
    expect(page.locator("#map-fixed-3")).to_be_visible()
    page.fill("#map-fixed-3", "0.5")
    page.locator("#map-fixed-3").dispatch_event("change")
    expect(page.locator("#map-caption")).to_contain_text("theta2_dot = 0.5", timeout=10_000)
    # picking the other axis' dimension swaps the two
    page.select_option("#map-horizontal", "2")
    expect(page.locator("#map-vertical")).to_have_value("0")
    shot(page, "maps-manipulator")


def test_curve_smoothing_log_scale_and_a_panel_per_quantity(page: Page, server: LabServer) -> None:
    sid = run_session(
        server,
        {"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 8, "params": {"eval_every": 1}},
    )
    page.goto(f"{server.url}/#/session/{sid}")
    expect(page.locator("#curve")).to_have_attribute("data-points", "9", timeout=20_000)
    page.select_option("#curve-smoothing", "0.8")
    legend = page.locator("#curve .u-legend")
    expect(legend).to_contain_text("smoothed (EMA 0.8)")
    expect(legend).to_contain_text("average return (raw)")
    before = canvas_image(page, "#curve canvas")
    page.check("#curve-log")
    expect(page.locator("#curve .chart-box")).to_have_attribute("data-y-scale", "symlog")
    poll_until(
        lambda: canvas_image(page, "#curve canvas") != before, 10, "the curve redrawn on a log scale", 0.1
    )
    expect(page.locator("#curve .u-title")).to_have_text("average return over X0")
    # states, actions and reward each in a panel, each axis in its unit
    expect(page.locator("#trajectory")).to_have_attribute("data-l", "8", timeout=20_000)
    states = page.locator("#trajectory-states")
    expect(states.locator(".u-legend")).to_contain_text("theta [rad]")
    expect(states.locator(".u-legend")).to_contain_text("theta_dot [rad/s]")
    expect(states).to_have_attribute("data-axes", "rad,rad/s")  # an axis per unit
    expect(page.locator("#trajectory-actions .u-legend")).to_contain_text("u [V]")
    expect(page.locator("#trajectory-rewards .u-legend")).to_contain_text("r [reward]")


def test_an_experiment_legend_groups_each_algorithm_and_its_toggles_redraw(
    page: Page, server: LabServer
) -> None:
    with server.client() as client:
        body = {
            "name": "legend",
            "plant": "pendulum",
            "algorithms": ["er-q-samples", "er-q-trajectories"],
            "runs": 2,
            "trajectories": 4,
            "params": {"eval_every": 2},
        }
        exp = client.post("/api/experiments", json=body).json()
    page.goto(f"{server.url}/#/experiment/{exp['id']}")
    expect(page.locator("#experiment-status")).to_have_text("4/4 sessions done", timeout=180_000)
    page.check("#per-run")
    legend = page.locator("#band-legend")
    expect(legend.locator("> li[data-algorithm]")).to_have_count(2, timeout=20_000)
    entry = legend.locator("li[data-algorithm='er-q-samples']")
    expect(entry).to_contain_text("er-q-samples mean")
    expect(entry).to_contain_text("95% CI")
    expect(entry).to_contain_text("runs (2)")
    expect(legend).to_contain_text("near-optimal (simulator, the paper's X0)")
    chart = "#experiment-chart canvas"
    before = canvas_image(page, chart)
    page.uncheck("#legend-er-q-samples-ci")
    poll_until(lambda: canvas_image(page, chart) != before, 10, "the chart without the CI band", 0.1)
    # hovering reads each algorithm's mean and CI at the cursor
    box = page.locator(chart).bounding_box()
    assert box is not None
    page.mouse.move(box["x"] + box["width"] * 0.9, box["y"] + box["height"] / 2)
    expect(page.locator("#band-readout")).to_contain_text(
        re.compile(r"at [\d.]+ s: er-q-samples -\d+\.\d \[")
    )
    page.select_option("#experiment-smoothing", "0.6")
    expect(legend.locator("> li[data-algorithm]")).to_have_count(2, timeout=10_000)
    # the final gap to near-optimal with its CI
    expect(page.locator("#experiment-table tr[data-algorithm='er-q-samples'] td.gap")).to_have_text(
        re.compile(r"-?\d+\.\d% \[-?\d+\.\d%, -?\d+\.\d%\]")
    )
    shot(page, "experiment-legend")


def test_the_camera_marks_the_detected_ball_and_scrubs_the_latest_trajectory(
    page: Page, server: LabServer
) -> None:
    with server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "goalkeeper", "algorithm": "er-sarsa-samples", "trajectories": 30}
        ).json()["id"]
    page.goto(f"{server.url}/#/session/{sid}")
    expect(page.locator("#camera-waiting")).to_be_visible()  # an empty state, not a broken image
    # the scene is the goalkeeper's from the start, before anything plays (point 9)
    mine = {"viewer": page.locator("#viewer").get_attribute("data-viewer")}  # this tab's own view
    with server.client() as client:
        poll_until(
            lambda: client.get("/api/viewer", params=mine).json()["plant"] == "goalkeeper",
            20,
            "the goalkeeper scene",
            0.2,
        )
    page.click("button[data-action=start]")
    overlay = page.locator("#camera-overlay")
    page.wait_for_function(
        "() => document.querySelector('#camera-overlay').dataset.marker !== undefined", timeout=120_000
    )
    u, v = (float(c) for c in (overlay.get_attribute("data-marker") or "").split(","))
    assert 0 <= u <= 320 and 120 < v <= 240  # on the ball, on the field: below the horizon
    # once a trajectory has ended, its frames can be scrubbed
    scrub = page.locator("#camera-scrub")
    # a trajectory seen whole, with its frames (the feed is at most 30 a second: a trial shorter than 33 ms
    # of wall time sends one — seen in a CI run where every trial did; the scrub is the same then)
    expect(scrub).to_have_attribute("data-frames", re.compile(r"^[1-9]\d*$"), timeout=120_000)
    expect(scrub).to_be_enabled()
    scrub.fill("0")
    # the first frame the feed (≤ 30 a second) sent of that trajectory
    expect(page.locator("#camera-caption")).to_have_text(
        re.compile(rf"trajectory {scrub.get_attribute('data-trajectory')}, τ = \d+ \(scrubbing\)")
    )
    page.click("#camera-live")
    expect(page.locator("#camera-caption")).not_to_contain_text("scrubbing")
    # the camera sits beside the curve
    curve = page.locator("#curve").bounding_box()
    camera = page.locator(".camera").bounding_box()
    assert curve is not None and camera is not None and abs(camera["y"] - curve["y"]) < 80
    expect(page.locator("#session-status")).to_have_text("finished", timeout=180_000)
    expect(page.locator("#policy-map")).to_have_attribute("data-l", "30", timeout=20_000)


def test_a_goalkeeper_rig_session_shows_the_rigs_camera_frames(page: Page, server: LabServer) -> None:
    rig = start_rig(server, "goalkeeper", "uikeeper")
    try:
        with server.client() as client:
            wait_online(client, "uikeeper")
            body = {
                "plant": "goalkeeper",
                "algorithm": "er-sarsa-samples",
                "trajectories": 4,
                "params": {"eval_every": 4},
                "source": {"rig": "uikeeper"},
            }
            sid = client.post("/api/sessions", json=body).json()["id"]
            page.goto(f"{server.url}/#/session/{sid}")
            client.post(f"/api/sessions/{sid}/start")
            page.wait_for_function(
                "() => Number(document.querySelector('#camera').dataset.frames || 0) >= 3", timeout=120_000
            )
            assert (page.locator("#camera").get_attribute("src") or "").startswith(
                "data:image/jpeg;base64,/9j/"
            )
            expect(page.locator("#camera-waiting")).to_be_hidden()
            assert page.locator("#camera-overlay").get_attribute("data-visible") in ("true", "false")
            expect(page.locator("#session-status")).to_have_text("finished", timeout=180_000)
            outcomes = [
                client.get(f"/api/sessions/{sid}/trajectories/{l}").json()["outcome"] for l in (1, 2, 3, 4)
            ]
            assert all(o in ("caught", "goal", "wide") for o in outcomes), outcomes
    finally:
        rig.terminate()
        rig.wait(10)


def test_each_tab_has_its_own_3d_view(page: Page, server: LabServer) -> None:
    """Issue 29, point 8: tab 1's pendulum became the goalkeeper when tab 2 opened a goalkeeper session (one
    scene for every tab and user). Each tab's view is its own now (viser's per-client scenes): the second
    tab's plant and its rollout never reach the first."""
    with server.client() as client:
        pendulum, goalkeeper = (
            client.post(
                "/api/sessions", json={"plant": plant, "algorithm": "er-q-samples", "trajectories": 2}
            ).json()["id"]
            for plant in ("pendulum", "goalkeeper")
        )
        client.post(f"/api/sessions/{goalkeeper}/start")
        wait_status(client, goalkeeper, ("finished",), timeout=120)
    second = page.context.new_page()
    tabs = ((page, pendulum, "pendulum"), (second, goalkeeper, "goalkeeper"))
    keys = []
    for tab, sid, _ in tabs:
        tab.goto(f"{server.url}/#/session/{sid}")
        tab.click("#view-open")
        tab.locator("#viewer").scroll_into_view_if_needed()  # Chromium loads an iframe once it is in view
        keys.append(tab.locator("#viewer").get_attribute("data-viewer"))
    assert keys[0] != keys[1]
    with server.client() as client:

        def view(key: str | None) -> dict[str, object]:
            return client.get("/api/viewer", params={"viewer": key}).json()  # type: ignore[no-any-return]

        for key, (_, _, plant) in zip(keys, tabs, strict=True):
            poll_until(
                lambda key=key, plant=plant: view(key)["clients"] == 1 and view(key)["plant"] == plant,  # type: ignore[misc]
                60,
                f"the {plant} tab's own view connected",
                0.25,
            )
        second.click("#view-rollout")
        expect(second.locator("#viewer-note")).to_have_attribute("data-playing", "rollout", timeout=20_000)
        first = view(keys[0])
        assert first["plant"] == "pendulum" and first["playing"] == {**first["playing"], "what": "scene"}, (
            first
        )  # type: ignore[dict-item]
        assert view(keys[1])["playing"] == {**view(keys[1])["playing"], "what": "rollout"}  # type: ignore[dict-item]
        assert int(first["all_clients"]) >= 2  # type: ignore[call-overload]
    # a page's title names it (every tab read "ER Lab")
    assert page.title() != second.title() and page.title().endswith("· ER Lab")
    second.close()


def test_a_finished_session_opens_any_stored_trajectory_snapshot_and_camera_replay(
    page: Page, server: LabServer
) -> None:
    """Issue 29, point 10: the camera was live only (a finished goalkeeper session showed a blank panel) and
    earlier trajectories and policy snapshots could not be opened though the API had them."""
    with server.client() as client:
        body = {"plant": "goalkeeper", "algorithm": "er-sarsa-samples", "trajectories": 3}
        sid = client.post("/api/sessions", json=body).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_status(client, sid, ("finished",), timeout=120)
        kept = {t["l"]: t["frames"] for t in client.get(f"/api/sessions/{sid}/camera").json()}
    page.goto(f"{server.url}/#/session/{sid}")
    scrub = page.locator("#camera-scrub")
    expect(scrub).to_have_attribute("data-trajectory", str(max(kept)), timeout=15_000)  # not blank
    expect(page.locator("#camera")).to_be_visible()
    assert scrub.get_attribute("data-frames") == str(kept[max(kept)])
    page.fill("#camera-l", "1")
    page.click("#camera-replay")
    expect(page.locator("#camera-caption")).to_contain_text("trajectory 1")
    expect(page.locator("#camera")).not_to_have_attribute("data-replaying", "1", timeout=15_000)  # played out
    last_tau = int(page.locator("#camera").get_attribute("data-tau") or "0")
    assert last_tau > 5, last_tau  # it went through the trial's frames, not one
    page.fill("#camera-l", "9")
    page.click("#camera-replay")
    expect(page.locator("#camera-caption")).to_contain_text("no camera frames of trajectory 9")
    page.allowed_status = {404}  # type: ignore[attr-defined]

    page.fill("#trajectory-l", "1")
    page.locator("#trajectory-l").dispatch_event("change")
    expect(page.locator("#trajectory")).to_have_attribute("data-l", "1")
    expect(page.locator("#trajectory-follow")).not_to_be_checked()
    page.check("#trajectory-follow")
    expect(page.locator("#trajectory")).to_have_attribute("data-l", "3")
    # every value axis labels more than its 0 (the states and actions panels labelled only 0: issue 29)
    for panel in ("#trajectory-states", "#trajectory-actions", "#trajectory-rewards"):
        ticks = page.locator(panel).get_attribute("data-y-ticks") or ""
        assert ticks and all(int(n) >= 3 for n in ticks.split(",")), (panel, ticks)

    page.fill("#map-snapshot", "1")
    page.locator("#map-snapshot").dispatch_event("change")
    expect(page.locator("#policy-map")).to_have_attribute("data-l", "1")
    expect(page.locator("#map-caption")).to_contain_text("after trajectory 1")
    with page.expect_download() as grid:  # a map downloads as numbers too: a row per cell
        page.click("#q-map-export-csv")
    rows = Path(grid.value.path()).read_text().splitlines()
    assert len(rows) == 60 * 60 + 1 and rows[0].endswith(",max_q") and len(rows[1].split(",")) == 3
    page.fill("#map-snapshot", "99")
    page.locator("#map-snapshot").dispatch_event("change")
    expect(page.locator("#map-error")).to_have_text("No snapshot after trajectory 99.")

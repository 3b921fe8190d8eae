"""The dashboard in Debian's headless Chromium, driven by Playwright, against a real lab server."""

from __future__ import annotations

import itertools
import re
import time
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect

from tests.conftest import REPO, LabServer, start_server, stop_server
from tests.frontend.browser_support import VIEWPORT, shot
from tests.polling import poll_until, wait_status, wait_trajectories

pytestmark = pytest.mark.browser


def test_create_a_session_from_the_form_and_watch_it_learn(page: Page, server: LabServer) -> None:
    page.goto(f"{server.url}/#/new")
    page.select_option("select[name=plant]", "pendulum")
    page.select_option("select[name=algorithm]", "er-q-samples")
    expect(page.locator("input[name=alpha]")).to_have_value("0.1")  # the paper's default, pre-filled
    expect(page.locator("#params")).to_contain_text("Learning rate")
    page.fill("input[name=trajectories]", "12")
    page.fill("input[name=eval_every]", "2")
    shot(page, "new-session")
    page.click("#create")
    expect(page.locator("#session-status")).to_have_text("finished", timeout=120_000)
    expect(page.locator("#curve")).to_have_attribute("data-points", "7", timeout=10_000)
    canvas = page.locator("#policy-map")
    expect(canvas).to_have_attribute("data-l", "12", timeout=20_000)
    assert page.locator("#trajectory canvas").count() >= 1
    shot(page, "session")


def test_the_form_takes_booleans_and_layer_lists_and_can_create_without_starting(
    page: Page, server: LabServer
) -> None:
    page.goto(f"{server.url}/#/new")
    page.select_option("select[name=plant]", "pendulum")
    page.select_option("select[name=algorithm]", "sac")
    box = page.locator("input[name=ent_auto]")
    expect(box).to_have_attribute("type", "checkbox")
    expect(box).to_be_checked()
    box.uncheck()
    page.fill("input[name=net_arch]", "16x16")
    page.click("#create-only")
    expect(page.locator("#session-status")).to_have_text("created", timeout=10_000)
    sid = int(page.url.rsplit("/", 1)[1])
    with server.client() as client:
        config = client.get(f"/api/sessions/{sid}").json()["config"]
    assert config["ent_auto"] is False and config["net_arch"] == [16, 16] and config["learning_rate"] == 3e-4
    expect(page.locator("#session-controls button[data-action=start]")).to_be_visible()


def test_the_policy_map_changes_as_learning_goes_on(page: Page, server: LabServer) -> None:
    client = server.client()
    body = {
        "plant": "pendulum",
        "algorithm": "er-q-trajectories",
        "trajectories": 100,
        "params": {"eval_every": 10},
    }
    sid = client.post("/api/sessions", json=body).json()["id"]
    page.goto(f"{server.url}/#/session/{sid}")
    page.click("button[data-action=start]")
    # a whole run takes a few seconds now: pause it early, so an early map is surely drawn before the end
    wait_trajectories(client, sid, 2)
    client.post(f"/api/sessions/{sid}/pause")
    expect(page.locator("#session-status")).to_have_text("paused", timeout=60_000)
    canvas = page.locator("#policy-map")
    page.wait_for_function(
        "() => document.querySelector('#policy-map')?.dataset.l !== undefined", timeout=60_000
    )
    early_l = int(canvas.get_attribute("data-l") or 0)
    early = canvas.get_attribute("data-signature")
    assert early_l < 100
    client.post(f"/api/sessions/{sid}/resume")
    expect(page.locator("#session-status")).to_have_text("finished", timeout=120_000)
    expect(canvas).to_have_attribute("data-l", "100", timeout=20_000)
    assert canvas.get_attribute("data-signature") != early
    client.close()


def test_a_validation_error_shows_at_its_field(page: Page, server: LabServer) -> None:
    page.allowed_status = {422}  # type: ignore[attr-defined]  # the browser logs the answers it is meant to get
    page.goto(f"{server.url}/#/new")
    page.select_option("select[name=algorithm]", "er-q-samples")
    page.fill("input[name=alpha]", "5")
    page.click("#create")
    expect(page.locator(".field-error[data-for=alpha]")).to_contain_text("alpha = 5", timeout=10_000)
    page.fill("input[name=alpha]", "0.1")
    page.fill("input[name=N]", "0")
    page.click("#create")
    expect(page.locator(".field-error[data-for=N]")).to_contain_text("N = 0", timeout=10_000)
    expect(page.locator(".field-error[data-for=alpha]")).to_have_text("")
    # every mistake at once (issue 19, point 10): three fields wrong, three marked by one submit
    page.fill("input[name=alpha]", "5")
    page.fill("input[name=T]", "abc")
    page.click("#create")
    expect(page.locator(".field-error[data-for=alpha]")).to_contain_text("alpha = 5", timeout=10_000)
    expect(page.locator(".field-error[data-for=T]")).to_contain_text("T", timeout=10_000)
    expect(page.locator(".field-error[data-for=N]")).to_contain_text("N = 0")


def test_pause_and_resume_from_the_session_page(page: Page, server: LabServer) -> None:
    with server.client() as client:
        sid = client.post(
            "/api/sessions",
            json={
                "plant": "pendulum",
                "algorithm": "er-q-samples",
                "trajectories": 80,
                "params": {"eval_every": 5},
            },
        ).json()["id"]
    page.goto(f"{server.url}/#/session/{sid}")
    page.click("button[data-action=start]")
    expect(page.locator("#session-status")).to_have_text("running", timeout=60_000)
    expect(page.locator("#placement")).to_contain_text("runs on local worker")  # where it runs, while it runs
    # and on what: the machine, the code's commit, the kernels its learning runs
    expect(page.locator("#provenance")).to_contain_text("cores")
    expect(page.locator("#provenance")).to_contain_text("commit")
    status = page.locator("#session-status")
    page.click("button[data-action=pause]")
    # at once, not after the running step (issue 19, point 1): "pausing…" until the server says paused,
    # and the page says paused within a second of the server
    expect(status).to_have_text(re.compile(r"^(pausing…|paused)$"), timeout=400)
    with server.client() as client:
        wait_status(client, sid, ("paused",), timeout=60)
    expect(status).to_have_text("paused", timeout=1_500)
    expect(status).to_have_attribute("data-pending", "")
    page.click("button[data-action=resume]")
    expect(status).to_have_text(re.compile(r"^(resuming…|running|queued)$"), timeout=400)
    expect(status).to_have_text("running", timeout=60_000)
    page.once("dialog", lambda dialog: dialog.accept())  # a simulated run's stop asks first
    page.click("button[data-action=stop]")
    expect(status).to_have_text(re.compile(r"^(stopping…|stopped)$"), timeout=400)
    expect(status).to_have_text("stopped", timeout=60_000)


def test_the_sessions_table_lists_filters_and_controls(page: Page, server: LabServer) -> None:
    with server.client() as client:
        a = client.post(
            "/api/sessions",
            json={"plant": "manipulator", "algorithm": "er-sarsa-trajectories", "trajectories": 3},
        ).json()["id"]
        b = client.post(
            "/api/sessions", json={"plant": "goalkeeper", "algorithm": "er-sarsa-samples", "trajectories": 3}
        ).json()["id"]
        client.post(f"/api/sessions/{b}/stop")
    page.goto(f"{server.url}/#/sessions")
    expect(page.locator(f"#sessions tr[data-session='{a}']")).to_contain_text("manipulator", timeout=10_000)
    expect(page.locator(f"#sessions tr[data-session='{b}']")).to_have_attribute("data-status", "stopped")
    page.select_option("#filter-status", "stopped")
    expect(page.locator(f"#sessions tr[data-session='{a}']")).to_have_count(0, timeout=10_000)
    expect(page.locator(f"#sessions tr[data-session='{b}']")).to_have_count(1)
    page.select_option("#filter-status", "")
    row = page.locator(f"#sessions tr[data-session='{a}']")
    # the buttons are the server's list of what the status allows (the same list drives the session page)
    expect(row.locator("button")).to_have_count(3, timeout=10_000)
    assert [row.locator("button").nth(i).get_attribute("data-action") for i in range(3)] == [
        "start",
        "stop",
        "delete",
    ]
    row.evaluate("tr => { tr.dataset.marked = 'yes'; }")  # a node rebuilt by a refresh would lose this
    row.locator("button[data-action=start]").click()
    expect(row).to_have_attribute("data-status", "finished", timeout=120_000)
    expect(row).to_have_attribute("data-marked", "yes")  # updated in place through every refresh
    expect(row.locator("button")).to_have_count(1)
    expect(row.locator("button[data-action=delete]")).to_be_visible()
    shot(page, "sessions")
    page.goto(f"{server.url}/#/session/{a}")
    expect(page.locator("#session-status")).to_have_text("finished", timeout=10_000)
    expect(page.locator("#session-controls button")).to_have_count(
        0
    )  # nothing to start, pause or stop any more


def test_an_experiment_page_shows_a_band_per_algorithm(page: Page, server: LabServer) -> None:
    with server.client() as client:
        exp = client.post(
            "/api/experiments",
            json={
                "name": "ui",
                "plant": "pendulum",
                "algorithms": ["er-q-samples", "er-sarsa-samples"],
                "runs": 2,
                "trajectories": 6,
                "params": {"eval_every": 2},
            },
        ).json()
    page.goto(f"{server.url}/#/experiment/{exp['id']}")
    expect(page.locator("#experiment-status")).to_have_text("4/4 sessions done", timeout=180_000)
    expect(page.locator("#experiment-chart")).to_have_attribute("data-bands", "2", timeout=20_000)
    expect(page.locator("#experiment-table tr[data-algorithm]")).to_have_count(2)
    assert page.locator("#experiment-chart canvas").count() >= 1
    shot(page, "experiment")


def test_the_goalkeeper_camera_updates_during_shots(page: Page, server: LabServer) -> None:
    with server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "goalkeeper", "algorithm": "er-sarsa-samples", "trajectories": 40}
        ).json()["id"]
    page.goto(f"{server.url}/#/session/{sid}")
    page.click("button[data-action=start]")
    camera = page.locator("#camera")
    page.wait_for_function(
        "() => Number(document.querySelector('#camera').dataset.frames || 0) >= 3", timeout=120_000
    )
    assert (camera.get_attribute("src") or "").startswith("data:image/jpeg;base64,")
    expect(page.locator("#exploration")).to_contain_text("temperature")  # a softmax session: its temperature
    shot(page, "goalkeeper")
    expect(page.locator("#session-status")).to_have_text("finished", timeout=120_000)


def test_the_3d_view_connects_and_replays(page: Page, server: LabServer) -> None:
    with server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 4}
        ).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
    page.goto(f"{server.url}/#/session/{sid}")
    expect(page.locator("#session-status")).to_have_text("finished", timeout=120_000)
    expect(page.locator("#view-live")).to_be_disabled()  # nothing runs: nothing to follow (issue 19, point 9)
    # the view opens on demand (software WebGL held the page's main thread), on the session's plant
    expect(page.locator("#viewer")).to_be_hidden()
    expect(page.locator("#viewer")).to_have_attribute("data-plant", "pendulum")
    page.click("#view-open")
    expect(page.locator("#viewer")).to_be_visible()
    page.locator("#viewer").scroll_into_view_if_needed()  # Chromium loads an iframe once it is in view
    mine = {"viewer": page.locator("#viewer").get_attribute("data-viewer")}  # this tab's own view
    with server.client() as client:
        poll_until(
            lambda: client.get("/api/viewer", params=mine).json()["clients"] >= 1,
            60,
            "the embedded viser page connected",
            0.25,
        )
    page.click("#view-trajectory")
    expect(page.locator("#viewer-note")).to_have_attribute("data-playing", "trajectory", timeout=10_000)
    page.click("#view-rollout")
    expect(page.locator("#viewer-note")).to_have_attribute("data-playing", "rollout", timeout=10_000)
    with server.client() as client:
        info = client.get("/api/viewer", params=mine).json()
    assert (
        info["plant"] == "pendulum"
        and info["playing"]["what"] == "rollout"
        and info["playing"]["frames"] > 10
    )
    page.wait_for_timeout(1500)
    shot(page, "viewer")


def test_a_curve_of_ten_thousand_points_loads_quickly(browser: Browser, tmp_path: Path) -> None:
    from storage import Repository

    # a stored session with 10 000 evaluation points, written before its server starts
    with Repository(tmp_path / "erlab.db") as repo:
        sid = repo.create_session(
            plant="pendulum", algorithm="er-q-samples", config={"trajectories": 10_000}, seed=0
        )
        for l in range(0, 10_000):
            repo.add_evaluation(
                sid, l=l, interaction_time=1.5 * l, average_return=-3000 + 0.15 * l, returns=[0.0]
            )
        repo.set_status(sid, "paused")
    srv = start_server(tmp_path)
    context = browser.new_context()
    pg = context.new_page()
    try:
        pg.goto(f"{srv.url}/?token={srv.token}")
        started = time.monotonic()
        pg.goto(f"{srv.url}/#/session/{sid}")
        expect(pg.locator("#curve")).to_have_attribute("data-points", "10000", timeout=30_000)
        loaded = time.monotonic() - started
        # still responsive: a click on the page is handled at once
        t0 = time.monotonic()
        pg.click("header a.brand")
        expect(pg.locator("#sessions")).to_be_visible(timeout=10_000)
        assert loaded < 15 and time.monotonic() - t0 < 5, (loaded, time.monotonic() - t0)
    finally:
        context.close()
        stop_server(srv)


def test_the_page_reconnects_after_a_server_restart(browser: Browser, tmp_path: Path) -> None:
    from tests.conftest import free_port

    port = free_port()
    srv = start_server(tmp_path, port=port)
    context = browser.new_context()
    pg = context.new_page()
    try:
        with srv.client() as client:
            sid = client.post(
                "/api/sessions",
                json={
                    "plant": "pendulum",
                    "algorithm": "er-q-samples",
                    "trajectories": 40,
                    "params": {"eval_every": 2},
                },
            ).json()["id"]
        pg.goto(f"{srv.url}/?token={srv.token}")
        pg.goto(f"{srv.url}/#/session/{sid}")
        # the stream is up; nothing runs, so nothing is "live" (issue 29, point 9: a finished run said so)
        expect(pg.locator("#link-state")).to_have_attribute("data-state", "open", timeout=15_000)
        expect(pg.locator("#link-state")).to_have_text("")
        expect(pg.locator("#stage-row")).to_be_hidden()
        stop_server(srv)
        expect(pg.locator("#link-state")).to_have_text("reconnecting…", timeout=15_000)
        srv = start_server(tmp_path, port=port)
        expect(pg.locator("#link-state")).to_have_attribute("data-state", "open", timeout=30_000)
        with srv.client() as client:
            client.post(f"/api/sessions/{sid}/start")
        expect(pg.locator("#session-status")).to_have_text("finished", timeout=120_000)
        expect(pg.locator("#link-state")).to_have_text("")
        expect(pg.locator("#curve")).to_have_attribute(
            "data-points", "21", timeout=20_000
        )  # no reload, no duplicates
    finally:
        context.close()
        stop_server(srv)


def test_per_run_lines_and_the_experiment_csv(page: Page, server: LabServer) -> None:
    with server.client() as client:
        exp = client.post(
            "/api/experiments",
            json={
                "name": "runs",
                "plant": "pendulum",
                "algorithms": ["er-q-samples"],
                "runs": 3,
                "trajectories": 4,
                "params": {"eval_every": 2},
            },
        ).json()
    page.goto(f"{server.url}/#/experiment/{exp['id']}")
    expect(page.locator("#experiment-status")).to_have_text("3/3 sessions done", timeout=180_000)
    page.check("#per-run")
    expect(page.locator("#experiment-chart")).to_have_attribute("data-runs", "3", timeout=20_000)
    with server.client() as client:
        lines = client.get(f"/api/experiments/{exp['id']}/export").text.strip().splitlines()
    import csv

    rows = list(csv.DictReader(lines))
    assert len(rows) == 3 * 3 and list(rows[0])[:4] == ["algorithm", "session", "seed", "source"]
    assert list(rows[0])[-3:] == ["l", "interaction_time", "return"]
    # every run's settings beside its curve (issue 19, point 2): rbf_points as JSON, the rest as they are
    assert {r["alpha"] for r in rows} == {"0.1"} and {r["eval_every"] for r in rows} == {"2"}
    assert {r["seed"] for r in rows} == {"0", "1", "2"} and {r["source"] for r in rows} == {"simulated"}


def test_a_session_page_shows_what_it_runs_with(page: Page, server: LabServer) -> None:
    """Seed, source and every resolved setting beside the paper's default, the changed ones marked; the
    sessions list has the seed (issue 19, point 2)."""
    with server.client() as client:
        body = {
            "plant": "pendulum",
            "algorithm": "er-q-samples",
            "seed": 7,
            "trajectories": 2,
            "params": {"alpha": 0.3, "N": 4},
        }
        sid = client.post("/api/sessions", json=body).json()["id"]
    page.goto(f"{server.url}/#/session/{sid}")
    expect(page.locator("h1")).to_contain_text("(simulated), seed 7")
    config = page.locator("#session-config")
    expect(config.locator("summary")).to_contain_text("seed 7, simulated, 3 setting(s) not the paper's")
    expect(config.locator("tr.differs")).to_have_count(3)  # alpha, N and trajectories
    expect(config.locator("tr[data-field=alpha].differs td").first).to_have_text("0.3")
    expect(config.locator("tr[data-field=alpha] td").nth(1)).to_have_text("0.1")
    expect(config.locator("tr[data-field=T]:not(.differs) td").first).to_have_text("300")
    page.goto(f"{server.url}/#/sessions")
    expect(page.locator(f"#sessions tr[data-session='{sid}'] td").nth(6)).to_have_text(
        "7"
    )  # after id and name


def test_a_session_page_shows_its_lifecycle_and_where_it_ran(page: Page, server: LabServer) -> None:
    """Issue 24: the lifecycle log on the page, live: the worker killed under the page's eyes, its
    interruption and the lab's own resume appear as they happen; once finished, where it ran stays."""
    import os
    import signal

    with server.client() as client:
        body = {
            "plant": "pendulum",
            "algorithm": "er-q-samples",
            "trajectories": 150,
            "params": {"eval_every": 50},
        }
        sid = client.post("/api/sessions", json=body).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 2)
        page.goto(f"{server.url}/#/session/{sid}")
        expect(page.locator("#placement")).to_contain_text("runs on local worker")
        events = page.locator("#session-events")
        events.locator("summary").click()
        expect(events.locator("tr[data-kind=epoch]")).to_have_count(1)
        pid = client.get("/api/health").json()["workers"]["pids"][str(sid)]
        os.kill(int(pid), signal.SIGKILL)
        expect(
            events.locator("tr.warning", has_text="interrupted: worker process ended with signal 9")
        ).to_be_visible(timeout=20_000)
        expect(events.locator("tr[data-kind=resume]")).to_contain_text("resumed by the lab")
        expect(events.locator("summary")).to_contain_text("1 interruption(s)")
        wait_status(client, sid, ("finished",), timeout=120)
        expect(page.locator("#session-status")).to_have_text("finished", timeout=15_000)
        expect(page.locator("#placement")).to_contain_text("ran on local worker")
        epoch = client.get(f"/api/sessions/{sid}").json()["epoch"]
        expect(page.locator("#placement")).to_contain_text(f"run {epoch}")
        expect(events.locator("tr[data-kind=placement]")).to_have_count(2)


def test_twenty_sessions_keep_the_sessions_page_responsive(page: Page, server: LabServer) -> None:
    with server.client() as client:
        ids = [
            client.post(
                "/api/sessions",
                json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 400, "seed": s},
            ).json()["id"]
            for s in range(20)
        ]
        for sid in ids:
            client.post(f"/api/sessions/{sid}/start")
    try:
        t0 = time.monotonic()
        page.goto(f"{server.url}/#/sessions")
        expect(page.locator(f"#sessions tr[data-session='{ids[-1]}']")).to_be_visible(timeout=15_000)
        page.select_option("#filter-status", "queued")
        expect(page.locator("#sessions tbody tr[data-status=running]")).to_have_count(0, timeout=10_000)
        assert time.monotonic() - t0 < 20
    finally:
        with server.client() as client:
            for sid in ids:
                client.post(f"/api/sessions/{sid}/stop")
            for sid in ids:
                wait_status(client, sid, ("stopped", "finished"), timeout=60)


def test_a_rig_in_the_form_timing_on_the_page_and_the_3d_view_following_it(
    page: Page, server: LabServer
) -> None:
    import subprocess
    import sys

    rig = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "rig",
            "serve",
            "--plant",
            "pendulum",
            "--id",
            "uirig",
            "--credentials",
            str(server.login("uirig")),
            "--connect",
            f"tcp/127.0.0.1:{server.zenoh_port}",
            # the page is under test here, not the watchdog: this VM's host stalls (up to 110 ms) once fired
            # the default 50 ms one while the lab drove the rig to a start
            *("--watchdog", "60"),
        ],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        with server.client() as client:
            poll_until(
                lambda: any(p.get("rig") == "uirig" for p in client.get("/api/plants").json()),
                30,
                "rig uirig listed",
                0.2,
            )
            page.goto(f"{server.url}/#/new")
            expect(page.locator("select[name=plant] option[value='rig:uirig:pendulum']")).to_have_count(
                1, timeout=10_000
            )
            body = {
                "plant": "pendulum",
                "algorithm": "er-q-samples",
                "trajectories": 6,
                "params": {"T": 200, "eval_every": 100},
                "source": {"rig": "uirig", "teleport": True},
            }
            sid = client.post("/api/sessions", json=body).json()["id"]
            page.goto(f"{server.url}/#/session/{sid}")
            page.locator("#view-live").scroll_into_view_if_needed()
            client.post(f"/api/sessions/{sid}/start")
            expect(page.locator("#session-status")).to_have_text("running", timeout=60_000)
            page.click("#view-live")
            expect(page.locator("#missed-deadlines")).to_be_visible(timeout=60_000)
            mine = {"viewer": page.locator("#viewer").get_attribute("data-viewer")}
            poll_until(
                lambda: client.get("/api/viewer", params=mine).json()["playing"].get("frames", 0) >= 5,
                30,
                "poses from the live feed",
                0.2,
            )
            assert client.get("/api/viewer", params=mine).json()["playing"]["what"] == "live"
            expect(page.locator("#session-status")).to_have_text("finished", timeout=120_000)
            # issue 27: the trial's broken transitions (not one period, not replayed), as the API lists them
            last = client.get(f"/api/sessions/{sid}/trajectories/6").json()
            expect(page.locator("#broken-transitions")).to_have_attribute(
                "data-count", str(sum(last["broken"] or [])), timeout=30_000
            )
            # the timing of every trial, drawn: one point per trial of the six
            expect(page.locator("#timing-history")).to_have_attribute("data-trials", "6", timeout=30_000)
            # milliseconds and counts in panels of their own, each axis in its unit (issue 19, point 8)
            expect(page.locator("#timing-latency")).to_have_attribute("data-axes", "ms")
            expect(page.locator("#timing-counts")).to_have_attribute("data-axes", "samples")
            # no simulator near-optimal line over a rig's curve, and a word on why (issue 19, point 8)
            expect(page.locator("#reference-note")).to_contain_text("its own start states")
            assert "near-optimal" not in page.locator("#curve .u-legend").inner_text()
            shot(page, "rig-session")
    finally:
        rig.terminate()
        rig.wait(10)


def test_the_rigs_page_lists_rigs_and_its_stop_button_stops_one(page: Page, server: LabServer) -> None:
    import subprocess
    import sys

    rig = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "backend.cli",
            "rig",
            "serve",
            "--plant",
            "pendulum",
            "--id",
            "uirig2",
            "--credentials",
            str(server.login("uirig2")),
            "--no-teleport",
            "--connect",
            f"tcp/127.0.0.1:{server.zenoh_port}",
        ],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        page.goto(f"{server.url}/#/rigs")
        row = page.locator("#rigs tr[data-rig='uirig2']")
        expect(row).to_have_attribute("data-health", "online", timeout=30_000)
        expect(row.locator("td.plant")).to_have_text("pendulum")
        expect(row.locator("td.teleport")).to_have_text("no")
        expect(row.locator("td.flags")).to_contain_text("safe", timeout=10_000)
        with server.client() as client:
            body = {
                "plant": "pendulum",
                "algorithm": "er-q-samples",
                "trajectories": 30,
                "params": {"T": 300, "eval_every": 100},
                "source": {"rig": "uirig2"},
            }
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            expect(row.locator("td.session")).to_have_text(f"#{sid}", timeout=60_000)
            expect(row.locator("td.flags")).to_contain_text("running", timeout=30_000)
            row.locator("button[data-action=rig-safe]").click()
            expect(page.locator("#rig-note")).to_contain_text(f"session #{sid} stopped", timeout=5_000)
            expect(row.locator("td.flags")).to_contain_text("latched", timeout=5_000)
            assert client.get(f"/api/sessions/{sid}").json()["status"] == "stopped"
        shot(page, "rigs")
    finally:
        rig.terminate()
        rig.wait(10)


def test_a_stop_the_rig_does_not_confirm_is_an_alarm_on_the_session_and_rigs_pages(
    page: Page, server: LabServer
) -> None:
    """Issue 25: a rig that answers the stop but never latches (the fake "broken" rig). The stop answers
    stop_acknowledged: false, the session page and the rigs page show the alarm, and no session may start
    on the rig."""
    from tests.backend.rig_support import end, start_fake, teleport_session

    rig = start_fake(server, "broken", "uinolatch")
    try:
        with server.client() as client:
            poll_until(
                lambda: "uinolatch" in [r["rig"] for r in client.get("/api/rigs").json()], 30, "rig seen"
            )
            sid = client.post(
                "/api/sessions", json=teleport_session("uinolatch", 20, T=200, eval_every=100)
            ).json()["id"]
            page.goto(f"{server.url}/#/session/{sid}")
            client.post(f"/api/sessions/{sid}/start")
            expect(page.locator("#session-status")).to_have_text("running", timeout=60_000)
            answer = client.post(f"/api/sessions/{sid}/stop").json()
            assert answer["status"] == "stopped" and answer["stop_acknowledged"] is False
            alarm = page.locator("#stop-alarm")
            expect(alarm).to_have_text("rig uinolatch did not confirm the emergency stop", timeout=10_000)
            refused = client.post("/api/sessions", json=teleport_session("uinolatch", 2))
            assert refused.status_code == 422 and "has not confirmed its emergency stop" in refused.text
            page.goto(f"{server.url}/#/rigs")
            row = page.locator("#rigs tr[data-rig='uinolatch']")
            expect(row).to_have_attribute("data-stop", "unconfirmed", timeout=10_000)
            expect(row.locator("td.estop[role=alert]")).to_contain_text(
                "ALARM: rig uinolatch did not confirm"
            )
    finally:
        end(rig)


AXE = REPO / "frontend" / "node_modules" / "axe-core" / "axe.min.js"


def test_no_page_has_a_critical_or_serious_accessibility_violation(page: Page, server: LabServer) -> None:
    """axe-core (from npm, run inside the page) on every page of the dashboard: labels for every input and
    select, contrast, table headers, names for controls."""
    with server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 4}
        ).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_status(client, sid, ("finished",), timeout=120)
        body = {
            "name": "a11y",
            "plant": "pendulum",
            "algorithms": ["er-q-samples"],
            "runs": 1,
            "trajectories": 2,
        }
        eid = client.post("/api/experiments", json=body).json()["id"]
        sweep = {
            "name": "a11y",
            "plant": "pendulum",
            "algorithm": "er-q-samples",
            "space": {"alpha": [0.1, 0.2], "N": [1, 2]},
            "runs": 1,
            "trajectories": 1,
            "params": {"T": 20},
        }
        swid = client.post("/api/sweeps", json=sweep).json()["id"]
    found = {}
    routes = (
        ("#/sessions", f"#sessions tr[data-session='{sid}']"),
        ("#/sessions?cols=alpha&group=setting.alpha", "#run-groups tr[data-group]"),
        ("#/new", "input[name=alpha]"),
        (f"#/new?clone={sid}", "input[name=alpha]"),
        ("#/new-experiment", "select"),
        ("#/experiments", f"#experiments-table tr[data-experiment='{eid}']"),
        (f"#/session/{sid}", "#policy-map[data-l]"),
        (f"#/experiment/{eid}", "#experiment-status"),
        ("#/rigs", "main"),
        (f"#/compare?ids={sid},{sid}", "#compare-diff"),
        ("#/sweeps", f"#sweeps-table tr[data-sweep='{swid}']"),
        (f"#/sweep/{swid}", "#sweep-ranking tr[data-point]"),
        ("#/new-sweep", "#sweep-dimensions select"),
    )
    # issue 29: at a phone's 390 px the navigation spilled out of the header (white on light); every page
    # at the three widths the researcher used
    for (route, ready), width in itertools.product(routes, (1440, 1920, 390)):
        page.set_viewport_size({"width": width, "height": 900})
        page.goto(f"{server.url}/{route}")
        expect(page.locator(ready).first).to_be_attached(timeout=20_000)
        # issue 29: one <h1> a page, and the tab titled by it (every tab said "ER Lab")
        expect(page.locator("main h1")).to_have_count(1)
        heading = page.locator("main h1").inner_text().strip()
        expect(page).to_have_title(f"{heading} · ER Lab")
        if route == "#/rigs":  # the hint names this lab's own address (it was a hard-coded default)
            with server.client() as client:
                listen = client.get("/api/health").json()["zenoh"]["listen"]
            expect(page.locator("#rigs-empty")).to_contain_text(f"--connect {listen[0]}")
        # evaluated by the browser's DevTools, not as a page script: the dashboard's CSP allows no inline one
        page.evaluate(AXE.read_text() + "\n;void 0")
        violations = page.evaluate(
            "async () => (await axe.run(document, {resultTypes: ['violations']})).violations"
            ".filter(v => v.impact === 'critical' || v.impact === 'serious')"
            ".map(v => `${v.id}: ${v.nodes.map(n => n.target.join(' ')).slice(0, 3).join(', ')}`)"
        )
        if violations:
            found[f"{route} at {width} px"] = violations
        # nothing wider than the window at desktop widths (the run table was 1 529 px at 1 440, its
        # buttons cut off): a wide table scrolls inside its own box
        if width >= 1440:
            wide = page.evaluate("document.documentElement.scrollWidth - window.innerWidth")
            if wide > 0:
                found[f"{route} at {width} px"] = [f"the page is {wide} px wider than the window"]
    assert found == {}, found


def test_a_sweep_page_ranks_its_points_and_maps_them(page: Page, server: LabServer) -> None:
    """A 2 × 2 grid from the API: the ranking table best first, a heat-map cell per pair of values, the
    metric picker re-ranking, and the sweeps list in the navigation linking to it."""
    body = {
        "name": "ui sweep",
        "plant": "pendulum",
        "algorithm": "er-q-samples",
        "space": {"alpha": [0.05, 0.4], "N": [1, 3]},
        "runs": 2,
        "trajectories": 3,
        "params": {"T": 60, "eval_every": 1},
    }
    with server.client() as client:
        sweep = client.post("/api/sweeps", json=body).json()
    page.click("nav a[href='#/sweeps']")
    page.click(f"#sweeps-table tr[data-sweep='{sweep['id']}'] a")
    expect(page.locator("#sweep-status")).to_contain_text("8/8 runs finished", timeout=120_000)
    rows = page.locator("#sweep-ranking tbody tr")
    expect(rows).to_have_count(4)
    values = [float(v) for v in rows.evaluate_all("rs => rs.map(r => r.dataset.value)")]
    assert values == sorted(values, reverse=True)  # final return, best first
    cells = page.locator("#sweep-heatmap rect.sweep-cell")
    expect(cells).to_have_count(4)
    mapped = sorted(float(v) for v in cells.evaluate_all("cs => cs.map(c => c.dataset.value)"))
    assert mapped == sorted(values)  # each point in its cell (two settings, nothing projected away)
    page.select_option("#sweep-metric", "auc")
    expect(page.locator("#sweep-ranking")).to_have_attribute("data-metric", "auc")
    auc = [float(v) for v in rows.evaluate_all("rs => rs.map(r => r.dataset.value)")]
    assert auc == sorted(auc, reverse=True) and auc != values
    shot(page, "sweep")
    page.select_option("#sweep-y", "alpha")  # x = y: the metric against one setting instead
    expect(page.locator("#sweep-scatter circle.sweep-dot")).to_have_count(4)
    rows.first.locator("a").click()
    expect(page.locator("h1")).to_contain_text("ui sweep")  # the point's experiment page


def test_experiments_are_listed_and_link_each_run(page: Page, server: LabServer) -> None:
    """Issue 19, point 3: an experiments list in the navigation; an experiment page links to its runs."""
    with server.client() as client:
        body = {
            "name": "listed",
            "plant": "pendulum",
            "algorithms": ["er-q-samples", "er-sarsa-samples"],
            "runs": 2,
            "trajectories": 2,
        }
        exp = client.post("/api/experiments", json=body).json()
        listed = client.get("/api/experiments").json()
        assert listed[0]["id"] == exp["id"] and listed[0]["sessions"] == 4
    page.click("nav a[href='#/experiments']")
    row = page.locator(f"#experiments-table tr[data-experiment='{exp['id']}']")
    expect(row).to_contain_text("listed")
    row.locator("a").click()
    expect(page.locator("#experiment-status")).to_have_text("4/4 sessions done", timeout=120_000)
    runs = page.locator("#experiment-runs tbody tr")
    expect(runs).to_have_count(4)
    first = exp["sessions"][0]["id"]
    page.click(f"#experiment-runs tr[data-session='{first}'] a")
    expect(page.locator("h1")).to_contain_text(f"Session #{first}")


def test_the_learning_curve_takes_the_width_of_the_screen(browser: Browser, server: LabServer) -> None:
    """Issue 19, point 7: no fixed 640 px chart; the near-optimal line names what it is measured from."""
    with server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 1}
        ).json()["id"]
    sizes = {}
    for width in (1024, 1920):
        context = browser.new_context(viewport={"width": width, "height": 1000})
        page = context.new_page()
        page.goto(f"{server.url}/?token={server.token}")
        page.goto(f"{server.url}/#/session/{sid}")
        canvas = page.locator("#curve canvas").first
        expect(canvas).to_be_visible(timeout=15_000)
        sizes[width] = canvas.bounding_box()["width"]  # type: ignore[index]
        expect(page.locator("#curve .u-legend")).to_contain_text("near-optimal (simulator, the paper's X0)")
        context.close()
    assert sizes[1920] > 1.5 * sizes[1024] and sizes[1920] > 1200, sizes


def test_the_run_table_sorts_searches_keeps_its_state_in_the_url_and_compares(
    page: Page, server: LabServer
) -> None:
    """Issue 19: the run table (sortable, searchable, setting columns, filters in the URL) and the compare view
    (curves overlaid, what differs)."""
    with server.client() as client:
        ids = []
        for alpha in (0.05, 0.3, 0.6):
            body = {
                "plant": "pendulum",
                "algorithm": "er-q-samples",
                "trajectories": 3,
                "params": {"alpha": alpha, "T": 80, "eval_every": 1},
            }
            sid = client.post("/api/sessions", json=body).json()["id"]
            client.post(f"/api/sessions/{sid}/start")
            ids.append(sid)
        done = [wait_status(client, sid, ("finished",), timeout=120) for sid in ids]
    best = {s["id"]: s["progress"]["best_return"] for s in done}
    assert all(
        b is not None and b >= s["progress"]["latest_return"]
        for b, s in zip(best.values(), done, strict=True)
    )
    page.goto(f"{server.url}/#/sessions?algorithm=er-q-samples&cols=alpha")
    rows = page.locator("#sessions tbody tr[data-session]")
    expect(page.locator(f"#sessions tr[data-session='{ids[1]}'] td[data-setting=alpha]")).to_have_text(
        "0.3", timeout=10_000
    )
    page.click("button.sort[data-sort=best]")  # best return, highest first
    expect(page.locator("#sessions")).to_have_attribute("data-sort", "best desc")
    order = [int(i) for i in rows.evaluate_all("rs => rs.map(r => r.dataset.session)")]
    mine = [i for i in order if i in ids]
    assert mine == sorted(ids, key=lambda i: -best[i])
    assert "sort=best" in page.evaluate("location.hash")
    page.fill("#search", "alpha=0.3 T=80")
    expect(rows).to_have_count(1)
    expect(rows.first).to_have_attribute("data-session", str(ids[1]))
    page.reload()  # the state lives in the URL: the same table after a reload
    expect(page.locator("#search")).to_have_value("alpha=0.3 T=80")
    expect(page.locator("#filter-algorithm")).to_have_value("er-q-samples")
    expect(rows).to_have_count(1)
    page.fill("#search", "")
    for sid in ids[:2]:
        page.check(f"input.select-run[data-session='{sid}']")
    page.click("#compare-selected")
    expect(page.locator("#compare-chart")).to_have_attribute("data-series", "2")
    # the compare view has what a session's chart has (issue 29, point 3), and fits its window
    chart = page.locator("#compare-chart .chart-box")
    page.select_option("#compare-smoothing", "0.6")
    page.check("#compare-log")
    expect(chart).to_have_attribute("data-y-scale", "symlog")
    page.select_option("#compare-x", "l")
    expect(chart).to_have_attribute("data-x", "l")
    expect(page.locator("#compare-chart .u-legend")).to_contain_text("near-optimal")
    page.set_viewport_size({"width": 900, "height": 900})
    page.wait_for_function("() => document.querySelector('#compare-chart canvas').clientWidth <= 900")
    with page.expect_download() as csv:
        page.click("#compare-csv")
    assert len({row.split(",")[0] for row in Path(csv.value.path()).read_text().splitlines()[1:]}) == 2
    page.set_viewport_size(VIEWPORT)  # the README's screenshot at the width of the others
    diff = page.locator("#compare-diff")
    expect(diff.locator("tr[data-field=alpha] td")).to_have_text(["0.05", "0.3"])
    expect(diff.locator("tr[data-field=T]")).to_have_count(0)  # the same in both: not listed
    expect(diff.locator("caption")).to_contain_text("What differs")
    shot(page, "compare")


@pytest.mark.parametrize(("path", "rendered"), [("/docs", ".opblock"), ("/redoc", ".api-content")])
def test_the_api_docs_render_from_the_lab_alone(
    page: Page, server: LabServer, path: str, rendered: str
) -> None:
    """Issue 26, point 4: /docs and /redoc loaded swagger-ui-dist@5 and redoc@2 from a CDN, with no integrity
    hash, and showed nothing offline. Every request of the pages goes to the lab now (and the page fixture
    fails the test on any console error: a CSP violation is one)."""
    requested: list[str] = []
    page.on("request", lambda request: requested.append(request.url))
    page.goto(f"{server.url}{path}")
    expect(page.locator(rendered).first).to_be_visible(timeout=20_000)
    assert requested and all(url.startswith((server.url, "data:", "blob:")) for url in requested), requested
    assert any("/vendor/" in url for url in requested), requested


def test_the_run_table_pages_from_the_newest_run_and_says_how_many_there_are(
    page: Page, server: LabServer
) -> None:
    """Issue 29: past 500 runs the newest never appeared and nothing said so. The table opens on the newest,
    counts them all and pages to the oldest; the page is in the URL."""
    with server.client() as client:
        made = [
            client.post(
                "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "seed": s}
            ).json()["id"]
            for s in range(105)
        ]
        total = client.get("/api/sessions", params={"limit": 1}).json()["total"]
        oldest = client.get("/api/sessions", params={"limit": 1}).json()["items"][0]["id"]
    try:
        page.goto(f"{server.url}/#/sessions")
        expect(page.locator(f"#sessions tr[data-session='{made[-1]}']")).to_be_visible(timeout=10_000)
        expect(page.locator("#sessions-page")).to_contain_text(f"runs 1–100 of {total:,}, newest first")
        expect(page.locator("#page-newer")).to_be_disabled()
        looks = page.eval_on_selector_all(
            "#page-newer, #page-older", "bs => bs.map(b => getComputedStyle(b).backgroundColor)"
        )
        assert looks[0] != looks[1]  # issue 29: a disabled button looked like an enabled one
        expect(page.locator("#sessions tbody tr[data-session]")).to_have_count(100)
        for _ in range((total - 1) // 100):
            page.click("#page-older")
        expect(page.locator(f"#sessions tr[data-session='{oldest}']")).to_be_visible()
        expect(page.locator(f"#sessions tr[data-session='{made[-1]}']")).to_have_count(0)
        expect(page.locator("#page-older")).to_be_disabled()
        assert f"page={(total - 1) // 100 + 1}" in page.evaluate("location.hash")
        page.reload()
        expect(page.locator(f"#sessions tr[data-session='{oldest}']")).to_be_visible(timeout=10_000)
        page.click("#page-newer")
        expect(page.locator("#page-older")).to_be_enabled()
    finally:
        with server.client() as client:
            for sid in made:
                client.delete(f"/api/sessions/{sid}")


def test_runs_are_started_paused_and_stopped_together_and_a_stop_asks_first(
    page: Page, server: LabServer
) -> None:
    """The experiment page acts on all its runs in one request, the run table on the selected ones; a stop of
    a simulated run asks before it ends the run for good (a rig's emergency stop never waits)."""
    with server.client() as client:
        body = {"name": "together", "plant": "pendulum", "algorithms": ["er-q-samples"], "runs": 3}
        exp = client.post("/api/experiments", json={**body, "trajectories": 400, "start": False}).json()
    ids = [s["id"] for s in exp["sessions"]]
    page.goto(f"{server.url}/#/experiment/{exp['id']}")
    page.click("[data-bulk=start]")
    expect(page.locator(".bulk-result")).to_have_text("start: 3 runs", timeout=10_000)
    page.click("[data-bulk=pause]")
    expect(page.locator(".bulk-result")).to_contain_text("pause: ", timeout=10_000)
    with server.client() as client:
        poll_until(
            lambda: all(client.get(f"/api/sessions/{i}").json()["status"] == "paused" for i in ids) or None,
            60,
            "every run paused",
        )
    page.goto(f"{server.url}/#/sessions")
    for sid in ids[:2]:
        page.locator(f"#sessions tr[data-session='{sid}'] input[type=checkbox]").check()
    page.once("dialog", lambda dialog: dialog.accept())
    page.locator(".toolbar [data-bulk=stop]").click()
    for sid in ids[:2]:
        expect(page.locator(f"#sessions tr[data-session='{sid}']")).to_have_attribute(
            "data-status", "stopped", timeout=10_000
        )
    expect(page.locator(f"#sessions tr[data-session='{ids[2]}']")).to_have_attribute("data-status", "paused")
    page.goto(f"{server.url}/#/session/{ids[2]}")
    stop = page.locator("#session-controls button[data-action=stop]")
    expect(stop).to_have_text("stop", timeout=10_000)
    page.once("dialog", lambda dialog: dialog.dismiss())
    stop.click()
    expect(page.locator("#session-status")).to_have_text("paused")  # not stopped: the user said no
    page.once("dialog", lambda dialog: dialog.accept())
    stop.click()
    expect(page.locator("#session-status")).to_have_text("stopped", timeout=10_000)


def test_a_live_curve_keeps_its_zoom_and_toggles_switches_axes_and_downloads(
    page: Page, server: LabServer
) -> None:
    """Charts for analysis while a run is live: a zoom survives new points, the x axis can be trajectories
    and logarithmic, the curve downloads as PNG and CSV; the experiment chart keeps a legend toggle the user
    turned off through its redraws."""
    with server.client() as client:
        payload = {
            "plant": "pendulum",
            "algorithm": "er-q-samples",
            "trajectories": 400,
            "params": {"eval_every": 1},
        }
        sid = client.post("/api/sessions", json=payload).json()["id"]
        client.post(f"/api/sessions/{sid}/start")
        wait_trajectories(client, sid, 8, timeout=60)
        page.goto(f"{server.url}/#/session/{sid}")
        plot = page.locator("#curve .chart-box")
        expect(plot).to_have_attribute("data-points", re.compile(r"^([89]|\d\d+)$"), timeout=15_000)
        box = page.locator("#curve .u-over").bounding_box()
        assert box is not None
        page.mouse.move(box["x"] + box["width"] * 0.2, box["y"] + box["height"] / 2)
        page.mouse.down()
        page.mouse.move(box["x"] + box["width"] * 0.5, box["y"] + box["height"] / 2, steps=5)
        page.mouse.up()
        expect(plot).to_have_attribute("data-zoomed", "true")
        zoomed = (plot.get_attribute("data-x-min"), plot.get_attribute("data-x-max"))
        points = int(plot.get_attribute("data-points") or 0)
        poll_until(
            lambda: int(plot.get_attribute("data-points") or 0) >= points + 2 or None,
            30,
            "new points drawn",
            0.2,
        )
        assert (plot.get_attribute("data-x-min"), plot.get_attribute("data-x-max")) == zoomed
        with page.expect_download() as csv:
            page.click("#curve-csv")
        rows = Path(csv.value.path()).read_text().splitlines()
        assert rows[0] == "run,l,interaction_time,samples,updates,wall,return" and len(rows) >= points + 1
        last = rows[-1].split(",")  # every x of a point: samples = interaction time / Ts, updates, compute
        assert int(last[3]) == round(float(last[2]) / 0.005) and int(last[4]) > 0 and float(last[5]) > 0
        with page.expect_download() as png:
            page.click("#curve-png")
        assert Path(png.value.path()).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        page.select_option("#curve-x", "l")
        expect(plot).to_have_attribute("data-x", "l")
        page.check("#curve-log-x")
        expect(plot).to_have_attribute("data-x-log", "true")
        for axis in ("samples", "updates", "wall"):  # issue 29, point 3: interaction time only
            page.select_option("#curve-x", axis)
            expect(plot).to_have_attribute("data-x", axis)
            expect(plot).to_have_attribute("data-x-max", re.compile(r"^[1-9][0-9.e+]*$"))
        # every panel downloads: the latest trajectory's states, as numbers
        with page.expect_download() as states:
            page.click("#trajectory-states-export-csv")
        header = Path(states.value.path()).read_text().splitlines()[0]
        assert header.startswith("t [s],") and "[rad]" in header, header
        client.post(f"/api/sessions/{sid}/stop")
        exp = client.post(
            "/api/experiments",
            json={
                "name": "toggles",
                "plant": "pendulum",
                "algorithms": ["er-q-samples"],
                "runs": 2,
                "trajectories": 60,
                "params": {"eval_every": 2},
            },
        ).json()["id"]
    page.goto(f"{server.url}/#/experiment/{exp}")
    toggle = page.locator("#band-legend input[id$=-minmax]")
    expect(toggle).to_be_checked(timeout=30_000)
    toggle.uncheck()
    expect(page.locator("#experiment-status")).to_have_text("2/2 sessions done", timeout=120_000)
    expect(page.locator("#band-legend input[id$=-minmax]")).not_to_be_checked()  # through every redraw


def test_a_sweep_is_created_watched_read_and_stopped_from_the_dashboard_alone(
    page: Page, server: LabServer
) -> None:
    def create(name: str, values: dict[str, str], trajectories: str) -> int:
        page.goto(f"{server.url}/#/sweeps")
        page.click("#new-sweep")
        page.fill("input[name=name]", name)
        page.select_option("select[name=plant]", "pendulum")
        page.select_option("select[name=algorithm]", "er-q-samples")
        page.fill("input[name=runs]", "1")
        page.fill("input[name=trajectories]", trajectories)
        for i, (setting, text) in enumerate(values.items()):
            if i > 0:
                page.click("#add-dimension")
            row = page.locator("#sweep-dimensions .dimension").nth(i)
            row.locator("select").select_option(setting)
            row.locator(".dimension-values").fill(text)
        page.click("#create-sweep")
        expect(page.locator("h1")).to_contain_text(name, timeout=10_000)
        return int(page.url.rsplit("/", 1)[1])

    create("form sweep", {"alpha": "0.1, 0.3", "N": "5, 10"}, "4")
    expect(page.locator("#sweep-status")).to_contain_text("4/4 runs finished", timeout=120_000)
    expect(page.locator("#sweep-parallel path.parallel-line")).to_have_count(4)
    expect(page.locator("#sweep-importance li")).to_have_count(2)  # alpha and N, shares summing to 1
    shares = page.locator("#sweep-importance li").evaluate_all("ls => ls.map(l => Number(l.dataset.share))")
    assert abs(sum(shares) - 1) < 0.01
    expect(page.locator("#sweep-heatmap rect[data-mark=best]")).to_have_count(1)
    long = create("stopped sweep", {"alpha": "0.1, 0.2"}, "400")
    page.once("dialog", lambda dialog: dialog.accept())
    page.click("[data-bulk=stop]")
    expect(page.locator(".bulk-result")).to_contain_text("stop: 2 runs", timeout=10_000)
    with server.client() as client:
        points = client.get(f"/api/sweeps/{long}").json()["points"]
        for point in points:
            runs = client.get(f"/api/experiments/{point['experiment']}").json()["sessions"]
            assert {s["status"] for s in runs} == {"stopped"}


def test_a_run_is_named_and_tagged_on_its_page_and_found_by_its_tag_in_the_table(
    page: Page, server: LabServer
) -> None:
    with server.client() as client:
        sid = client.post(
            "/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples", "trajectories": 2}
        ).json()["id"]
    page.allowed_status = {422}  # type: ignore[attr-defined]  # the too-long tag's answer, asked for below
    page.goto(f"{server.url}/#/session/{sid}")
    page.click("#run-notes-panel summary")
    page.fill("#run-name", "first try")
    page.fill("#run-tags", "ablation, keep")
    page.fill("#run-notes", "the paper's grid")
    page.click("#run-notes-save")
    expect(page.locator("#run-notes-said")).to_have_text("saved")
    page.fill("#run-tags", "x" * 41)
    page.click("#run-notes-save")
    expect(page.locator("#run-notes-said")).to_have_class("error")
    page.goto(f"{server.url}/#/sessions")
    page.fill("#search", "ablation")
    rows = page.locator("#sessions tbody tr[data-session]")
    expect(rows).to_have_count(1, timeout=10_000)
    row = rows.first
    expect(row).to_have_attribute("data-session", str(sid))
    expect(row.locator("td.run-label")).to_contain_text("first try")
    expect(row.locator("span.tag")).to_have_count(2)
    with server.client() as client:
        stored = client.get(f"/api/sessions/{sid}").json()
    assert (stored["name"], stored["tags"], stored["notes"]) == (
        "first try",
        ["ablation", "keep"],
        "the paper's grid",
    )

"""Issue 29, points 7 and 9, in the browser against a real lab: the new-experiment form had no
hyperparameters, seed or source, and no run could be cloned; an unknown id showed a raw error with no way
back, there was no skip link or shortcut, a goalkeeper legend listed a near-optimal line that does not exist,
and one run's gap CI read "[−100.0%, −100.0%]"."""

from __future__ import annotations

import re

import pytest
from playwright.sync_api import Page, expect

from tests.conftest import LabServer
from tests.polling import wait_status

pytestmark = pytest.mark.browser


def test_an_experiment_takes_shared_settings_a_seed_and_waits_to_be_started(
    page: Page, server: LabServer
) -> None:
    page.goto(f"{server.url}/#/new-experiment")
    page.check("input[name=algorithms][value=er-q-samples]")
    page.check("input[name=algorithms][value=er-sarsa-samples]")
    expect(page.locator("#exp-param-alpha")).to_be_visible()  # a setting both take
    page.fill("input[name=name]", "shared alpha")
    page.fill("input[name=runs]", "2")
    page.fill("input[name=trajectories]", "2")
    page.fill("input[name=seed]", "7")
    page.fill("#exp-param-alpha", "abc")
    page.allowed_status = {422}  # type: ignore[attr-defined]
    page.click("#create-experiment-only")
    expect(page.locator(".field-error[data-for=alpha]")).not_to_be_empty()  # named at its field
    page.fill("#exp-param-alpha", "0.3")
    page.click("#create-experiment-only")
    expect(page).to_have_url(re.compile(r"#/experiment/\d+$"), timeout=10_000)
    experiment = int(page.url.rsplit("/", 1)[1])
    with server.client() as client:
        runs = client.get("/api/sessions", params={"experiment": experiment}).json()["items"]
    assert sorted(s["seed"] for s in runs if s["algorithm"] == "er-q-samples") == [7, 8]
    assert {s["config"]["alpha"] for s in runs} == {0.3} and {s["status"] for s in runs} == {"created"}
    assert {s["config"]["trajectories"] for s in runs} == {2} and len(runs) == 4


def test_a_run_is_cloned_with_every_setting_it_had(page: Page, server: LabServer) -> None:
    with server.client() as client:
        body = {
            "plant": "pendulum",
            "algorithm": "er-q-samples",
            "seed": 5,
            "params": {"alpha": 0.2, "T": 120},
        }
        original = client.post("/api/sessions", json=body).json()
    page.goto(f"{server.url}/#/session/{original['id']}")
    page.click("#clone-run")
    expect(page.locator("h1")).to_have_text(f"New session: a clone of #{original['id']}")
    expect(page.locator("#param-alpha")).to_have_value("0.2")
    expect(page.locator("#param-T")).to_have_value("120")
    expect(page.locator("input[name=seed]")).to_have_value("5")
    page.fill("input[name=seed]", "6")  # the one thing changed
    page.click("#create-only")
    expect(page).to_have_url(re.compile(r"#/session/\d+$"), timeout=10_000)
    with server.client() as client:
        clone = client.get(f"/api/sessions/{int(page.url.rsplit('/', 1)[1])}").json()
    assert clone["id"] != original["id"] and clone["seed"] == 6 and clone["status"] == "created"
    assert clone["config"] == original["config"]


def test_an_unknown_id_says_so_and_leads_back(page: Page, server: LabServer) -> None:
    page.allowed_status = {404}  # type: ignore[attr-defined]
    page.goto(f"{server.url}/#/session/999999")
    expect(page.locator("h1")).to_have_text("Not found")
    expect(page.locator("#page-error")).to_contain_text("session 999999 does not exist")
    assert page.title() == "Not found · ER Lab"
    page.click("#back-to-runs")
    expect(page.locator("h1")).to_have_text("Runs")


def test_the_keyboard_reaches_the_page_and_the_main_tasks(page: Page, server: LabServer) -> None:
    page.goto(f"{server.url}/#/sessions")
    expect(page.locator("h1")).to_have_text("Runs")
    page.locator("body").focus()
    page.keyboard.press("Tab")
    expect(page.locator("#skip-link")).to_be_focused()  # the first stop: past the header to the page
    page.keyboard.press("Enter")
    assert page.evaluate("document.activeElement.classList.contains('view')")
    page.keyboard.press("/")
    expect(page.locator("#search")).to_be_focused()
    page.keyboard.type("g")  # typed into the search box: no shortcut while typing
    expect(page.locator("#search")).to_have_value("g")
    page.locator("#search").blur()
    page.keyboard.press("g")
    page.keyboard.press("e")
    expect(page.locator("h1")).to_have_text("Experiments")
    page.keyboard.press("n")
    expect(page.locator("h1")).to_have_text("New session")


def test_a_goalkeeper_curve_lists_no_line_it_lacks_and_one_run_has_no_ci(
    page: Page, server: LabServer
) -> None:
    with server.client() as client:
        keeper = client.post(
            "/api/sessions", json={"plant": "goalkeeper", "algorithm": "er-q-samples"}
        ).json()
        body = {
            "name": "one run",
            "plant": "pendulum",
            "algorithms": ["er-q-samples"],
            "runs": 1,
            "trajectories": 2,
        }
        experiment = client.post("/api/experiments", json=body).json()
        run = client.get("/api/sessions", params={"experiment": experiment["id"]}).json()["items"][0]
        wait_status(client, run["id"], ("finished",), timeout=120)
    page.goto(f"{server.url}/#/session/{keeper['id']}")
    expect(page.locator("#reference-note")).to_contain_text("no near-optimal reference")
    expect(page.locator("#curve .u-legend")).not_to_contain_text("near-optimal")
    page.goto(f"{server.url}/#/experiment/{experiment['id']}")
    gap = page.locator("td.gap").first
    expect(gap).to_contain_text("one run: no CI", timeout=20_000)
    assert "-100.0%" not in gap.inner_text() and "−100.0%" not in gap.inner_text()


def test_the_new_session_form_shows_only_the_settings_that_apply(page: Page, server: LabServer) -> None:
    """Issue 29, point 7: all 23 settings were shown, applicable or not (a softmax temperature beside
    ε-greedy, prioritized replay's five beside uniform replay)."""
    page.goto(f"{server.url}/#/new")
    row = lambda name: page.locator(f"#param-{name}").locator("xpath=ancestor::tr")  # noqa: E731
    expect(row("epsilon0")).to_be_visible()
    expect(row("temperature")).to_be_hidden()
    expect(row("priority_exponent")).to_be_hidden()
    expect(row("updates_per_stage")).to_be_hidden()
    page.select_option("#param-exploration", "softmax")
    expect(row("temperature")).to_be_visible()
    expect(row("epsilon0")).to_be_hidden()
    page.select_option("#param-order", "prioritized")
    expect(row("priority_exponent")).to_be_visible()
    page.fill("#param-temperature", "2.5")
    page.click("#create-only")
    expect(page).to_have_url(re.compile(r"#/session/\d+$"), timeout=10_000)
    with server.client() as client:
        made = client.get(f"/api/sessions/{int(page.url.rsplit('/', 1)[1])}").json()
    assert made["config"]["exploration"] == "softmax" and made["config"]["temperature"] == 2.5
    assert made["config"]["order"] == "prioritized"

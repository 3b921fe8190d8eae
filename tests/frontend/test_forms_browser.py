"""Issue 29, point 7: the new-experiment form had no hyperparameters, seed or source, and no run could be
cloned. In the browser against a real lab: an experiment made with shared settings, a seed and without
starting; a bad setting named at its field; a run cloned with every setting it had."""

from __future__ import annotations

import re

from playwright.sync_api import Page, expect

from tests.conftest import LabServer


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

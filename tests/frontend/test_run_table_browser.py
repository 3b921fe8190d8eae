"""Issue 29, the run table for thousands of runs, in the browser against a real lab: a sort by a setting or
a return is the server's, over every page; runs group by a setting with each group's mean and open from
there; a sweep's runs name their sweep; new runs and changed rows arrive over the stream, with no polling
of the list; a selection is tagged and deleted in one click each."""

from __future__ import annotations

import statistics
from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect

from tests.conftest import LabServer, start_server, stop_server
from tests.frontend.browser_support import shot
from tests.run_table_data import ALPHAS, latest_return, write_finished_runs

pytestmark = pytest.mark.browser

RUNS = 130  # more than a page of 100: a sort that were the page's own would miss the other 30


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabServer]:
    data_dir = tmp_path_factory.mktemp("run_table_ui")
    write_finished_runs(data_dir / "erlab.db", RUNS, sweep="alpha-grid")
    srv = start_server(data_dir)
    yield srv
    stop_server(srv)


def shown_ids(page: Page) -> list[int]:
    return [
        int(i)
        for i in page.locator("#sessions tbody tr[data-session]").evaluate_all(
            "rs => rs.map(r => r.dataset.session)"
        )
    ]


def test_sorts_span_pages_and_groups_carry_their_means(page: Page, server: LabServer) -> None:
    page.goto(f"{server.url}/#/sessions?cols=alpha")
    expect(page.locator("#sessions tbody tr[data-session]")).to_have_count(100, timeout=10_000)
    # a sweep's run says which sweep, by name, and which point
    membership = page.locator(f"#sessions tr[data-session='{RUNS}'] td.membership")
    expect(membership.locator("a[data-sweep]")).to_have_text("sweep alpha-grid")
    expect(membership.locator("a.point")).to_have_text(f"alpha={ALPHAS[(RUNS - 1) % len(ALPHAS)]}")
    page.click("button.sort[data-sort=latest]")  # highest latest return first, over all 130 runs
    expect(page.locator("#sessions")).to_have_attribute("data-sort", "latest desc")
    expect(page.locator("#sessions-page")).to_contain_text(f"runs 1–100 of {RUNS}, by latest")
    expect(page.locator("#sessions tbody tr[data-session]").first).to_have_attribute(
        "data-session", str(RUNS)
    )
    assert 1 not in shown_ids(page)  # the worst run is on the second page, not sorted into this one
    page.click("#page-older")
    expect(page.locator("#sessions tbody tr[data-session]").last).to_have_attribute("data-session", "1")
    page.click("button.sort[data-sort='setting.alpha']")  # a picked setting is a sortable column
    expect(page.locator("#sessions")).to_have_attribute("data-sort", "setting.alpha desc")
    alphas = page.locator("#sessions td[data-setting=alpha]").all_inner_texts()
    assert alphas[0] == "0.5" and alphas == sorted(alphas, key=float, reverse=True)
    assert "sort=setting.alpha" in page.evaluate("location.hash")

    page.select_option("#group-by", "setting.alpha")
    groups = page.locator("#run-groups tbody tr")
    expect(groups).to_have_count(len(ALPHAS))
    for k, alpha in enumerate(ALPHAS):
        mine = [latest_return(i) for i in range(RUNS) if i % len(ALPHAS) == k]
        cell = page.locator(f"#run-groups tr[data-group='{alpha}'] td.latest-mean")
        assert float(cell.get_attribute("data-value") or "nan") == pytest.approx(statistics.mean(mine))
        expect(page.locator(f"#run-groups tr[data-group='{alpha}'] td.runs")).to_have_text(str(len(mine)))
    shot(page, "run-groups")
    page.locator("#run-groups tr[data-group='0.5'] button.open-group").click()
    expect(page.locator("#search")).to_have_value("alpha=0.5")
    expect(page.locator("#run-groups")).to_be_hidden()
    expect(page.locator("#sessions-page")).to_contain_text(f"of {RUNS // len(ALPHAS)}")
    page.reload()  # sort, columns and search live in the URL
    expect(page.locator("#search")).to_have_value("alpha=0.5")
    expect(page.locator("#sessions")).to_have_attribute("data-sort", "setting.alpha desc", timeout=10_000)


def test_new_and_changed_runs_arrive_over_the_stream_and_a_selection_is_tagged_and_deleted(
    page: Page, server: LabServer
) -> None:
    page.goto(f"{server.url}/#/sessions")
    expect(page.locator("#sessions tbody tr[data-session]")).to_have_count(100, timeout=10_000)
    listed: list[str] = []
    page.on("request", lambda r: listed.append(r.url) if "/api/sessions?" in r.url else None)
    with server.client() as client:
        made = client.post("/api/sessions", json={"plant": "pendulum", "algorithm": "er-q-samples"}).json()[
            "id"
        ]
        row = page.locator(f"#sessions tr[data-session='{made}']")
        expect(row).to_be_visible(timeout=10_000)  # no reload: the stream said a run came
        expect(page.locator("#sessions tbody tr[data-session]").first).to_have_attribute(
            "data-session", str(made)
        )
        reads = len(listed)
        client.patch(f"/api/sessions/{made}", json={"name": "streamed"})
        expect(row.locator("td.run-label")).to_have_text("streamed", timeout=10_000)
        assert all(f"ids={made}" in url for url in listed[reads:]), listed[reads:]  # that row, read alone
        # nothing changes for 3 s: the page reads nothing (it polled the whole list every 1.5 s)
        quiet = len(listed)
        page.wait_for_timeout(3000)
        assert len(listed) == quiet, listed[quiet:]

    for sid in (made, RUNS):
        page.check(f"input.select-run[data-session='{sid}']")
    page.fill("#bulk-tag", "picked")
    page.click("button[data-bulk=tag]")
    expect(page.locator(".bulk-result")).to_have_text("tag: 2 runs")
    for sid in (made, RUNS):
        expect(page.locator(f"#sessions tr[data-session='{sid}'] .tag[data-tag=picked]")).to_be_visible()
    page.once("dialog", lambda dialog: dialog.accept())
    page.click("button[data-bulk=delete]")
    expect(page.locator(".bulk-result")).to_have_text("delete: 2 runs")
    expect(page.locator(f"#sessions tr[data-session='{made}']")).to_have_count(0)
    with server.client() as client:
        assert client.get(f"/api/sessions/{RUNS}").status_code == 404

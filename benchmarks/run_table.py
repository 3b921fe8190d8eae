"""The run table at scale (issue 29): 10 000 sessions in the database, the dashboard's Runs page in headless
Chromium. Measures the first paint (from navigation to the 100 rows of the first page on screen, a fresh
page each time), newest first and sorted by latest return (the server's sort over all 10 000), and one live
update: a run's name changed through the REST API until its row shows it (the lab's stream names the row,
the page reads it alone: ``data-update-ms`` is the page's own cost of that read and the row's change, the
end-to-end time includes the stream's half-second batching). Baseline in the same run: a page's fetch of
``/api/health`` (a route that reads nothing) timed inside the same browser. Also the page's main-thread
busy share while nothing changes for 5 s (the table polled its list every 1.5 s: 12% of a core at 500
rows). A real server on loopback.

    .venv/bin/python benchmarks/run_table.py [--sessions 10000] [--repeats 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from playwright.sync_api import Page, sync_playwright

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from benchmarks.api_scale import build
from tests.conftest import start_server, stop_server
from tests.frontend.browser_support import CHROMIUM, FLAGS, VIEWPORT


def first_paints(page: Page, url: str, repeats: int) -> list[float]:
    """Milliseconds from navigating to ``url`` until its 100th row is on the page, a fresh page each time."""
    rows = page.locator("#sessions tbody tr[data-session]")
    paints = []
    for _ in range(repeats):
        page.goto("about:blank")
        start = time.perf_counter()
        page.goto(url)
        rows.nth(99).wait_for(state="attached", timeout=30_000)
        paints.append(1000 * (time.perf_counter() - start))
    return paints


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--sessions", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "lab"
        data.mkdir()
        t0 = time.perf_counter()
        build(data / "erlab.db", args.sessions, 0, 0)
        built = time.perf_counter() - t0
        server = start_server(data)
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
                page = browser.new_context(viewport=VIEWPORT).new_page()
                page.goto(f"{server.url}/?token={server.token}")
                rows = page.locator("#sessions tbody tr[data-session]")
                paints = first_paints(page, f"{server.url}/#/sessions", args.repeats)
                sorted_paints = first_paints(page, f"{server.url}/#/sessions?sort=latest", args.repeats)
                page.goto(f"{server.url}/#/sessions")
                rows.nth(99).wait_for(state="attached", timeout=30_000)
                shown = [int(v) for v in rows.evaluate_all("rs => rs.map(r => r.dataset.session)")]
                table = page.locator("#sessions")
                updates: list[float] = []
                end_to_end: list[float] = []
                with server.client() as client:
                    for i in range(args.repeats * 3):
                        sid = shown[i % len(shown)]
                        start = time.perf_counter()
                        client.patch(f"/api/sessions/{sid}", json={"name": f"bench {i}"})
                        label = page.locator(f"#sessions tr[data-session='{sid}'] td.run-label")
                        label.filter(has_text=f"bench {i}").wait_for(timeout=10_000)
                        end_to_end.append(1000 * (time.perf_counter() - start))
                        updates.append(float(table.get_attribute("data-update-ms") or "nan"))
                # the page idle for 5 s (nothing changes): the main thread's busy time, through CDP
                cdp = page.context.new_cdp_session(page)
                cdp.send("Performance.enable")

                def busy() -> float:
                    metrics = cdp.send("Performance.getMetrics")["metrics"]
                    return float(next(m["value"] for m in metrics if m["name"] == "TaskDuration"))

                idle_start, wall_start = busy(), time.perf_counter()
                page.wait_for_timeout(5000)
                idle_cpu = (busy() - idle_start) / (time.perf_counter() - wall_start)
                health = page.evaluate(
                    """async (n) => { const ms = [];
                       for (let i = 0; i < n; i++) { const t = performance.now();
                         await (await fetch('/api/health')).json(); ms.push(performance.now() - t); }
                       return ms; }""",
                    args.repeats * 3,
                )
                total = page.locator("#sessions-page").inner_text()
                browser.close()
        finally:
            stop_server(server)
    result = {
        "sessions": args.sessions,
        "database_built_s": round(built, 1),
        "first_paint_ms_median": round(statistics.median(paints), 1),
        "first_paint_ms": [round(v, 1) for v in paints],
        "first_paint_sorted_by_latest_ms_median": round(statistics.median(sorted_paints), 1),
        "update_ms_median": round(statistics.median(updates), 1),
        "update_end_to_end_ms_median": round(statistics.median(end_to_end), 1),
        "updates_measured": len(updates),
        "idle_main_thread_share": round(idle_cpu, 4),
        "baseline_health_fetch_ms_median": round(statistics.median(health), 1),
        "update_over_baseline": round(statistics.median(updates) / statistics.median(health), 1),
        "page_says": total,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:34} {v}")


if __name__ == "__main__":
    main()

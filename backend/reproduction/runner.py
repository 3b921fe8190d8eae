"""Run a suite through the lab's REST API: create each experiment, watch it to the end with a progress
line, and collect what the report needs (aggregated and per-run curves, the reference, trial outcomes,
a policy map, a greedy trajectory)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from backend.reproduction.lab import LabClient, LabError
from backend.reproduction.suites import Suite

FINAL = ("finished", "stopped", "failed")


def _bar(done: int, total: int, width: int = 30) -> str:
    filled = int(width * done / max(total, 1))
    return "#" * filled + "-" * (width - filled)


def wait_for(
    client: LabClient,
    experiment_id: int,
    label: str,
    *,
    poll: float = 1.0,
    show: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Poll the experiment until every session has ended; a paused session (rig offline) is an error."""
    started = time.monotonic()
    while True:
        exp = client.get(f"/api/experiments/{experiment_id}")
        sessions = exp["sessions"]
        total = sum(s["progress"]["total_trajectories"] for s in sessions)
        done = sum(s["progress"]["trajectories"] for s in sessions)
        ended = sum(s["status"] in FINAL for s in sessions)
        running = sum(s["status"] == "running" for s in sessions)
        if show is not None:
            show(
                f"\r{label:<16} [{_bar(done, total)}] {done}/{total} traj  {ended}/{len(sessions)} runs done, "
                f"{running} running  {time.monotonic() - started:6.0f} s"
            )
        paused = [s for s in sessions if s["status"] == "paused"]
        if paused:
            raise LabError(f"session {paused[0]['id']} paused: {paused[0].get('error') or 'by someone'}")
        if ended == len(sessions):
            if show is not None:
                show("\n")
            return exp
        time.sleep(poll)


def _real_system_reference(plant: str) -> dict[str, Any]:
    """Near-optimal on the model (no friction, no noise) over the real-system X0: the line the real-time
    curves are drawn against; the emulated rig's friction and noise keep them somewhat below it."""
    import plants
    from learners.optimal import reference_return

    spec = plants.spec(plant)
    grid = 201
    ref = reference_return(spec, grid, X0=spec.x0_eval_real)
    return {
        "plant": plant,
        "mean_return": ref.mean_return,
        "grid": grid,
        "note": f"value iteration on the model, {grid}x{grid} grid, average over the real-system X0",
    }


def run_suite(
    client: LabClient,
    suite: Suite,
    *,
    runs: int,
    quick: bool,
    rigs: list[str] | None = None,
    seed: int = 0,
    show: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Every experiment of the suite, run to the end; the raw results the report is made from."""
    show = show if show is not None else (lambda text: print(text, end="", file=sys.stderr, flush=True))
    suite_started = time.monotonic()
    results: dict[str, Any] = {
        "suite": suite.name,
        "plant": suite.plant,
        "runs": runs,
        "quick": quick,
        "experiments": {},
        "reference": _real_system_reference(suite.plant)
        if suite.realtime
        else client.get(f"/api/plants/{suite.plant}/reference"),
    }
    for plan in suite.plans:
        trajectories = plan.quick_trajectories if quick else plan.trajectories
        body: dict[str, Any] = {
            "name": f"reproduce {suite.name}: {plan.label}" + (" (quick)" if quick else ""),
            "plant": suite.plant,
            "algorithms": list(plan.algorithms),
            "runs": runs,
            "params": plan.params,
            "trajectories": trajectories,
            "seed": seed,
        }
        if rigs:
            body["source"] = {"rig": rigs}
        started = time.monotonic()
        exp = client.post("/api/experiments", body)
        show(f"experiment {exp['id']} ({plan.label}): {len(exp['sessions'])} sessions on {client.base_url}\n")
        exp = wait_for(client, exp["id"], plan.label, show=show)
        curves = client.get(f"/api/experiments/{exp['id']}/curves", per_run="true")
        failed = [
            {"session": s["id"], "algorithm": s["algorithm"], "error": s["error"]}
            for s in exp["sessions"]
            if s["status"] != "finished"
        ]
        entry: dict[str, Any] = {
            "experiment": exp["id"],
            "algorithms": list(plan.algorithms),
            "trajectories": trajectories,
            "params": plan.params,
            "wall_seconds": time.monotonic() - started,
            "curves": curves["algorithms"],
            "failed": failed,
            "sessions": [
                {
                    k: s[k]
                    for k in ("id", "algorithm", "seed", "status", "source", "started_at", "finished_at")
                }
                for s in exp["sessions"]
            ],
        }
        if suite.plant == "goalkeeper" or rigs:
            entry["trials"] = {
                str(s["id"]): client.get(f"/api/sessions/{s['id']}/trajectories") for s in exp["sessions"]
            }
        first = next(
            (
                s
                for s in exp["sessions"]
                if s["algorithm"] == suite.rollout_algorithm and s["status"] == "finished"
            ),
            None,
        )
        if first is not None and suite.rollout_start is not None:
            entry["rollout"] = client.get(
                f"/api/sessions/{first['id']}/rollout",
                start=",".join(repr(v) for v in suite.rollout_start),
                seconds=suite.rollout_seconds,
            )
            entry["rollout"]["session"] = first["id"]
        if suite.plant == "goalkeeper":
            sid = exp["sessions"][0]["id"]
            entry["policy"] = client.get(f"/api/sessions/{sid}/policy", resolution=80)
            entry["policy"]["session"] = sid
            entry["samples"] = client.get(f"/api/sessions/{sid}/samples", limit=100_000)["samples"]["x"]
        results["experiments"][plan.label] = entry
    results["wall_seconds"] = time.monotonic() - suite_started
    return results

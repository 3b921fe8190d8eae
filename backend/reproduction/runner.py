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
from backend.services.session_status import FINAL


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
    """Near-optimal on the model (no friction, no noise) from exactly the real-system X0: the line the
    real-time curves are drawn against, as a scale — the rig's evaluation starts near X0, not at it, so a
    learned policy can end above it (see the report's note)."""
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
    existing: list[int] | None = None,
) -> dict[str, Any]:
    """Every experiment of the suite, run to the end; the raw results the report is made from.

    ``existing`` names lab experiments already run for the suite's plans, in order: they are collected
    (waited for, if still running) instead of created — to write a report again from stored runs."""
    if existing is not None and len(existing) != len(suite.plans):
        raise LabError(
            f"{suite.name} has {len(suite.plans)} experiments ({', '.join(p.label for p in suite.plans)}); "
            f"got {len(existing)} ids"
        )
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
    for index, plan in enumerate(suite.plans):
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
        if existing is None:
            exp = client.post("/api/experiments", body)
        else:
            exp = client.get(f"/api/experiments/{existing[index]}")
            if exp["plant"] != suite.plant or exp["algorithms"] != list(plan.algorithms):
                raise LabError(
                    f"experiment {exp['id']} is {exp['plant']} {exp['algorithms']}, not {plan.label}: "
                    f"{suite.plant} {list(plan.algorithms)}"
                )
            trajectories = int(exp["params"].get("trajectories") or trajectories)
            runs = exp["runs"]
            results["runs"] = runs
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
            "wall_seconds": _span(exp["sessions"]),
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
        if suite.plant == "goalkeeper" or suite.realtime:
            entry["trials"] = {
                str(s["id"]): client.get(f"/api/sessions/{s['id']}/trajectories") for s in exp["sessions"]
            }
        learned = [
            s
            for s in exp["sessions"]
            if s["algorithm"] == suite.rollout_algorithm and s["status"] == "finished"
        ]
        if learned and suite.rollout_start is not None:
            # the figure shows the first run's policy; the claim looks at every run's
            entry["rollouts"] = []
            for s in learned:
                rollout = client.get(
                    f"/api/sessions/{s['id']}/rollout",
                    start=",".join(repr(v) for v in suite.rollout_start),
                    seconds=suite.rollout_seconds,
                )
                entry["rollouts"].append({"session": s["id"], **rollout})
            entry["rollout"] = entry["rollouts"][0]
        if suite.plant == "goalkeeper":
            entry["evaluations"] = {
                str(s["id"]): client.get(f"/api/sessions/{s['id']}/evaluations") for s in exp["sessions"]
            }
            sid = exp["sessions"][0]["id"]
            entry["policy"] = client.get(f"/api/sessions/{sid}/policy", resolution=80)
            entry["policy"]["session"] = sid
            entry["samples"] = client.get(f"/api/sessions/{sid}/samples", limit=100_000)["samples"]["x"]
        results["experiments"][plan.label] = entry
    spans = [e["wall_seconds"] for e in results["experiments"].values()]
    results["wall_seconds"] = time.monotonic() - suite_started if existing is None else sum(spans)
    return results


def _span(sessions: list[dict[str, Any]]) -> float:
    """Wall time of an experiment: first session start to last session end."""
    starts = [s["started_at"] for s in sessions if s.get("started_at")]
    ends = [s["finished_at"] for s in sessions if s.get("finished_at")]
    return max(ends) - min(starts) if starts and ends else 0.0

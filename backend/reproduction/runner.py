"""Run a suite through the lab's REST API: create each experiment, watch it to the end with a progress
line, and collect what the report needs (aggregated and per-run curves, the reference, trial outcomes,
a policy map, a greedy trajectory)."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

from backend.reproduction.merge import append_runs
from backend.reproduction.suites import Plan, Suite
from backend.reproduction.summary import rollout_facts
from backend.services.session_status import FINAL
from erlab import Lab, LabError


def _bar(done: int, total: int, width: int = 30) -> str:
    filled = int(width * done / max(total, 1))
    return "#" * filled + "-" * (width - filled)


def wait_for(
    client: Lab,
    experiment_id: int,
    label: str,
    *,
    poll: float = 1.0,
    show: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Poll the experiment until every session has ended; a paused session (rig offline) is an error."""
    started = time.monotonic()
    while True:
        exp = client.experiment(experiment_id).data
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
    client: Lab,
    suite: Suite,
    *,
    runs: int,
    quick: bool,
    rigs: list[str] | None = None,
    seed: int = 0,
    show: Callable[[str], None] | None = None,
    existing: list[int] | None = None,
    only: list[str] | None = None,
    into: dict[str, Any] | None = None,
    append: bool = False,
) -> dict[str, Any]:
    """Every experiment of the suite, run to the end; the raw results the report is made from.

    ``existing`` names lab experiments already run for the suite's plans, in order: they are collected
    (waited for, if still running) instead of created — to write a report again from stored runs.
    ``only`` runs just the plans of those labels, added to (or replacing theirs in) the stored results
    ``into``: a variant added to a report without running the others again; with ``append``, their new
    runs join the stored ones instead (``merge.append_runs``)."""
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
        "reference": _real_system_reference(suite.plant) if suite.realtime else client.reference(suite.plant),
    }
    if only is not None:
        unknown = sorted(set(only) - {p.label for p in suite.plans})
        if unknown:
            raise LabError(f"{suite.name} has no experiment {', '.join(unknown)}")
        if into is not None:
            results = {**into, "experiments": dict(into["experiments"])}
    for index, plan in enumerate(suite.plans):
        if only is not None and plan.label not in only:
            continue
        stored = None if existing is None else existing[index]
        if plan.sweep is not None:
            results["experiments"][plan.label] = _run_sweep(client, suite, plan, quick, seed, stored, show)
            continue
        entry = _run_plan(
            client, suite, plan, runs=runs, quick=quick, rigs=rigs, seed=seed, stored=stored, show=show,
            results=results,
        )  # fmt: skip
        if append and into is not None and plan.label in into["experiments"]:
            entry = append_runs(into["experiments"][plan.label], entry)
        results["experiments"][plan.label] = entry
        if existing is not None:
            results["runs"] = results["experiments"][plan.label]["runs"]
    spans = [e["wall_seconds"] for e in results["experiments"].values()]
    elapsed = time.monotonic() - suite_started if existing is None else sum(spans)
    results["wall_seconds"] = elapsed + (
        into["wall_seconds"] if only is not None and into is not None else 0.0
    )
    return results


def seeds_taken(into: dict[str, Any], suite: Suite, only: list[str], *, runs: int, seed: int) -> list[str]:
    """What --append would run again: per plan, the stored seeds the new runs' seeds would repeat."""
    clashes = []
    for plan in suite.plans:
        if plan.label not in only or plan.label not in into["experiments"]:
            continue
        first = seed + FRESH_SEEDS if plan.best_of is not None else seed
        stored = {s["seed"] for s in into["experiments"][plan.label]["sessions"]}
        again = sorted(stored & set(range(first, first + runs)))
        if again:
            clashes.append(f"{plan.label}: seeds {again} ran already (stored: {min(stored)}–{max(stored)})")
    return clashes


FRESH_SEEDS = 1000
"""Offset of a ``best_of`` plan's seeds from the suite's (no sweep here runs 1 000 seeds)."""


def _span(sessions: list[dict[str, Any]]) -> float:
    """Wall time of an experiment: first session start to last session end."""
    starts = [s["started_at"] for s in sessions if s.get("started_at")]
    ends = [s["finished_at"] for s in sessions if s.get("finished_at")]
    return max(ends) - min(starts) if starts and ends else 0.0


def _params(plan: Plan, results: dict[str, Any]) -> dict[str, Any]:
    """The plan's settings; a ``best_of`` plan adds the best point of the sweep it names."""
    if plan.best_of is None:
        return dict(plan.params)
    sweep = results["experiments"][plan.best_of]["sweep"]
    best = sweep["points"][sweep["ranking"][0]]
    return {**plan.params, **best["params"]}


def _run_plan(
    client: Lab,
    suite: Suite,
    plan: Plan,
    *,
    runs: int,
    quick: bool,
    rigs: list[str] | None,
    seed: int,
    stored: int | None,
    show: Callable[[str], None],
    results: dict[str, Any],
) -> dict[str, Any]:
    plant = plan.plant or suite.plant
    trajectories = plan.quick_trajectories if quick else plan.trajectories
    params = _params(plan, results)
    body: dict[str, Any] = {
        "name": f"reproduce {suite.name}: {plan.label}" + (" (quick)" if quick else ""),
        "plant": plant,
        "algorithms": list(plan.algorithms),
        "runs": runs,
        "params": params,
        "trajectories": trajectories,
        # the best point of a sweep is re-measured on seeds the sweep never saw: on its own seeds its rank
        # is partly luck (the winner's curse), and the report gives the shrinkage
        "seed": seed + FRESH_SEEDS if plan.best_of is not None else seed,
    }
    if rigs:
        body["source"] = {"rig": rigs}
    if stored is None:
        exp = client.create_experiment(**body).data
    else:
        exp = client.experiment(stored).data
        if exp["plant"] != plant or exp["algorithms"] != list(plan.algorithms):
            raise LabError(
                f"experiment {exp['id']} is {exp['plant']} {exp['algorithms']}, not {plan.label}: "
                f"{plant} {list(plan.algorithms)}"
            )
        trajectories = int(exp["params"].get("trajectories") or trajectories)
        params = {k: v for k, v in exp["params"].items() if k not in ("trajectories", "seed")}
    show(f"experiment {exp['id']} ({plan.label}): {len(exp['sessions'])} sessions on {client.url}\n")
    exp = wait_for(client, exp["id"], plan.label, show=show)
    curves = client.experiment(exp["id"]).aggregates(per_run=True)
    failed = [
        {"session": s["id"], "algorithm": s["algorithm"], "error": s["error"]}
        for s in exp["sessions"]
        if s["status"] != "finished"
    ]
    entry: dict[str, Any] = {
        "experiment": exp["id"],
        "plant": plant,
        "runs": exp["runs"],
        "algorithms": list(plan.algorithms),
        "trajectories": trajectories,
        "params": params,
        "wall_seconds": _span(exp["sessions"]),
        "curves": curves["algorithms"],
        "failed": failed,
        "sessions": [
            {
                **{
                    k: s[k]
                    for k in ("id", "algorithm", "seed", "status", "source", "started_at", "finished_at")
                },
                "updates": s["progress"]["updates"],  # what a run's learning cost: updates, or Q-iterations
            }
            for s in exp["sessions"]
        ],
    }
    if plant == "goalkeeper" or suite.realtime:
        entry["trials"] = {
            str(s["id"]): client.session(s["id"]).trajectories().records for s in exp["sessions"]
        }
    learned = [
        s for s in exp["sessions"] if s["algorithm"] == suite.rollout_algorithm and s["status"] == "finished"
    ]
    if learned and suite.rollout_start is not None and plant == suite.plant:
        # the figure shows the first run's policy; the claim looks at every run's
        entry["rollouts"] = []
        for s in learned:
            rollout = client.session(s["id"]).rollout(
                list(suite.rollout_start), seconds=suite.rollout_seconds
            )
            entry["rollouts"].append({"session": s["id"], **rollout})
        entry["rollout"] = entry["rollouts"][0]
        if plan.neighbourhood and suite.neighbourhood:
            entry["neighbourhood"] = [
                {
                    "start": list(start),
                    **rollout_facts(
                        {
                            "session": s["id"],
                            **client.session(s["id"]).rollout(list(start), seconds=suite.rollout_seconds),
                        }
                    ),
                }
                for s in learned
                for start in suite.neighbourhood
            ]
    if plant == "goalkeeper":
        entry["evaluations"] = {str(s["id"]): client.session(s["id"]).evaluations() for s in exp["sessions"]}
        sid = exp["sessions"][0]["id"]
        entry["policy"] = client.session(sid).policy(resolution=80)
        entry["policy"]["session"] = sid
        entry["samples"] = client.session(sid).sample_page(limit=100_000)["samples"]["x"]
    if suite.keep_evaluations:
        entry["evaluations"] = {
            str(s["id"]): client.session(s["id"]).evaluations()
            for s in exp["sessions"]
            if s["status"] == "finished"
        }
    return entry


def _quick_space(space: dict[str, list[Any]]) -> dict[str, list[Any]]:
    """A --quick sweep's grid: two values of the first setting, the first value of the others."""
    return {name: values[: 2 if i == 0 else 1] for i, (name, values) in enumerate(space.items())}


def _run_sweep(
    client: Lab,
    suite: Suite,
    plan: Plan,
    quick: bool,
    seed: int,
    stored: int | None,
    show: Callable[[str], None],
) -> dict[str, Any]:
    """A sweep plan: created (or the stored sweep collected), each point's experiment waited for."""
    assert plan.sweep is not None
    if stored is None:
        body: dict[str, Any] = {
            "name": f"reproduce {suite.name}: {plan.label}" + (" (quick)" if quick else ""),
            "plant": plan.plant or suite.plant,
            "algorithm": plan.algorithms[0],
            "trajectories": plan.quick_trajectories if quick else plan.trajectories,
            "params": plan.params,
            "seed": seed,
            **plan.sweep,
            **({"runs": 1, "space": _quick_space(plan.sweep["space"])} if quick else {}),
        }
        sweep = client.create_sweep(**body).data
    else:
        sweep = client.sweep(stored).data
    show(f"sweep {sweep['id']} ({plan.label}): {len(sweep['points'])} points, {sweep['sessions']} sessions\n")
    started = time.monotonic()
    for point in sweep["points"]:
        wait_for(
            client,
            point["experiment"],
            f"{plan.label} {point['index'] + 1}/{len(sweep['points'])}",
            show=show,
        )
    final = client.sweep(sweep["id"]).data
    return {
        "sweep": final,
        "experiment": sweep["id"],
        "algorithms": list(plan.algorithms),
        "wall_seconds": time.monotonic() - started if stored is None else 0.0,
        "curves": {},
        "failed": [],
    }

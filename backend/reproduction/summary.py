"""What a suite's results keep in git: everything its report is computed from, without the bulk the lab
still has (every greedy rollout's states and actions, every evaluation's return from each X0 state).

A summary renders the same report as the raw results it came from (``erlab reproduce NAME --from FILE``);
the raw file (``<suite>-raw.json``, ignored by git) stays beside it for whoever wants the rest."""

from __future__ import annotations

from typing import Any

from backend.reproduction.metrics import settle_time

KEPT = ("experiment", "plant", "runs", "algorithms", "trajectories", "params", "wall_seconds", "curves")
"""An experiment's fields kept as they are (small: per-run curves at the evaluation points)."""


def rollout_facts(rollout: dict[str, Any]) -> dict[str, Any]:
    """A greedy rollout reduced to what the report asks of it: did it swing up and stay, what it did first,
    its return. Idempotent: a summary's rollout is returned as it is."""
    if "states" not in rollout:
        return rollout
    return {
        "session": rollout["session"],
        "l": rollout.get("l"),
        "return": rollout.get("return"),
        "first_action": rollout["actions"][0] if rollout.get("actions") else None,
        "settle_time": settle_time(rollout),
    }


def compute_series(evaluations: dict[str, list[dict[str, Any]]]) -> dict[str, list[list[float]]]:
    """Per run, [l, wall seconds, CPU seconds] of learning up to each evaluation (where the lab counted them)."""
    series = {
        sid: [[e["l"], e["compute"]["wall"], e["compute"]["cpu"]] for e in runs if e.get("compute")]
        for sid, runs in evaluations.items()
    }
    return {sid: points for sid, points in series.items() if points}


def summarise(results: dict[str, Any]) -> dict[str, Any]:
    """The results without their bulk: rollouts reduced to facts, evaluations to each run's last one."""
    experiments = {}
    for label, entry in results["experiments"].items():
        small = {k: entry[k] for k in KEPT if k in entry}
        small["failed"] = entry.get("failed", [])
        small["sessions"] = entry.get("sessions", [])
        if "sweep" in entry:
            small["sweep"] = entry["sweep"]
        if "rollouts" in entry:
            small["rollouts"] = [rollout_facts(r) for r in entry["rollouts"]]
        if "evaluations" in entry:
            small["evaluations"] = {sid: runs[-1:] for sid, runs in entry["evaluations"].items()}
        # a summary's own series stands (its evaluations are each run's last only: idempotent)
        compute = entry.get("compute") or compute_series(entry.get("evaluations", {}))
        if compute:
            small["compute"] = compute
        for key in ("trials", "policy", "neighbourhood"):
            if key in entry:
                small[key] = entry[key]
        experiments[label] = small
    return {**{k: v for k, v in results.items() if k != "experiments"}, "experiments": experiments}


def provenance(results: dict[str, Any], command: str) -> str:
    """The command that wrote the report, and the one that ran its runs when that was another."""
    ran = results.get("command") or command
    return f"`{command}`" if ran == command else f"`{command}` from the runs of `{ran}`"

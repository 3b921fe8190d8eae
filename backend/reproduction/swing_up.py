"""The swing-up from hanging, as the beyond report judges it: from the greedy rollouts the suite keeps, did
each run's policy swing up and stay (from [−π, 0], and from a neighbourhood of hanging starts), what it did
first, and its return from there in the final evaluation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import plants
from backend.reproduction.summary import rollout_facts


def swing_ups(entry: dict[str, Any]) -> tuple[int, int, int]:
    """(swung up and stayed, rollouts, rollouts whose greedy first action was to push) from [−π, 0]."""
    facts = [rollout_facts(r) for r in entry.get("rollouts") or []]
    up = sum(f["settle_time"] is not None for f in facts)
    pushed = sum(bool(f["first_action"]) and any(a != 0 for a in f["first_action"]) for f in facts)
    return up, len(facts), pushed


def pushed_iff_up(entry: dict[str, Any]) -> bool:
    facts = [rollout_facts(r) for r in entry.get("rollouts") or []]
    return all(
        (f["settle_time"] is not None) == any(a != 0 for a in f["first_action"] or [0.0]) for f in facts
    )


def hanging_return(entry: dict[str, Any], algorithm: str) -> tuple[float, int]:
    """The mean over ``algorithm``'s runs of the final evaluation's return from X0's state [−π, 0]."""
    x0 = plants.spec("pendulum").x0_eval
    index = int(np.flatnonzero((np.abs(x0[:, 0] + math.pi) < 1e-9) & (x0[:, 1] == 0.0))[0])
    mine = {str(s["id"]) for s in entry["sessions"] if s["algorithm"] == algorithm}
    finals = [
        run[-1]["returns"][index]
        for sid, run in (entry.get("evaluations") or {}).items()
        if run and sid in mine
    ]
    return (float(np.mean(finals)) if finals else math.nan), len(finals)


NEIGHBOURHOOD_TEXT = "25 hanging starts, the angle within ±0.2 rad of down and the velocity within ±1 rad/s"


def neighbourhood(entry: dict[str, Any]) -> tuple[np.ndarray, np.ndarray] | None:
    """Each run's fraction of the neighbourhood's hanging starts from which its policy swings up and stays
    up, with the runs' seeds; None when the suite did not roll out from a neighbourhood."""
    facts = entry.get("neighbourhood")
    if not facts:
        return None
    seed = {s["id"]: s["seed"] for s in entry["sessions"]}
    by_run: dict[int, list[bool]] = {}
    for f in facts:
        by_run.setdefault(seed[f["session"]], []).append(f["settle_time"] is not None)
    seeds = np.array(sorted(by_run))
    return np.array([np.mean(by_run[s]) for s in seeds]), seeds

"""More runs of a stored experiment join it as if one lab had run them all (``--append``): the stored FQI
experiment of beyond.json, split into two labs' halves and merged again, is the stored one."""

from __future__ import annotations

import copy
import json

import pytest

from backend.reproduction.merge import LAB_OFFSET, MergeError, append_runs
from tests.conftest import REPO

STORED = json.loads((REPO / "docs" / "reproduction" / "beyond.json").read_text())["experiments"]["fqi"]


def half(entry: dict, seeds: set[int], offset: int = 0) -> dict:
    """The runs of these seeds as a lab of their own would have stored them (its ids from ``offset``)."""
    out = copy.deepcopy(entry)
    keep = {s["id"] for s in entry["sessions"] if s["seed"] in seeds}
    out["sessions"] = [{**s, "id": s["id"] - offset} for s in out["sessions"] if s["id"] in keep]
    out["runs"] = len(out["sessions"])
    for curve in out["curves"].values():
        curve["per_run"] = [
            {**r, "session": r["session"] - offset} for r in curve["per_run"] if r["session"] in keep
        ]
    out["evaluations"] = {str(int(k) - offset): v for k, v in entry["evaluations"].items() if int(k) in keep}
    return out


def test_two_halves_merged_are_the_whole() -> None:
    seeds = sorted(s["seed"] for s in STORED["sessions"])
    first, second = set(seeds[:4]), set(seeds[4:])
    offset = min(s["id"] for s in STORED["sessions"] if s["seed"] in second) - 1
    merged = append_runs(half(STORED, first), half(STORED, second, offset))
    whole = STORED["curves"]["fqi-trees"]
    curve = merged["curves"]["fqi-trees"]
    assert merged["runs"] == len(seeds) and curve["runs"] == whole["runs"]
    assert curve["mean"] == pytest.approx(whole["mean"]) and curve["ci_low"] == pytest.approx(whole["ci_low"])
    ids = [s["id"] for s in merged["sessions"]]
    assert len(set(ids)) == len(ids) and max(ids) > LAB_OFFSET  # the second lab's ids kept apart
    assert {r["session"] for r in curve["per_run"]} == set(ids)
    # (the stored file kept the evaluations of its first lab only: its second was merged by hand)
    assert {int(k) for k in merged["evaluations"]} == {int(k) for k in STORED["evaluations"]}
    again = append_runs(merged, half(STORED, {99}, 0) | {"sessions": [{**merged["sessions"][0], "seed": 99}]})
    third = again["sessions"][len(merged["sessions"]) :]
    assert min(s["id"] for s in third) > max(ids)  # a third lab: past both


def test_runs_on_seeds_already_run_or_of_another_experiment_do_not_join() -> None:
    with pytest.raises(MergeError, match="ran already"):
        append_runs(STORED, STORED)
    other = {**half(STORED, {0}), "params": {"trees": 10}}
    with pytest.raises(MergeError, match="not the same experiment"):
        append_runs(half(STORED, {1}), other)

"""The statistics the reports judge variants by (issue 28): "stays within" instead of a first crossing, with a
bootstrap interval over runs; paired tests on shared seeds, identical runs recognised as such; a summary of
the results that renders the same report; and rewriting a report from stored results, refusing bad files."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from backend.reproduction.comparison import Row, compare, sentence
from backend.reproduction.stats import Runs, fisher, paired, stay_time, stays_within
from backend.reproduction.summary import rollout_facts, summarise

REPO = Path(__file__).resolve().parents[2]
TIMES = np.arange(0.0, 301.0, 15.0)
REF = -1000.0


def _runs(returns: np.ndarray, seeds: list[int] | None = None) -> Runs:
    return Runs(times=TIMES, seeds=np.array(seeds or list(range(len(returns)))), returns=returns)


def _learning(seed: int, speed: float, end: float) -> np.ndarray:
    noise = np.random.default_rng(seed).normal(0.0, 5.0, TIMES.size)
    return end - 1500.0 * np.exp(-TIMES / speed) + noise


def test_a_curve_that_crosses_and_falls_out_again_does_not_count_as_within() -> None:
    mean = np.full(TIMES.size, -1200.0)
    mean[4] = -1010.0  # within 5% at 60 s only
    mean[-4:] = -1020.0  # and from 255 s to the end
    assert stays_within(TIMES, mean, REF, 0.05) == 255.0
    mean[-1] = -1100.0
    assert stays_within(TIMES, mean, REF, 0.05) == math.inf  # out at the end: never


def test_the_stay_time_interval_covers_its_point_and_widens_with_spread() -> None:
    tight = _runs(np.array([_learning(s, 40.0, -1020.0) for s in range(20)]))
    spread = _runs(np.array([_learning(s, 40.0 + 10.0 * (s % 4), -1020.0) for s in range(20)]))
    a, b = stay_time(tight, REF, 0.05), stay_time(spread, REF, 0.05)
    assert a.low <= a.value <= a.high and b.low <= b.value <= b.high
    assert (b.high - b.low) > (a.high - a.low) == 0.0  # the noise alone does not move it, the speeds do
    assert stay_time(tight, REF, 0.05) == a  # a fixed generator: the report regenerates to the same digits


def test_paired_tests_find_a_faster_learner_on_shared_seeds_and_recognise_identical_runs() -> None:
    base = _runs(np.array([_learning(s, 40.0, -1030.0) for s in range(12)]))
    learned = np.array([_learning(s + 50, 15.0, -1030.0) for s in range(12)])  # its own noise
    learned[:, -1] = base.returns[:, -1] + np.tile([3.0, -3.0], 6)  # the same end, up to ±3
    faster = _runs(learned)
    early = paired(faster, base, "return at 15 s")
    assert early.pairs == 12 and early.difference > 0 and early.resolved and early.low > 0
    assert not paired(faster, base, "final return").resolved
    same = paired(base, base, "final return")
    assert same.identical and same.p == 1.0 and same.verdict("a", "b") == "identical runs"
    comparison = compare(Row("faster", faster, 1.0, REF), Row("base", base, 1.0, REF))
    assert comparison.early() == "faster" and comparison.end() == "no difference resolved"
    assert "higher return at 15 s" in sentence(comparison) and "p" in sentence(comparison)


def test_without_shared_seeds_the_test_is_unpaired_and_a_single_run_tests_nothing() -> None:
    base = _runs(np.array([_learning(s, 60.0, -1030.0) for s in range(10)]))
    fresh = _runs(np.array([_learning(s, 60.0, -1060.0) for s in range(100, 110)]), list(range(100, 110)))
    welch = paired(fresh, base, "final return")
    assert welch.pairs == 0 and welch.difference < 0 and welch.resolved
    alone = paired(_runs(base.returns[:1]), _runs(fresh.returns[:1], [100]), "final return")
    assert math.isnan(alone.p) and not alone.resolved


def test_fisher_exact_is_two_sided() -> None:
    assert fisher(7, 20, 2, 20) == pytest.approx(
        0.1273, abs=1e-3
    )  # the circular-features counts: not resolved
    assert fisher(10, 10, 0, 10) < 1e-4


def _rollout(session: int, first: float, up: bool) -> dict[str, Any]:
    angle = 0.0 if up else -math.pi
    t = [0.005 * i for i in range(800)]
    return {
        "session": session,
        "l": 200,
        "t": t,
        "states": [[-math.pi, 0.0]] + [[angle, 0.0]] * 799,
        "actions": [[first]] * 800,
        "rewards": [-1.0] * 800,
        "return": -800.0,
    }


def test_the_summary_keeps_what_the_report_reads_and_is_idempotent() -> None:
    evaluation = {"l": 0, "interaction_time": 0.0, "return": -2.0, "returns": [-1.0, -3.0], "horizon": 10}
    results = {
        "suite": "beyond",
        "experiments": {
            "uniform": {
                "experiment": 1,
                "curves": {"er-q-samples": {"time": [0.0]}},
                "sessions": [{"id": 1, "algorithm": "er-q-samples"}],
                "rollouts": [_rollout(1, 3.0, True), _rollout(2, 0.0, False)],
                "rollout": _rollout(1, 3.0, True),
                "evaluations": {"1": [evaluation, {**evaluation, "l": 10}]},
            }
        },
    }
    small = summarise(results)
    entry = small["experiments"]["uniform"]
    assert "rollout" not in entry and entry["evaluations"] == {"1": [{**evaluation, "l": 10}]}
    assert [f["first_action"] for f in entry["rollouts"]] == [[3.0], [0.0]]
    assert entry["rollouts"][0]["settle_time"] is not None and entry["rollouts"][1]["settle_time"] is None
    assert summarise(small) == small and rollout_facts(entry["rollouts"][0]) == entry["rollouts"][0]
    assert len(json.dumps(small)) < len(json.dumps(results)) / 4


def _reproduce(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "backend.cli", "reproduce", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_a_report_is_rewritten_from_stored_results_against_the_fine_reference(tmp_path: Path) -> None:
    done = _reproduce("pendulum", "--from", "docs/reproduction/pendulum.json", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    report = (tmp_path / "pendulum.md").read_text()
    stored = json.loads((tmp_path / "pendulum.json").read_text())
    assert stored["reference"]["grid"] == 3201 and stored["reference"]["residual"] < 1.0
    assert "from the runs of `erlab reproduce pendulum" in report  # the command that ran them is kept
    assert "3201² grid" in report and "stays within 5%" in report


def test_rewriting_refuses_a_missing_or_foreign_file(tmp_path: Path) -> None:
    (tmp_path / "garbage.json").write_text("{not json")
    for args, message in (
        (["beyond", "--from", str(tmp_path / "absent.json")], "No such file"),
        (["beyond", "--from", str(tmp_path / "garbage.json")], "--from"),
        (["goalkeeper", "--from", "docs/reproduction/pendulum.json"], "not the stored results of goalkeeper"),
    ):
        done = _reproduce(*args, "--out", str(tmp_path))
        assert done.returncode == 2 and message in done.stderr, done.stderr
    assert not (tmp_path / "goalkeeper.md").exists()

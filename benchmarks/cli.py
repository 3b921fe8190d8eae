"""The command line's start-up: ``erlab --help``, ``erlab plants`` and ``erlab run``'s fixed cost (the
process's wall time less the learning time it reports), each beside ``python -c pass`` with the same
interpreter in the same run. Medians of ``--repeat`` runs.

    .venv/bin/python benchmarks/cli.py [--repeat 7] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ERLAB = [sys.executable, "-m", "backend.cli"]


def wall(cmd: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, check=True).stdout
    return time.perf_counter() - t0, out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    runs: dict[str, list[float]] = {
        "python -c pass": [],
        "erlab --help": [],
        "erlab plants": [],
        "erlab run (fixed)": [],
    }
    run_cmd = [
        *ERLAB,
        "run",
        "--plant",
        "pendulum",
        "--algorithm",
        "er-q-samples",
        "--trajectories",
        "1",
        "--json",
    ]
    wall(run_cmd)  # the first run may compile kernels into the cache: not start-up
    for _ in range(args.repeat):
        runs["python -c pass"].append(wall([sys.executable, "-c", "pass"])[0])
        runs["erlab --help"].append(wall([*ERLAB, "--help"])[0])
        runs["erlab plants"].append(wall([*ERLAB, "plants"])[0])
        seconds, out = wall(run_cmd)
        runs["erlab run (fixed)"].append(seconds - float(json.loads(out)["wall_seconds"]))
    medians = {k: round(statistics.median(v), 3) for k, v in runs.items()}
    base = medians["python -c pass"]
    result = {"median_s": medians, "over_python_s": {k: round(v - base, 3) for k, v in medians.items()}}
    print(json.dumps(result, indent=None if args.json else 1))


if __name__ == "__main__":
    main()

"""The paper's simulated pendulum result (IV-A2, Fig. 4) over several seeds, against the near-optimal reference.

    .venv/bin/python benchmarks/paper_pendulum.py --seeds 10 --algorithms er-q-samples er-q-trajectories

Prints, per algorithm, the mean return at 60 s and 300 s of interaction and its distance to the reference
(computed on a 401×401 value-iteration grid), plus wall time per run. Runs spread over all cores.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def one_run(args: tuple[str, int, int]) -> dict[str, object]:
    from learners import LearningSession, resolve, simulated

    algorithm, seed, trajectories = args
    cfg = resolve(algorithm, "pendulum", {"trajectories": trajectories})
    session = LearningSession(simulated("pendulum"), algorithm, cfg, seed=seed)
    t0 = time.perf_counter()
    curve = session.run()
    return {"algorithm": algorithm, "seed": seed, "curve": curve, "wall": time.perf_counter() - t0}


def main() -> None:
    import plants
    from learners.optimal import reference_return

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--trajectories", type=int, default=200)
    parser.add_argument(
        "--algorithms",
        nargs="+",
        default=["er-q-samples", "er-q-trajectories", "er-sarsa-samples", "er-sarsa-trajectories"],
    )
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    ref = reference_return(plants.spec("pendulum"), 401).mean_return
    jobs = [(a, s, args.trajectories) for a in args.algorithms for s in range(args.seeds)]
    with ProcessPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
        results = list(pool.map(one_run, jobs))
    summary = {"reference": ref, "algorithms": {}}
    for a in args.algorithms:
        runs = [r for r in results if r["algorithm"] == a]

        def at(t: float, runs: list[dict[str, object]] = runs) -> float:
            vals = [next(p["return"] for p in r["curve"] if p["interaction_time"] >= t - 1e-9) for r in runs]  # type: ignore[union-attr]
            return float(np.mean(vals))

        r60, r300 = at(60.0), at(300.0)
        walls = [r["wall"] for r in runs]
        summary["algorithms"][a] = {  # type: ignore[index]
            "return_60s": r60,
            "gap_60s": (r60 - ref) / abs(ref),
            "return_300s": r300,
            "gap_300s": (r300 - ref) / abs(ref),
            "median_wall_s": float(np.median(walls)),
            "runs": len(runs),
        }
    if args.json:
        print(json.dumps(summary))
        return
    print(f"near-optimal reference (401x401 value iteration): {ref:.1f}")
    for a, s in summary["algorithms"].items():  # type: ignore[union-attr]
        print(
            f"{a:24s} 60 s: {s['return_60s']:8.1f} ({100 * s['gap_60s']:+.1f}%)   300 s: {s['return_300s']:8.1f} "
            f"({100 * s['gap_300s']:+.1f}%)   wall/run {s['median_wall_s']:.1f} s  ({s['runs']} seeds)"
        )


if __name__ == "__main__":
    main()

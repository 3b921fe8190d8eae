"""``erlab run``: one learning run on a simulated plant, with a progress bar or one JSON object."""

from __future__ import annotations

import argparse
import json
import sys
import time

from backend.cli._common import SubParsers, UsageError, known_plant


def register(sub: SubParsers) -> None:
    p = sub.add_parser("run", help="run one learning session on a simulated plant", description=__doc__)
    p.add_argument("--plant", required=True, help="a registered plant (see `erlab plants`)")
    p.add_argument("--algorithm", required=True, help="e.g. er-q-samples (see `erlab run --list`)")
    p.add_argument("--trajectories", type=int, help="number of trajectories (default: the paper's)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="override a hyperparameter"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object at the end instead of progress")
    p.set_defaults(handler=run)


def _overrides(pairs: list[str]) -> dict[str, str]:
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name:
            raise UsageError(f"--set expects NAME=VALUE, got {pair!r}")
        out[name.strip()] = value.strip()
    return out


def run(args: argparse.Namespace) -> int:
    from learners import Evaluated, Event, LearningSession, StageDone, resolve, simulated

    overrides: dict[str, object] = dict(_overrides(args.set))
    if args.trajectories is not None:
        overrides["trajectories"] = args.trajectories
    known_plant(args.plant)
    try:
        cfg = resolve(args.algorithm, args.plant, overrides)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    session = LearningSession(simulated(args.plant), args.algorithm, cfg, seed=args.seed)
    started = time.perf_counter()
    last_return = float("nan")
    last_updates = 0
    last_time = started

    def show(event: Event) -> None:
        nonlocal last_return, last_updates, last_time
        if isinstance(event, Evaluated):
            last_return = event.mean_return
        if args.json or not isinstance(event, StageDone):
            return
        now = time.perf_counter()
        rate = (session.updates - last_updates) / max(now - last_time, 1e-9)
        last_updates, last_time = session.updates, now
        done = session.l / cfg.trajectories
        bar = "#" * int(30 * done) + "-" * (30 - int(30 * done))
        print(
            f"\r[{bar}] {session.l}/{cfg.trajectories} traj  {session.interaction_time:7.1f} s  "
            f"return {last_return:9.2f}  {rate / 1e6:6.2f} M upd/s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    curve = session.run(show)
    wall = time.perf_counter() - started
    if args.json:
        print(
            json.dumps(
                {
                    "plant": args.plant,
                    "algorithm": args.algorithm,
                    "seed": args.seed,
                    "curve": curve,
                    "final_return": curve[-1]["return"],
                    "updates": session.updates,
                    "samples": session.memory.size,
                    "wall_seconds": wall,
                    "learning_seconds": session.wall_learning,
                }
            )
        )
    else:
        print(file=sys.stderr)
        print(
            f"final return {curve[-1]['return']:.2f} after {session.interaction_time:.1f} s of interaction; "
            f"{session.updates} updates in {wall:.1f} s wall"
        )
    return 0

"""``erlab run``: one learning run on a simulated plant, with a progress bar or one JSON object."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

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
    p.add_argument(
        "--record",
        action="store_true",
        help="store the run as a session of the lab's database (every sample, evaluation and snapshot): the "
        "dashboard of a lab on that data dir shows it, running or later",
    )
    p.add_argument(
        "--data-dir",
        type=Path,
        help="with --record: the lab's data directory (ERLAB_DATA_DIR, default ./var)",
    )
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
    from learners import Evaluated, Event, LearningSession, StageDone, TrajectoryCollected, resolve, simulated

    overrides: dict[str, object] = dict(_overrides(args.set))
    if args.trajectories is not None:
        overrides["trajectories"] = args.trajectories
    known_plant(args.plant)
    try:
        cfg = resolve(args.algorithm, args.plant, overrides)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    started = time.perf_counter()
    last_return = float("nan")
    last_updates = 0
    last_time = started
    interaction = 0.0

    def show(event: Event) -> None:
        nonlocal last_return, last_updates, last_time, interaction
        if isinstance(event, Evaluated):
            last_return = event.mean_return
        if isinstance(event, TrajectoryCollected):
            interaction = event.interaction_time
        if args.json or not isinstance(event, StageDone):
            return
        now = time.perf_counter()
        rate = (event.total_updates - last_updates) / max(now - last_time, 1e-9)
        last_updates, last_time = event.total_updates, now
        done = event.l / cfg.trajectories
        bar = "#" * int(30 * done) + "-" * (30 - int(30 * done))
        print(
            f"\r[{bar}] {event.l}/{cfg.trajectories} traj  {interaction:7.1f} s  "
            f"return {last_return:9.2f}  {rate / 1e6:6.2f} M upd/s",
            end="",
            file=sys.stderr,
            flush=True,
        )

    if args.record:
        session, recorded = _recorded(args, dict(overrides), show)
    else:
        session, recorded = LearningSession(simulated(args.plant), args.algorithm, cfg, seed=args.seed), None
        session.run(show)
    curve = session.curve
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
                    **({"session": recorded} if recorded is not None else {}),
                }
            )
        )
    else:
        print(file=sys.stderr)
        print(
            f"final return {curve[-1]['return']:.2f} after {session.interaction_time:.1f} s of interaction; "
            f"{session.updates} updates in {wall:.1f} s wall"
        )
        if recorded is not None:
            print(f"recorded as session {recorded} (the dashboard's #/session/{recorded})")
    return 0


def _recorded(args: argparse.Namespace, overrides: dict[str, object], show: Any) -> tuple[Any, int]:
    """The run stored as a session of the lab's database as it goes (every trajectory, evaluation and
    snapshot, as a worker stores them): (the session run, its id)."""
    from backend.config import Settings
    from backend.recording import new_session, run_recorded
    from storage import Repository, StorageError

    if args.data_dir is not None:
        os.environ["ERLAB_DATA_DIR"] = str(args.data_dir)
    db = Settings().db_path
    try:
        with Repository(db) as repo:
            sid = new_session(
                repo, plant=args.plant, algorithm=args.algorithm, overrides=overrides, seed=args.seed
            )
            session = run_recorded(repo, sid, on_event=show)
    except StorageError as exc:
        raise UsageError(str(exc)) from None
    return session, sid

"""``erlab reproduce``: run one of the paper's experiments through the lab and write its report."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from backend.cli._common import (
    SUITE_NAMES,
    SubParsers,
    UsageError,
    add_executor_arguments,
    executor_overrides,
)


def register(sub: SubParsers) -> None:
    p = sub.add_parser(
        "reproduce",
        help="reproduce a result of the paper and write docs/reproduction/<name>.md",
        description=__doc__
        + " Without --url the lab is started in this process (visible in the dashboard at its address "
        "while it runs); the experiments are stored in its SQLite file like any other.",
    )
    p.add_argument("name", choices=SUITE_NAMES, help="which part of the paper's Section IV")
    p.add_argument("--runs", type=int, help="runs per algorithm (default: the paper's 20)")
    p.add_argument(
        "--quick", action="store_true", help="a reduced version (few runs, short) in a few minutes"
    )
    p.add_argument("--out", type=Path, default=Path("docs/reproduction"), help="report folder")
    p.add_argument("--url", help="use the lab already running at this URL instead of starting one")
    p.add_argument("--token", default=os.environ.get("ERLAB_TOKEN"), help="its API token (ERLAB_TOKEN)")
    p.add_argument("--port", type=int, help="port of the lab started here (ERLAB_PORT, default 8000)")
    p.add_argument("--data-dir", type=Path, help="data directory of the lab started here (ERLAB_DATA_DIR)")
    p.add_argument("--rigs", type=int, default=1, help="emulated rigs for realtime-pendulum (default 1)")
    p.add_argument("--seed", type=int, default=0, help="seed of the first run")
    add_executor_arguments(p)
    p.add_argument(
        "--experiments",
        type=int,
        nargs="+",
        metavar="ID",
        help="collect these stored experiments (one per part of the suite, in order) instead of running new ones",
    )
    p.add_argument(
        "--from",
        dest="from_file",
        type=Path,
        metavar="FILE",
        help="rewrite the report from these stored results (a report's JSON) instead of running: no lab, "
        "judged against the near-optimal reference the lab ships now",
    )
    p.add_argument(
        "--only",
        nargs="+",
        metavar="LABEL",
        help="run only these experiments of the suite (its plan labels); with --from, added to (or replacing "
        "theirs in) those stored results",
    )
    p.add_argument(
        "--append",
        action="store_true",
        help="with --from and --only: the new runs join those experiments' stored runs (more seeds: give "
        "--seed past the stored ones) instead of replacing them",
    )
    p.set_defaults(handler=run)


def missing_baselines(chosen: Any, only: list[str] | None) -> list[str]:
    """The suite's experiments (those asked for) that need the deep-RL baselines where they are not installed:
    refused before a lab starts, not hours into a run."""
    from learners import ALGORITHMS

    def missing(name: str) -> bool:
        return name in ALGORITHMS and not ALGORITHMS[name].available()

    return [
        p.label for p in chosen.plans if (only is None or p.label in only) and any(map(missing, p.algorithms))
    ]


def _stored(args: argparse.Namespace, name: str) -> dict[str, Any]:
    """The stored results named by --from, checked to be the suite's."""
    try:
        results = json.loads(args.from_file.read_text())
    except (OSError, ValueError) as exc:
        raise UsageError(f"--from {args.from_file}: {exc}") from None
    if not isinstance(results, dict) or results.get("suite") != name or "experiments" not in results:
        raise UsageError(f"--from {args.from_file}: not the stored results of {name}")
    return results


def rewrite(args: argparse.Namespace) -> int:
    """The report again from stored results, against today's reference (the raw runs are not repeated)."""
    from backend.reproduction import suite, write
    from backend.services.reference import shipped

    chosen = suite(args.name)
    results = _stored(args, chosen.name)
    fine = shipped(chosen.plant)
    if fine is not None and not chosen.realtime:  # the real-time suite's reference is from the real X0
        results["reference"] = fine
    command = f"erlab reproduce {chosen.name} --from {args.from_file}"
    path = write(chosen, results, out_dir=args.out, command=command)
    print(f"report: {path}")
    return 0


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from backend.config import Settings
    from backend.reproduction import (
        RIG_REALISM,
        LabError,
        embedded_lab,
        emulated_rigs,
        rig_ids,
        run_suite,
        seeds_taken,
        suite,
        write,
    )
    from backend.zenoh_auth import add_rig, rig_credentials_path
    from erlab import Lab

    if args.from_file is not None and args.only is None:
        return rewrite(args)
    chosen = suite(args.name)
    if args.only is not None:
        unknown = sorted(set(args.only) - {p.label for p in chosen.plans})
        if unknown:
            raise UsageError(
                f"--only: {chosen.name} has no experiment {', '.join(unknown)}; "
                f"its experiments: {', '.join(p.label for p in chosen.plans)}"
            )
        if args.experiments is not None:
            raise UsageError("--only runs new experiments: leave out --experiments")
    if args.append and (args.only is None or args.from_file is None):
        raise UsageError("--append adds runs to stored experiments: give --from FILE and --only LABEL")
    needs = missing_baselines(chosen, args.only)
    if needs:
        raise UsageError(
            f"{', '.join(needs)} run stable-baselines3, an optional install: `make baselines` adds it "
            f"(`make beyond` adds it and runs this suite), or leave them out with --only"
        )
    runs = args.runs if args.runs is not None else (chosen.quick_runs if args.quick else chosen.default_runs)
    if not 1 <= runs <= 100:
        raise UsageError(f"--runs: between 1 and 100, got {runs}")
    if not 1 <= args.rigs <= 8:
        raise UsageError(f"--rigs: between 1 and 8, got {args.rigs}")
    if args.append:
        clashes = seeds_taken(_stored(args, chosen.name), chosen, args.only, runs=runs, seed=args.seed)
        if clashes:
            raise UsageError("--append: " + "; ".join(clashes) + " — give --seed past them")
    overrides: dict[str, object] = {
        k: v for k, v in {"port": args.port, "data_dir": args.data_dir}.items() if v is not None
    }
    overrides.update(executor_overrides(args))
    if chosen.realtime:
        # real-time sessions wait on the rig's clock, not on a core: one worker per rig
        overrides["workers"] = max(os.cpu_count() or 1, args.rigs)
    try:
        settings = Settings(**overrides)  # type: ignore[arg-type]
    except ValidationError as exc:
        raise UsageError(str(exc).replace("\n", " ")) from None
    if chosen.realtime and args.url is not None:
        raise UsageError("realtime-pendulum starts its own lab and rigs: leave out --url")
    command = (
        "erlab reproduce " + " ".join(shlex.quote(a) for a in sys.argv[2:])
        if sys.argv[1:2] == ["reproduce"]
        else f"erlab reproduce {args.name}"
    )
    logins: dict[str, Path] = {}
    if chosen.realtime and args.url is None and settings.zenoh_auth:
        # admitted before the lab starts: its router reads its users when it opens
        for rig_id in rig_ids(args.rigs, chosen.plant):
            add_rig(settings.data_dir, rig_id)
            logins[rig_id] = rig_credentials_path(settings.data_dir, rig_id)
    with contextlib.ExitStack() as stack:
        if args.url is not None:
            client = stack.enter_context(Lab(args.url, args.token))
        else:
            try:
                client = stack.enter_context(embedded_lab(settings))
            except LabError as exc:
                raise UsageError(f"{exc}; pass --port, or --url of a running lab") from None
            print(f"ER Lab at {client.url}/?token={client.token}", file=sys.stderr, flush=True)
        rigs = None
        if chosen.realtime and args.experiments is None:
            if not settings.zenoh_enabled or not settings.zenoh_listen:
                raise UsageError(
                    "realtime-pendulum needs the lab's Zenoh peer (ERLAB_ZENOH_ENABLED, ERLAB_ZENOH_LISTEN)"
                )
            rigs = stack.enter_context(
                emulated_rigs(
                    rig_ids(args.rigs, chosen.plant),
                    chosen.plant,
                    settings.zenoh_listen[0],
                    RIG_REALISM,
                    client,
                    logins,
                )
            )
        try:
            results = run_suite(
                client,
                chosen,
                runs=runs,
                quick=args.quick,
                rigs=rigs,
                seed=args.seed,
                existing=args.experiments,
                only=args.only,
                into=None if args.from_file is None else _stored(args, chosen.name),
                append=args.append,
            )
        except LabError as exc:
            raise UsageError(str(exc)) from None
        if args.only is not None and args.from_file is not None:  # whose runs the report now holds
            results["command"] = f"{results.get('command') or args.from_file} + {command}"
        path = write(chosen, results, out_dir=args.out, command=command)
    print(f"report: {path} ({results['wall_seconds'] / 60:.1f} min)")
    return 0

"""``erlab sweep``: a grid or random search over one algorithm's hyperparameters, run through a lab (one
started here, or one at --url) and printed as a ranking with 95% CIs."""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path
from typing import Any

from backend.cli._common import (
    SubParsers,
    UsageError,
    add_executor_arguments,
    executor_overrides,
)


def register(sub: SubParsers) -> None:
    p = sub.add_parser(
        "sweep",
        help="search hyperparameters: each point an experiment of --runs runs, ranked by a metric",
        description=__doc__,
        epilog="example: erlab sweep --plant pendulum --algorithm er-sarsa-samples "
        "--grid alpha=0.05,0.1,0.2 --grid N=10,20 --runs 3",
    )
    p.add_argument("--plant", required=True, help="a registered plant (see `erlab plants`)")
    p.add_argument("--algorithm", required=True, help="e.g. er-q-samples (see `erlab run --list`)")
    p.add_argument(
        "--grid", action="append", default=[], metavar="NAME=V1,V2,…", help="values of one swept setting"
    )
    p.add_argument(
        "--range",
        action="append",
        default=[],
        metavar="NAME=LOW:HIGH[:log][:int]",
        help="a random search's range for one setting",
    )
    p.add_argument("--samples", type=int, default=10, help="points of a random search (default 10)")
    p.add_argument("--runs", type=int, default=5, help="runs per point (default 5)")
    p.add_argument("--trajectories", type=int, help="trajectories per run (default: the paper's)")
    p.add_argument(
        "--set", action="append", default=[], metavar="NAME=VALUE", help="a setting every point shares"
    )
    p.add_argument("--metric", choices=("final", "auc", "time_to_5"), default="final")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--name", help="the sweep's name (default: from the swept settings)")
    p.add_argument("--json", action="store_true", help="print the sweep as JSON instead of a table")
    p.add_argument("--url", help="use the lab running at this URL instead of starting one")
    p.add_argument("--token", default=os.environ.get("ERLAB_TOKEN"), help="its API token (ERLAB_TOKEN)")
    p.add_argument("--port", type=int, help="port of the lab started here (default 8000)")
    p.add_argument("--data-dir", type=Path, help="data directory of the lab started here")
    add_executor_arguments(p)
    p.set_defaults(handler=run)


def _value(text: str) -> Any:
    """A number where it reads as one (JSON rules: 10 is an int, 0.1 a float), else true/false, else text."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _pair(text: str, flag: str) -> tuple[str, str]:
    name, sep, rest = text.partition("=")
    if not sep or not name or not rest:
        raise UsageError(f"{flag} {text!r}: expected NAME=…")
    return name.strip(), rest


def _space(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    if args.grid and args.range:
        raise UsageError("--grid and --range: a sweep is a grid or a random search, not both")
    if not args.grid and not args.range:
        raise UsageError("name the settings to sweep with --grid NAME=V1,V2 or --range NAME=LOW:HIGH")
    space: dict[str, Any] = {}
    for text in args.grid:
        name, values = _pair(text, "--grid")
        space[name] = [_value(v) for v in values.split(",") if v]
    for text in args.range:
        name, spec = _pair(text, "--range")
        parts = spec.split(":")
        if len(parts) < 2 or set(parts[2:]) - {"log", "int"}:
            raise UsageError(f"--range {text!r}: expected NAME=LOW:HIGH[:log][:int]")
        low, high = _value(parts[0]), _value(parts[1])
        space[name] = {"low": low, "high": high, "log": "log" in parts[2:], "integer": "int" in parts[2:]}
    return ("grid" if args.grid else "random"), space


def _table(sweep: dict[str, Any]) -> str:
    metric = sweep["metric"]
    lines = [
        f"sweep {sweep['id']}: {sweep['algorithm']} on {sweep['plant']}, ranked by {metric}"
        + (f" (near-optimal {sweep['reference']:.1f})" if sweep.get("reference") is not None else ""),
        f"{'rank':>4}  {'value':>10}  {'95% CI':>23}  {'runs':>4}  settings",
    ]
    for rank, index in enumerate(sweep["ranking"], 1):
        point = sweep["points"][index]
        score = point["score"]
        value = "—" if score["value"] is None else f"{score['value']:.1f}"
        ci = (
            ""
            if score["ci_low"] is None or score["ci_high"] is None
            else f"[{score['ci_low']:.1f}, {score['ci_high']:.1f}]"
        )
        settings = ", ".join(f"{k}={v}" for k, v in point["params"].items())
        lines.append(f"{rank:>4}  {value:>10}  {ci:>23}  {score['runs']:>4}  {settings}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from backend.config import Settings
    from backend.reproduction import LabError, embedded_lab
    from backend.reproduction.runner import wait_for
    from erlab import Lab

    method, space = _space(args)
    fixed = dict(_pair(text, "--set") for text in args.set)
    body: dict[str, Any] = {
        "name": args.name or "sweep " + ", ".join(space),
        "plant": args.plant,
        "algorithm": args.algorithm,
        "method": method,
        "space": space,
        "samples": args.samples,
        "runs": args.runs,
        "metric": args.metric,
        "params": {k: _value(v) for k, v in fixed.items()},
        "seed": args.seed,
        **({"trajectories": args.trajectories} if args.trajectories is not None else {}),
    }
    overrides: dict[str, object] = {
        k: v for k, v in {"port": args.port, "data_dir": args.data_dir}.items() if v is not None
    }
    overrides.update(executor_overrides(args))
    try:
        settings = Settings(**overrides)  # type: ignore[arg-type]
    except ValidationError as exc:
        raise UsageError(str(exc).replace("\n", " ")) from None
    with contextlib.ExitStack() as stack:
        if args.url is not None:
            client = stack.enter_context(Lab(args.url, args.token))
        else:
            try:
                client = stack.enter_context(embedded_lab(settings))
            except LabError as exc:
                raise UsageError(f"{exc}; pass --port, or --url of a running lab") from None
            print(f"ER Lab at {client.url}/?token={client.token}", file=sys.stderr, flush=True)
        try:
            sweep = client.create_sweep(**body).data
            print(
                f"sweep {sweep['id']}: {len(sweep['points'])} points × {args.runs} runs "
                f"({client.url}/#/sweep/{sweep['id']})",
                file=sys.stderr,
                flush=True,
            )

            def show(text: str) -> None:
                print(text, end="", file=sys.stderr, flush=True)

            for point in sweep["points"]:
                label = f"point {point['index'] + 1}/{len(sweep['points'])}"
                wait_for(client, point["experiment"], label, show=show)
            sweep = client.sweep(sweep["id"]).data
        except LabError as exc:
            raise UsageError(str(exc)) from None
    print(json.dumps(sweep) if args.json else _table(sweep))
    return 0

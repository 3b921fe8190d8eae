"""``erlab plants``: list the plants, or print one plant's spec."""

from __future__ import annotations

import argparse
import json

from backend.cli._common import PLANT_NAMES, SubParsers, UsageError


def register(sub: SubParsers) -> None:
    p = sub.add_parser("plants", help="list the plants or print a spec", description=__doc__)
    p.add_argument("name", nargs="?", help=f"plant to describe (one of: {', '.join(PLANT_NAMES)})")
    p.add_argument("--json", action="store_true", help="print the spec as JSON")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import plants

    if args.name is None:
        for name in plants.names():
            spec = plants.spec(name)
            print(
                f"{name:12s} {spec.title}  (Ts = {spec.ts * 1000:g} ms, γ = {spec.gamma}, T = {spec.trial_steps})"
            )
        return 0
    try:
        spec = plants.spec(args.name)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(spec.to_dict(), indent=2))
        return 0
    print(f"{spec.title} ({spec.name})\n  source: {spec.source}")
    print(f"  Ts = {spec.ts} s, γ = {spec.gamma}, T = {spec.trial_steps} samples, episodic = {spec.episodic}")
    print("  state:")
    for name, unit, lo, hi, wraps in zip(
        spec.state_names, spec.state_units, spec.state_low, spec.state_high, spec.wraps, strict=True
    ):
        print(f"    {name:12s} [{lo:9.4f}, {hi:9.4f}] {unit:6s} {'wraps' if wraps else 'saturates'}")
    print("  action:")
    for name, unit, lo, hi in zip(
        spec.action_names, spec.action_units, spec.action_low, spec.action_high, strict=True
    ):
        print(f"    {name:12s} [{lo:9.4f}, {hi:9.4f}] {unit}")
    print(f"  discrete actions: {spec.actions.tolist()}")
    print(f"  RBF grid: {' x '.join(map(str, spec.rbf_points))}; X0: {len(spec.x0_eval)} states")
    return 0

"""``erlab plants``: list the registered plants (with origin, version, fingerprint and what failed to load),
print one plant's spec, check a plant (``check NAME|FILE``, the lab's ``check_env``) or keep a plant file in
the lab (``add FILE``: a running lab picks it up without a restart)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from backend.cli._common import SubParsers, UsageError, use_lab_plants


def register(sub: SubParsers) -> None:
    p = sub.add_parser(
        "plants",
        help="list, describe, check or add plants",
        description=__doc__,
        epilog="examples: erlab plants · erlab plants pendulum · erlab plants check my-plant.toml · "
        "erlab plants add my-plant.toml",
    )
    p.add_argument("words", nargs="*", metavar="NAME | check NAME|FILE | add FILE")
    p.add_argument("--json", action="store_true", help="print the spec as JSON")
    p.add_argument("--data-dir", type=Path, help="the lab's data directory (ERLAB_DATA_DIR, default ./var)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    if args.data_dir is not None:
        import os

        os.environ["ERLAB_DATA_DIR"] = str(args.data_dir)
    use_lab_plants()
    words = list(args.words)
    if words[:1] == ["add"]:
        if len(words) != 2:
            raise UsageError("usage: erlab plants add FILE")
        return _add(Path(words[1]))
    if words[:1] == ["check"]:
        if len(words) != 2:
            raise UsageError("usage: erlab plants check NAME|FILE")
        return _check(words[1])
    if not words:
        return _list()
    if len(words) != 1:
        raise UsageError("usage: erlab plants [NAME | check NAME|FILE | add FILE]")
    return _describe(words[0], as_json=args.json)


def _list() -> int:
    import plants

    for entry in plants.REGISTRY.entries():
        spec, origin = entry.spec, entry.origin
        where = origin.kind if origin.kind == "built-in" else f"{origin.kind} {origin.name}"
        version = f" {origin.version}" if origin.version else ""
        print(
            f"{entry.name:16s} {spec.title}  (Ts = {spec.ts * 1000:g} ms, γ = {spec.gamma}, T = {spec.trial_steps})"
            f"  [{where}{version}, {entry.fingerprint[:12]}]"
        )
    failures = plants.failures()
    for failure in failures:
        print(f"FAILED {failure.source}: {failure.error}")
    return 1 if failures else 0


def _add(path: Path) -> int:
    from backend.config import Settings
    from backend.services.plant_files import add_plant_file
    from plants import PlantError

    try:
        entry = add_plant_file(Settings().data_dir, path)
    except PlantError as exc:
        raise UsageError(str(exc)) from None
    print(
        f"added {entry.name} ({entry.spec.title}), fingerprint {entry.fingerprint[:12]}: {entry.origin.name}"
    )
    return 0


def _check(target: str) -> int:
    from plants.check import check_plant

    problems, notes = check_plant(target)
    for note in notes:
        print(f"note: {note}")
    for problem in problems:
        print(f"PROBLEM: {problem}")
    print(f"{target}: {'ok' if not problems else f'{len(problems)} problem(s)'}")
    return 1 if problems else 0


def _describe(name: str, *, as_json: bool) -> int:
    import plants

    try:
        entry = plants.entry(name)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    spec = entry.spec
    if as_json:
        print(json.dumps(spec.to_dict(), indent=2, default=str))
        return 0
    print(f"{spec.title} ({spec.name})\n  source: {spec.source}")
    print(f"  origin: {entry.origin.kind} {entry.origin.name} {entry.origin.version}".rstrip())
    print(f"  fingerprint: {entry.fingerprint}")
    print(f"  Ts = {spec.ts} s, γ = {spec.gamma}, T = {spec.trial_steps} samples, episodic = {spec.episodic}")
    print(f"  reward: {spec.reward_source}")
    print("  state:")
    for name_, unit, lo, hi, wraps in zip(
        spec.state_names, spec.state_units, spec.state_low, spec.state_high, spec.wraps, strict=True
    ):
        print(f"    {name_:12s} [{lo:9.4f}, {hi:9.4f}] {unit:6s} {'wraps' if wraps else 'saturates'}")
    print("  action:")
    for name_, unit, lo, hi in zip(
        spec.action_names, spec.action_units, spec.action_low, spec.action_high, strict=True
    ):
        print(f"    {name_:12s} [{lo:9.4f}, {hi:9.4f}] {unit}")
    print(f"  discrete actions: {spec.actions.tolist()}")
    print(f"  RBF grid: {' x '.join(map(str, spec.rbf_points))}; X0: {len(spec.x0_eval)} states")
    return 0

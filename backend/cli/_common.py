"""Pieces every subcommand shares."""

from __future__ import annotations

import argparse
from typing import Any, Protocol


class UsageError(Exception):
    """A mistake of the user's: printed as one line, exit status 2, no traceback."""


class SubParsers(Protocol):
    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser: ...


# Names the parsers offer, written here so that building the parser imports no numerical code (numba alone
# takes 0.4 s); tests/backend/test_cli.py checks them against the reproduction suites. Plants are not
# offered as choices: the registry is open (plug-ins, plant files), so a handler checks the name.
SUITE_NAMES = ("beyond", "goalkeeper", "manipulator", "pendulum", "realtime-pendulum")


def add_executor_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        help="where simulated sessions run: local workers or a Ray cluster (ERLAB_EXECUTOR, default local)",
    )
    p.add_argument(
        "--ray-address",
        help="the Ray cluster to join by its Ray Client address, ray://host:10001 (a driver address such as "
        "host:6379 is refused: the lab would die with the head); empty starts a local Ray "
        "(ERLAB_RAY_ADDRESS); implies --executor ray",
    )


def executor_overrides(args: argparse.Namespace) -> dict[str, object]:
    out: dict[str, object] = {}
    if args.ray_address is not None:
        out["executor"], out["ray_address"] = "ray", args.ray_address
    if args.executor is not None:
        out["executor"] = args.executor
    return out


def known_plant(name: str) -> None:
    """UsageError unless ``name`` is a registered plant (the lab's plant files included)."""
    use_lab_plants()
    import plants

    if name not in plants.names():
        raise UsageError(f"unknown plant {name!r}; allowed: {list(plants.names())}")


def use_lab_plants() -> None:
    """Make the local lab's plant files (``<data dir>/plants``, ``erlab plants add``) registered here too."""
    from backend.config import Settings
    from backend.services.plant_files import use_plant_dir

    use_plant_dir(Settings().data_dir)

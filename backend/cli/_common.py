"""Pieces every subcommand shares."""

from __future__ import annotations

import argparse
from typing import Any, Protocol


class UsageError(Exception):
    """A mistake of the user's: printed as one line, exit status 2, no traceback."""


class SubParsers(Protocol):
    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser: ...


# Names the parsers offer, written here so that building the parser imports no numerical code (numba alone
# takes 0.4 s); tests/backend/test_cli.py checks them against plants.names() and the reproduction suites.
PLANT_NAMES = ("pendulum", "manipulator", "goalkeeper")
SUITE_NAMES = ("goalkeeper", "manipulator", "pendulum", "realtime-pendulum")

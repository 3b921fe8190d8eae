"""Pieces every subcommand shares."""

from __future__ import annotations

import argparse
from typing import Any, Protocol


class UsageError(Exception):
    """A mistake of the user's: printed as one line, exit status 2, no traceback."""


class SubParsers(Protocol):
    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser: ...

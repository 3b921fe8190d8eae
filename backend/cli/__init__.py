"""The ``erlab`` command line: one subcommand per module, one error style.

User mistakes raise :class:`UsageError`; they are printed to stderr as ``erlab: error: ...`` with exit
status 2 and no traceback. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from backend import __version__
from backend.cli import _db, _plants, _reproduce, _rig, _run, _serve, _sweep
from backend.cli._common import UsageError

_COMMANDS = (_serve, _plants, _run, _sweep, _reproduce, _db, _rig)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="erlab", description="ER Lab: experience-replay reinforcement learning control."
    )
    parser.add_argument("--version", action="version", version=f"erlab {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    version = sub.add_parser("version", help="print the version and exit")
    version.set_defaults(handler=lambda _args: print(f"erlab {__version__}") or 0)
    for module in _COMMANDS:
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help()
        return 0
    try:
        code: int = args.handler(args)
    except UsageError as exc:
        print(f"erlab: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # the reader went away (e.g. `erlab export 1 | head`): not an error of ours
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except KeyboardInterrupt:
        print("erlab: interrupted", file=sys.stderr)
        return 130
    return code

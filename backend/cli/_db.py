"""``erlab db check|vacuum`` and ``erlab export``: look after and get data out of the lab's database."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from backend.cli._common import SubParsers, UsageError


def _db_path(args: argparse.Namespace) -> Path:
    from backend.config import Settings

    if args.db is not None:
        return Path(args.db)
    return Settings().db_path


def _open(path: Path) -> object:
    from storage import Repository, StorageError

    if not path.exists():
        raise UsageError(f"no database at {path} (set --db or ERLAB_DB)")
    try:
        return Repository(path)
    except StorageError as exc:
        raise UsageError(str(exc)) from None


def register(sub: SubParsers) -> None:
    db = sub.add_parser(
        "db", help="check or compact the database", description="Look after the lab's SQLite file."
    )
    db.add_argument(
        "action",
        choices=["check", "vacuum"],
        help="check: integrity, schema version, counts; vacuum: compact",
    )
    db.add_argument("--db", help="database file (default: ERLAB_DB or ./var/erlab.db)")
    db.add_argument("--json", action="store_true", help="print the check as JSON")
    db.set_defaults(handler=run_db)
    ex = sub.add_parser(
        "export", help="export a session's data", description="Stream a session's data to stdout or a file."
    )
    ex.add_argument("session", type=int, help="session id")
    ex.add_argument("--format", choices=["csv", "npz"], default="csv")
    ex.add_argument("--what", choices=["samples", "curve", "trajectories"], default="samples")
    ex.add_argument("--output", "-o", help="file to write (default: stdout; required for npz)")
    ex.add_argument("--db", help="database file (default: ERLAB_DB or ./var/erlab.db)")
    ex.set_defaults(handler=run_export)


def run_db(args: argparse.Namespace) -> int:
    from storage import Repository

    repo = _open(_db_path(args))
    assert isinstance(repo, Repository)
    with repo:
        if args.action == "vacuum":
            repo.vacuum()
            print(f"vacuumed {repo.path}")
            return 0
        report = repo.check()
    if args.json:
        print(json.dumps(report))
    else:
        print(
            f"{repo.path}: integrity {'ok' if report['ok'] else 'FAILED'}, schema version {report['schema_version']}"
        )
        for table, count in report["rows"].items():
            print(f"  {table:13s} {count:10d} rows")
        print(f"  samples       {report['samples']:10d} transitions")
    return 0 if report["ok"] else 1


def run_export(args: argparse.Namespace) -> int:
    from storage import NotFoundError, Repository
    from storage.export import write_csv, write_npz

    repo = _open(_db_path(args))
    assert isinstance(repo, Repository)
    with repo:
        try:
            repo.get_session(args.session)
        except NotFoundError as exc:
            raise UsageError(str(exc)) from None
        if args.format == "npz":
            if not args.output:
                raise UsageError("--format npz needs --output FILE")
            with open(args.output, "wb") as fh:
                write_npz(repo, args.session, args.what, fh)
            return 0
        if args.output:
            with open(args.output, "w", newline="") as fh:
                rows = write_csv(repo, args.session, args.what, fh)
        else:
            rows = write_csv(repo, args.session, args.what, sys.stdout)
    print(f"exported {rows} rows", file=sys.stderr)
    return 0

"""``erlab db check|vacuum|backup|restore`` and ``erlab export``: look after and get data out of the lab's
database."""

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
        "db",
        help="check, compact, back up or restore the database",
        description="Look after the lab's SQLite file. A database is erlab.db with its -wal and -shm files "
        "while anything has it open: copy it with `backup`, not with cp.",
    )
    db.add_argument(
        "action",
        choices=["check", "vacuum", "backup", "restore"],
        help="check: integrity, schema version, counts (read-only; FAILED with what is wrong); vacuum: "
        "compact; backup PATH: a consistent copy, safe while the lab runs; restore PATH: put a backup in "
        "place (the lab stopped; the old file is kept beside it)",
    )
    db.add_argument("path", nargs="?", type=Path, help="the backup file (backup, restore)")
    db.add_argument("--db", help="database file (default: ERLAB_DB or ./var/erlab.db)")
    db.add_argument("--json", action="store_true", help="print the report as JSON")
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
    from storage import Repository, StorageError
    from storage.backup import backup, inspect, restore

    path = _db_path(args)
    if args.action in ("backup", "restore") and args.path is None:
        raise UsageError(f"erlab db {args.action} PATH: name the backup file")
    if args.action == "vacuum":
        repo = _open(path)
        assert isinstance(repo, Repository)
        with repo:
            repo.vacuum()
        print(f"vacuumed {path}")
        return 0
    try:
        if args.action == "backup":
            report = backup(path, args.path, progress=_progress if sys.stderr.isatty() else None)
            print(f"backed up {path} to {args.path}", file=sys.stderr)
        elif args.action == "restore":
            report = restore(args.path, path)
            kept = f" (the file it replaced: {report['previous']})" if report.get("previous") else ""
            print(f"restored {args.path} as {path}{kept}", file=sys.stderr)
        else:
            report = inspect(path)
    except StorageError as exc:
        raise UsageError(str(exc)) from None
    _print_report(report, as_json=args.json)
    return 0 if report["ok"] else 1


def _progress(done: int, total: int) -> None:
    print(f"\r  {done}/{total} pages", end="" if done < total else "\n", file=sys.stderr, flush=True)


def _print_report(report: dict[str, object], *, as_json: bool) -> None:
    if as_json:
        print(json.dumps(report))
        return
    problems = report["problems"]
    assert isinstance(problems, list)
    print(
        f"{report['path']}: {'ok' if report['ok'] else 'FAILED'}, schema version {report['schema_version']}"
    )
    for problem in problems:
        print(f"  FAILED: {problem}")
    rows = report["rows"]
    assert isinstance(rows, dict)
    for table, count in rows.items():
        print(f"  {table:13s} {count:10d} rows")
    if "samples" in report:
        print(f"  samples       {report['samples']:10d} transitions")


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

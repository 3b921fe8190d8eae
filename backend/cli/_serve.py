"""``erlab serve``: run the lab server with uvicorn."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from backend.cli._common import SubParsers, UsageError, add_executor_arguments, executor_overrides


def register(sub: SubParsers) -> None:
    p = sub.add_parser("serve", help="run the lab server", description="Run the lab's HTTP server.")
    p.add_argument("--host", help="interface to bind (ERLAB_HOST, default 127.0.0.1)")
    p.add_argument("--port", type=int, help="port to bind (ERLAB_PORT, default 8000)")
    p.add_argument("--data-dir", type=Path, help="data directory (ERLAB_DATA_DIR, default ./var)")
    p.add_argument("--db", type=Path, help="SQLite file (ERLAB_DB, default <data dir>/erlab.db)")
    p.add_argument("--no-zenoh", action="store_true", help="do not open the in-process Zenoh peer")
    add_executor_arguments(p)
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import uvicorn
    from pydantic import ValidationError

    from backend.api.guarded_http import server_options
    from backend.app import create_app
    from backend.config import Settings
    from backend.lifecycle import uvicorn_log_config

    overrides = {
        key: value
        for key, value in {
            "host": args.host,
            "port": args.port,
            "data_dir": args.data_dir,
            "db": args.db,
        }.items()
        if value is not None
    }
    if args.no_zenoh:
        overrides["zenoh_enabled"] = False
    overrides.update(executor_overrides(args))
    try:
        settings = Settings(**overrides)
    except ValidationError as exc:
        raise UsageError(str(exc).replace("\n", " ")) from None
    app = create_app(settings)
    token = app.state.token
    print(f"ER Lab (database {settings.db_path})", flush=True)
    url = f"http://{settings.host}:{settings.port}/?token={token}"
    if sys.stdout.isatty():
        print(f"open {url}", flush=True)
    else:
        # not a terminal (a service, a log file): the token stays out of the log, in a file only we can read
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        login = settings.data_dir / "login-url"
        fd = os.open(login, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        os.fchmod(fd, 0o600)  # an older file keeps its mode through O_CREAT: made private again
        with os.fdopen(fd, "w") as f:
            f.write(url + "\n")
        print(f"login URL in {login} (readable by this user only)", flush=True)
    uvicorn.run(
        app,
        **server_options(settings),
        log_level=settings.log_level,
        log_config=uvicorn_log_config(settings.log_level),
        timeout_graceful_shutdown=5,  # streams end when their clients go; nothing may hold a SIGTERM longer
    )
    return 0

"""The one writer: a thread that owns the write connection and runs queued jobs, each in its own
``BEGIN IMMEDIATE … COMMIT`` transaction. A job either commits whole or not at all."""

from __future__ import annotations

import queue
import sqlite3
import threading
from collections.abc import Callable
from concurrent.futures import Future
from pathlib import Path
from typing import Any, TypeVar

from storage.connection import BUSY_TIMEOUT_MS, open_writer, translate
from storage.errors import StorageError

T = TypeVar("T")
Job = Callable[[sqlite3.Connection], Any]
_STOP = object()


class Writer:
    def __init__(self, path: Path, busy_timeout_ms: int = BUSY_TIMEOUT_MS) -> None:
        self.path = Path(path)
        self.busy_timeout_ms = busy_timeout_ms
        self._conn = open_writer(self.path, busy_timeout_ms)  # raises in the caller's thread on a bad file
        self._jobs: queue.Queue[tuple[Job, Future[Any]] | object] = queue.Queue()
        self._thread = threading.Thread(target=self._run, name=f"erlab-writer:{self.path.name}", daemon=True)
        self._closed = False
        self._thread.start()

    def _run(self) -> None:
        conn = self._conn
        while True:
            item = self._jobs.get()
            if item is _STOP:
                break
            assert isinstance(item, tuple)
            job: Job = item[0]
            future: Future[Any] = item[1]
            if not future.set_running_or_notify_cancel():
                continue
            try:
                conn.execute("BEGIN IMMEDIATE")
                try:
                    result = job(conn)
                    conn.execute("COMMIT")
                except BaseException:
                    if conn.in_transaction:
                        conn.execute("ROLLBACK")
                    raise
                future.set_result(result)
            except sqlite3.Error as exc:
                future.set_exception(translate(exc, self.path, self.busy_timeout_ms))
            except BaseException as exc:
                future.set_exception(exc)
        conn.close()

    def submit(self, job: Callable[[sqlite3.Connection], T]) -> Future[T]:
        if self._closed:
            raise StorageError(f"{self.path}: the writer is closed")
        future: Future[T] = Future()
        self._jobs.put((job, future))
        return future

    def run(self, job: Callable[[sqlite3.Connection], T]) -> T:
        """Submit and wait for the job's result (or its exception)."""
        return self.submit(job).result()

    def close(self) -> None:
        """Finish every queued job, then close the connection."""
        if self._closed:
            return
        self._closed = True
        self._jobs.put(_STOP)
        self._thread.join()

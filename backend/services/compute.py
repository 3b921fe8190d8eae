"""Heavy reads computed in processes of their own, so they never hold the API's interpreter.

Forty concurrent policy maps in threads of the API's process put ``/api/health`` at p99 142–194 ms: the
maps' numerics released the GIL, but building and encoding their answers did not, and every request waited
its turn behind them. Here each map or rollout runs in a child process (niced, one BLAS thread) and comes
back as the encoded answer; the API's process only copies bytes. The routes' ``HeavySlot`` bounds how many
wait at once (503 and Retry-After beyond).

The children are bound to the lab's life as its session workers are: a lifeline pipe whose end is the
lab's death (kill -9 too). A child that dies (the OOM killer) breaks the pool: the request that met it is
503, and the next request gets a fresh pool."""

from __future__ import annotations

import contextlib
import logging
import multiprocessing as mp
import os
import threading
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.connection import Connection
from typing import Any, TypeVar

from backend.services.worker_link import bind_to_server

log = logging.getLogger(__name__)
T = TypeVar("T")


class ComputeLostError(RuntimeError):
    """A compute process died under a request (answered 503: the next one gets a fresh pool)."""


def _child_start(server_pid: int, lifeline: Connection) -> None:
    bind_to_server(server_pid, lifeline, death_signal=None)
    with contextlib.suppress(OSError):
        os.nice(5)  # the API, its streams and real-time rig loops go first


class ComputePool:
    def __init__(self, *, processes: int) -> None:
        self.processes = max(1, processes)
        self._ctx = mp.get_context("spawn")
        self._life_read, self._life_write = self._ctx.Pipe(duplex=False)
        self._lock = threading.Lock()
        self._pool = self._fresh()

    def _fresh(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(
            max_workers=self.processes,
            mp_context=self._ctx,
            initializer=_child_start,
            initargs=(os.getpid(), self._life_read),
        )

    def run(self, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
        """``fn(*args, **kwargs)`` in a compute process; its exceptions are raised here (a ValueError stays
        one)."""
        pool = self._pool
        try:
            return pool.submit(fn, *args, **kwargs).result()
        except BrokenProcessPool as exc:
            with self._lock:
                if self._pool is pool:
                    log.error("a compute process died; starting a fresh pool")
                    self._pool = self._fresh()
                    pool.shutdown(wait=False, cancel_futures=True)
            raise ComputeLostError("a compute process of the lab died during this request: retry") from exc

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._life_write.close()
        self._life_read.close()

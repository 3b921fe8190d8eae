"""Streaming export of a session for pandas or MATLAB: CSV row by row, or one NPZ of arrays."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator, Sequence
from typing import IO

import numpy as np

from storage.repository import Repository

WHAT = ("samples", "curve", "trajectories", "metrics")


def csv_rows(repo: Repository, session_id: int, what: str) -> Iterator[Sequence[object]]:
    """Header then rows; samples are streamed one trajectory block at a time."""
    if what == "curve":
        yield ["l", "interaction_time", "return"]
        for p in repo.curve(session_id):
            yield [p["l"], p["interaction_time"], p["return"]]
        return
    if what == "metrics":
        yield ["name", "l", "k", "value"]
        for name, series in repo.metrics(session_id).items():
            for l, k, value in zip(series["l"], series["k"], series["value"], strict=True):
                yield [name, l, "" if k is None else k, value]
        return
    if what == "trajectories":
        yield ["l", "first_k", "length", "outcome"]
        for t in repo.trajectories(session_id):
            yield [t["l"], t["first_k"], t["length"], t["outcome"] or ""]
        return
    if what != "samples":
        raise ValueError(f"what: unknown {what!r}; allowed: {list(WHAT)}")
    header_done = False
    for l in [t["l"] for t in repo.trajectories(session_id)]:
        for b in repo.blocks(session_id, from_l=l, to_l=l):
            if not header_done:
                sd, ad = b.x.shape[1], b.u.shape[1]
                yield (
                    ["k", "l", "tau"]
                    + [f"x{i}" for i in range(sd)]
                    + [f"u{i}" for i in range(ad)]
                    + [f"x_next{i}" for i in range(sd)]
                    + ["r", "terminal"]
                )
                header_done = True
            for tau in range(b.count):
                yield [
                    b.first_k + tau,
                    b.l,
                    tau,
                    *b.x[tau].tolist(),
                    *b.u[tau].tolist(),
                    *b.x_next[tau].tolist(),
                    float(b.r[tau]),
                    int(b.terminal[tau]),
                ]
    if not header_done:
        yield ["k", "l", "tau", "r", "terminal"]


def write_csv(repo: Repository, session_id: int, what: str, out: IO[str]) -> int:
    writer = csv.writer(out)
    rows = 0
    for row in csv_rows(repo, session_id, what):
        writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
        rows += 1
    return rows - 1


def csv_chunks(repo: Repository, session_id: int, what: str, rows_per_chunk: int = 2000) -> Iterator[str]:
    """CSV text in chunks, for an HTTP streaming response."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    for i, row in enumerate(csv_rows(repo, session_id, what)):
        writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
        if i % rows_per_chunk == rows_per_chunk - 1:
            yield buf.getvalue()
            buf.seek(0)
            buf.truncate()
    if buf.getvalue():
        yield buf.getvalue()


def write_npz(repo: Repository, session_id: int, what: str, out: IO[bytes]) -> None:
    if what == "samples":
        arrays = repo.load_samples(session_id)
    elif what == "curve":
        curve = repo.curve(session_id)
        arrays = {k: np.array([p[k] for p in curve]) for k in ("l", "interaction_time", "return")}
    elif what == "metrics":
        arrays = {}
        for name, series in repo.metrics(session_id).items():
            arrays[f"{name}.l"] = np.array(series["l"])
            arrays[f"{name}.value"] = np.array(series["value"])
    elif what == "trajectories":
        t = repo.trajectories(session_id)
        arrays = {
            "l": np.array([x["l"] for x in t]),
            "first_k": np.array([x["first_k"] for x in t]),
            "length": np.array([x["length"] for x in t]),
        }
    else:
        raise ValueError(f"what: unknown {what!r}; allowed: {list(WHAT)}")
    np.savez(out, **arrays)  # type: ignore[arg-type]  # numpy stubs type **kwds as allow_pickle

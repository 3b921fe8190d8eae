"""The binary side of the samples table (layout in ``storage/schema.py``): a trajectory's sample block as
one row of little-endian blobs and back, and θ as a blob. Pure numpy; no connection here."""

from __future__ import annotations

from typing import Any

import numpy as np

from storage.records import SampleBlock

SAMPLE_FIELDS = (
    "k",
    "l",
    "tau",
    "x",
    "u",
    "x_next",
    "r",
    "u_index",
    "u_next_index",
    "terminal",
    "applied_differs",
    "broken",
)


def blob(a: np.ndarray, dtype: str) -> bytes:
    return np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()


def array(b: bytes, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    return np.frombuffer(b, dtype=np.dtype(dtype).newbyteorder("<")).reshape(shape).astype(dtype)


def sample_row(session_id: int, block: SampleBlock) -> tuple[Any, ...]:
    """The samples-table row of one trajectory, in column order."""
    return (
        session_id,
        block.l,
        block.first_k,
        block.count,
        block.x.shape[1],
        block.u.shape[1],
        blob(block.x, "float64"),
        blob(block.u, "float64"),
        blob(block.x_next, "float64"),
        blob(block.r, "float64"),
        blob(block.u_index, "int32"),
        blob(block.u_next_index, "int32"),
        blob(block.terminal, "uint8"),
        None if block.applied_differs is None else blob(block.applied_differs, "uint8"),
        None if block.broken is None or not block.broken.any() else blob(block.broken, "uint8"),
    )


def block_from_row(row: tuple[Any, ...]) -> SampleBlock:
    """A row of (l, first_k, count, state_dim, action_dim, x, u, x_next, r, u_index, u_next_index, terminal,
    applied_differs, broken, fault)."""
    l, k0, n, sd, ad, x, u, xn, r, ui, uni, term, differs, broken, fault = row
    return SampleBlock(
        l=int(l),
        first_k=int(k0),
        x=array(x, "float64", (n, sd)),
        u=array(u, "float64", (n, ad)),
        x_next=array(xn, "float64", (n, sd)),
        r=array(r, "float64", (n,)),
        u_index=array(ui, "int32", (n,)).astype(np.int64),
        u_next_index=array(uni, "int32", (n,)).astype(np.int64),
        terminal=array(term, "uint8", (n,)).astype(np.bool_),
        applied_differs=None if differs is None else array(differs, "uint8", (n,)).astype(np.bool_),
        broken=None if broken is None else array(broken, "uint8", (n,)).astype(np.bool_),
        fault=fault,
    )


def concatenate(blocks: list[SampleBlock]) -> dict[str, np.ndarray]:
    """Blocks in order as contiguous arrays, one per SAMPLE_FIELDS entry (k, l, τ numbered from the blocks)."""
    if not blocks:
        return {name: np.zeros(0) for name in SAMPLE_FIELDS}
    counts = np.array([b.count for b in blocks])
    return {
        "k": np.concatenate([b.first_k + np.arange(b.count) for b in blocks]),
        "l": np.repeat([b.l for b in blocks], counts),
        "tau": np.concatenate([np.arange(b.count) for b in blocks]),
        "x": np.concatenate([b.x for b in blocks]),
        "u": np.concatenate([b.u for b in blocks]),
        "x_next": np.concatenate([b.x_next for b in blocks]),
        "r": np.concatenate([b.r for b in blocks]),
        "u_index": np.concatenate([b.u_index for b in blocks]),
        "u_next_index": np.concatenate([b.u_next_index for b in blocks]),
        "terminal": np.concatenate([b.terminal for b in blocks]),
        # 1 where a rig applied another action than the lab sent, 0 where it applied it, −1 unknown
        "applied_differs": np.concatenate(
            [
                np.full(b.count, -1, np.int8)
                if b.applied_differs is None
                else b.applied_differs.astype(np.int8)
                for b in blocks
            ]
        ),
        # 1 where the transition was not one sampling period (kept out of replay)
        "broken": np.concatenate(
            [np.zeros(b.count, np.int8) if b.broken is None else b.broken.astype(np.int8) for b in blocks]
        ),
    }

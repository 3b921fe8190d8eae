"""Table-like answers: columns of equal length, as numpy arrays or as a pandas DataFrame."""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np


class Table(Mapping[str, np.ndarray]):
    """Named columns of one length. ``to_frame()`` gives a pandas DataFrame (pandas is an optional extra:
    ``pip install erlab[frames]``); without pandas the columns are numpy arrays (``table["return"]``)."""

    def __init__(
        self, columns: Mapping[str, Sequence[Any] | np.ndarray], *, records: Sequence[Mapping[str, Any]] = ()
    ) -> None:
        self._columns = {name: _column(values) for name, values in columns.items()}
        self.records = [dict(r) for r in records]
        """The rows as the lab answered them, every field kept (a table made from rows)."""
        lengths = {len(v) for v in self._columns.values()}
        if len(lengths) > 1:
            raise ValueError(
                f"columns of different lengths: { {k: len(v) for k, v in self._columns.items()} }"
            )

    @classmethod
    def of_rows(cls, rows: Sequence[Mapping[str, Any]], columns: Sequence[str]) -> Table:
        return cls({c: [r.get(c) for r in rows] for c in columns}, records=rows)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._columns[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    @property
    def rows(self) -> int:
        return len(next(iter(self._columns.values()))) if self._columns else 0

    def to_frame(self) -> Any:
        """A pandas DataFrame of the columns."""
        try:
            import pandas as pd
        except ImportError:
            raise ImportError("to_frame() needs pandas: pip install 'erlab[frames]' (or pandas)") from None
        return pd.DataFrame(dict(self._columns))

    def __repr__(self) -> str:
        return f"Table({self.rows} rows: {', '.join(self._columns)})"


def _column(values: Sequence[Any] | np.ndarray) -> np.ndarray:
    if isinstance(values, np.ndarray):
        return values
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values if v is not None):
        if any(v is None for v in values):
            return np.array([np.nan if v is None else v for v in values], dtype=np.float64)
        return np.asarray(values)
    return np.asarray(values, dtype=object)

"""The run table's queries: sessions filtered, sorted by any column or setting and paged on the server, and
grouped by any column, tag or setting with each group's means (a sweep makes thousands of runs: nothing of
this may need the whole list on the client)."""

from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from typing import Any

from storage._base import RepositoryBase
from storage._sessions import SESSION_COLUMNS, SESSION_SUMMARY, session_from_row
from storage.records import SessionRecord

SEARCHED = ("COALESCE(s.name, '')", "s.tags", "s.notes", "s.algorithm", "s.plant", "s.source", "s.status")
"""What a search word is looked for in (case-insensitive for ASCII, as SQLite's LIKE is)."""
SETTING = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")
"""A setting's name (spliced into a JSON path: nothing else may be)."""

_LATEST = "(SELECT average_return FROM evaluations e WHERE e.session_id = s.id ORDER BY l DESC LIMIT 1)"
_BEST = "(SELECT MAX(average_return) FROM evaluations e WHERE e.session_id = s.id)"
_TRAJECTORIES = "(SELECT COUNT(*) FROM trajectories t WHERE t.session_id = s.id)"

SORTS: dict[str, str] = {
    "id": "s.id",
    "name": "s.name",
    "plant": "s.plant",
    "algorithm": "s.algorithm",
    "source": "s.source",
    "seed": "s.seed",
    "status": "s.status",
    "created": "s.created_at",
    "experiment": "s.experiment_id",
    "latest": _LATEST,
    "best": _BEST,
    "progress": f"CAST({_TRAJECTORIES} AS REAL) / MAX(1, COALESCE(json_extract(s.config, '$.trajectories'), 1))",
    # to its end, or to now while it runs; none while paused or interrupted (as the table shows it)
    "duration": "(CASE WHEN s.finished_at IS NOT NULL THEN s.finished_at - s.started_at "
    "WHEN s.status IN ('running', 'queued') THEN {now} - s.started_at END)",
}
"""What the run table sorts by (besides ``setting.<name>``): the SQL each orders by."""

GROUPS: dict[str, str] = {
    "plant": "s.plant",
    "algorithm": "s.algorithm",
    "status": "s.status",
    "source": "s.source",
    "experiment": "s.experiment_id",
    "tag": "t.value",
}
"""What the run table groups by (besides ``setting.<name>``)."""


RESULTS: dict[str, str] = {
    "final_return": _LATEST,
    "latest_return": _LATEST,
    "best_return": _BEST,
    "trajectories": _TRAJECTORIES,
    "seed": "s.seed",
    "id": "s.id",
}
"""What a condition word may compare besides a setting (``final_return>-1500``)."""
CONDITION = re.compile(r"([A-Za-z_][A-Za-z0-9_]{0,63})(>=|<=|!=|>|<|=)(.+)")
"""A condition word: a setting or result, an operator, a value (``alpha>=0.1``, ``status`` words aside)."""


class ListingError(ValueError):
    """A sort or group key that names no column or setting."""


def setting_path(key: str) -> str | None:
    """``setting.alpha`` → the SQL of that setting's stored value; None for any other key."""
    name = key.removeprefix("setting.")
    if name == key or not SETTING.fullmatch(name):
        return None
    return f"json_extract(s.config, '$.\"{name}\"')"


@dataclass(frozen=True)
class SessionFilter:
    """What a sessions listing keeps: equal columns, a tag the session carries, words in its name, tags,
    notes, algorithm or plant (each word somewhere, case-insensitive), conditions on a setting or a result
    (``alpha=0.1``, ``alpha>=0.1``, ``final_return>-1500``, ``best_return<=-800``, ``trajectories>10``;
    ``=`` on a setting compares its stored text, the other operators numbers), given ids."""

    status: str | None = None
    plant: str | None = None
    algorithm: str | None = None
    experiment_id: int | None = None
    tag: str | None = None
    search: str | None = None
    ids: tuple[int, ...] | None = field(default=None)

    def clause(self) -> tuple[str, list[Any]]:
        """The WHERE clause and its arguments."""
        where: list[str] = []
        args: list[Any] = []
        for column, value in (
            ("status", self.status),
            ("plant", self.plant),
            ("algorithm", self.algorithm),
            ("experiment_id", self.experiment_id),
        ):
            if value is not None:
                where.append(f"s.{column} = ?")
                args.append(value)
        if self.ids is not None:
            where.append(f"s.id IN ({', '.join('?' * len(self.ids)) or 'NULL'})")
            args += list(self.ids)
        if self.tag is not None:
            where.append("EXISTS (SELECT 1 FROM json_each(s.tags) WHERE value = ?)")
            args.append(self.tag)
        for word in (self.search or "").split():
            condition = CONDITION.fullmatch(word)
            if condition is not None:
                key, op, value = condition.groups()
                column = RESULTS.get(key, f"json_extract(s.config, '$.\"{key}\"')")
                if op == "=" and key not in RESULTS:
                    # alpha=0.1: the setting's stored value, as SQLite writes it (true is 1)
                    where.append(f"CAST({column} AS TEXT) = ?")
                    args.append({"true": "1", "false": "0"}.get(value.lower(), value))
                    continue
                try:
                    number = float(value)
                except ValueError:
                    raise ListingError(f"{word!r}: {op} compares with a number, not {value!r}") from None
                if not math.isfinite(number):
                    raise ListingError(f"{word!r}: compares with a finite number")
                # a run without the setting or result (none yet) is not kept: NULL compares to nothing
                where.append(f"CAST({column} AS REAL) {'<>' if op == '!=' else op} ?")
                args.append(number)
                continue
            like = "%" + word.replace("\\", "\\\\").replace("%", "\\%").replace("_", "\\_") + "%"
            where.append("(" + " OR ".join(f"{c} LIKE ? ESCAPE '\\'" for c in SEARCHED) + ")")
            args += [like] * len(SEARCHED)
        return (f"WHERE {' AND '.join(where)}" if where else ""), args


@dataclass
class SessionGroup:
    """The runs that share one value of the grouping key, and what they reached."""

    value: Any
    """The shared value (None: runs without it, e.g. no tag or the setting not set)."""
    runs: int = 0
    statuses: dict[str, int] = field(default_factory=dict)
    evaluated: int = 0
    """How many of its runs have an evaluation (the means are over these)."""
    latest_mean: float | None = None
    latest_sd: float | None = None
    best_mean: float | None = None


class ListingStore(RepositoryBase):
    def list_sessions(
        self,
        *,
        status: str | None = None,
        plant: str | None = None,
        algorithm: str | None = None,
        experiment_id: int | None = None,
        tag: str | None = None,
        search: str | None = None,
        ids: tuple[int, ...] | None = None,
        offset: int = 0,
        limit: int = 100,
        newest_first: bool = False,
        sort: str | None = None,
        descending: bool | None = None,
    ) -> list[SessionRecord]:
        """A page of sessions. ``sort``: a key of ``SORTS`` or ``setting.<name>`` (runs without a value
        last, either way; ties newest first); without it, by id (``newest_first`` or oldest first)."""
        if offset < 0 or limit < 0:
            raise ValueError("offset and limit must be ≥ 0")
        clause, args = SessionFilter(status, plant, algorithm, experiment_id, tag, search, ids).clause()
        if sort is None or sort == "id":
            down = newest_first if descending is None else descending
            order = f"s.id {'DESC' if down else 'ASC'}"
        else:
            expression = SORTS.get(sort) or setting_path(sort)
            if expression is None:
                raise ListingError(f"sort: no column or setting {sort!r}")
            expression = expression.replace("{now}", repr(time.time()))
            order = f"{expression} {'DESC' if descending else 'ASC'} NULLS LAST, s.id DESC"
        rows = self._read(
            f"SELECT {SESSION_COLUMNS}, {SESSION_SUMMARY} FROM sessions s {clause} "
            f"ORDER BY {order} LIMIT ? OFFSET ?",
            (*args, limit, offset),
        )
        return [session_from_row(r) for r in rows]

    def count_sessions(
        self,
        *,
        status: str | None = None,
        plant: str | None = None,
        algorithm: str | None = None,
        experiment_id: int | None = None,
        tag: str | None = None,
        search: str | None = None,
        ids: tuple[int, ...] | None = None,
    ) -> int:
        """How many sessions ``list_sessions`` with these filters pages through."""
        clause, args = SessionFilter(status, plant, algorithm, experiment_id, tag, search, ids).clause()
        return int(self._read(f"SELECT COUNT(*) FROM sessions s {clause}", tuple(args))[0][0])

    def session_membership(self) -> tuple[int, int]:
        """(the newest session's id, how many there are): changes when any is created or deleted."""
        newest, count = self._read("SELECT COALESCE(MAX(id), 0), COUNT(*) FROM sessions")[0]
        return int(newest), int(count)

    def group_sessions(self, by: str, where: SessionFilter, *, limit: int = 500) -> list[SessionGroup]:
        """The sessions ``where`` keeps, grouped by ``by`` (a key of ``GROUPS`` or ``setting.<name>``; a
        run with several tags is in each of their groups), largest first, at most ``limit`` groups."""
        key = GROUPS.get(by) or setting_path(by)
        if key is None:
            raise ListingError(f"group by: no column, tag or setting {by!r}")
        clause, args = where.clause()
        tags = "LEFT JOIN json_each(s.tags) t" if by == "tag" else ""
        rows = self._read(
            f"SELECT g, status, COUNT(*), COUNT(latest), SUM(latest), SUM(latest * latest), AVG(best) FROM "
            f"(SELECT {key} AS g, s.status AS status, {_LATEST} AS latest, {_BEST} AS best "
            f"FROM sessions s {tags} {clause}) GROUP BY g, status",
            tuple(args),
        )
        groups: dict[Any, SessionGroup] = {}
        sums: dict[Any, list[float]] = {}
        for value, status, runs, evaluated, total, squares, best in rows:
            group = groups.setdefault(value, SessionGroup(value))
            acc = sums.setdefault(value, [0.0, 0.0, 0.0])
            group.runs += runs
            group.statuses[status] = runs
            group.evaluated += evaluated
            if evaluated:
                acc[0] += total
                acc[1] += squares
                acc[2] += best * evaluated
        for value, group in groups.items():
            total, squares, best = sums[value]
            n = group.evaluated
            if n:
                mean = total / n
                group.latest_mean, group.best_mean = mean, best / n
                if n > 1:
                    group.latest_sd = math.sqrt(max(0.0, (squares - n * mean * mean) / (n - 1)))
        ordered = sorted(groups.values(), key=lambda g: (-g.runs, str(g.value)))
        return ordered[:limit]

"""The run table's reads: ``GET /api/sessions`` (filtered, sorted by any column or setting, paged on the
server) and ``GET /api/session-groups`` (the same runs grouped by a column, tag or setting, with each
group's means). Its live updates come over ``/api/sessions/stream`` (backend/api/routes/stream.py)."""

from __future__ import annotations

from typing import Annotated, Literal

from fastapi import APIRouter, Query

from backend.api.deps import MAX_INT, LabDep, Offset, OptionalExperiment, RepoDep
from backend.api.errors import invalid_query
from backend.api.routes.sessions import session_out
from backend.api.schemas import SessionGroupOut, SessionGroups, SessionPage
from storage import ListingError, SessionFilter
from storage.records import SessionStatus

router = APIRouter(prefix="/sessions", tags=["sessions"])

MAX_IDS = 200
"""Sessions one ``?ids=`` asks for: the rows a stream update names on one page of the table."""

SortKey = Annotated[
    str | None,
    Query(
        max_length=80,
        description="id, name, plant, algorithm, source, seed, status, created, experiment, latest, best, "
        "progress, duration, or setting.<name> (runs without a value last, either way)",
    ),
]
Tag = Annotated[str | None, Query(max_length=40, description="only runs with this tag")]
Search = Annotated[
    str | None,
    Query(
        max_length=200,
        description="words each found in the run's name, tags, notes, algorithm, plant, source or status; "
        "conditions on a setting or a result: alpha=0.1, alpha>=0.1, final_return>-1500, best_return<=-800, "
        "trajectories>10 (=, !=, <, <=, >, >=; a comparison other than = takes a number)",
    ),
]
Ids = Annotated[
    str | None, Query(max_length=4000, description=f"only these ids (comma-separated, ≤ {MAX_IDS})")
]


def _ids(text: str | None) -> tuple[int, ...] | None:
    if text is None:
        return None
    words = [w.strip() for w in text.split(",") if w.strip()]
    if len(words) > MAX_IDS or not all(w.isdigit() and 1 <= int(w) <= MAX_INT for w in words):
        invalid_query(f"ids: up to {MAX_IDS} session ids (whole numbers), comma-separated")
    return tuple(int(w) for w in words)


@router.get("", response_model=SessionPage)
def list_sessions(
    repo: RepoDep,
    lab: LabDep,
    status: SessionStatus | None = None,
    plant: str | None = None,
    algorithm: str | None = None,
    experiment: OptionalExperiment = None,
    offset: Offset = 0,
    limit: Annotated[int, Query(ge=1, le=1000)] = 100,
    order: Annotated[
        Literal["oldest", "newest"],
        Query(description="by id: 'oldest' first (the default) or 'newest' first; sort= orders otherwise"),
    ] = "oldest",
    sort: SortKey = None,
    dir: Annotated[Literal["asc", "desc"] | None, Query(description="sort= ascending or descending")] = None,
    tag: Tag = None,
    q: Search = None,
    ids: Ids = None,
) -> SessionPage:
    where = SessionFilter(status, plant, algorithm, experiment, tag, q, _ids(ids))
    descending = order == "newest" if dir is None else dir == "desc"
    try:
        items = repo.list_sessions(
            **vars(where), offset=offset, limit=limit, sort=sort, descending=descending
        )
    except ListingError as exc:
        invalid_query(str(exc))
    total = repo.count_sessions(**vars(where))
    return SessionPage(
        items=[session_out(lab, r) for r in items],
        offset=offset,
        limit=limit,
        total=total,
        order="newest" if descending else "oldest",
        sort=sort or "id",
        descending=descending,
    )


groups_router = APIRouter(tags=["sessions"])
"""``/api/session-groups``: beside ``/api/sessions``, not under it (``/sessions/groups`` would read as the
session named "groups" to every other method)."""


@groups_router.get("/session-groups", response_model=SessionGroups)
def group_sessions(
    repo: RepoDep,
    by: Annotated[
        str,
        Query(
            max_length=80,
            description="plant, algorithm, status, source, experiment, tag (a run is in each of its tags' "
            "groups) or setting.<name>",
        ),
    ],
    status: SessionStatus | None = None,
    plant: str | None = None,
    algorithm: str | None = None,
    experiment: OptionalExperiment = None,
    tag: Tag = None,
    q: Search = None,
) -> SessionGroups:
    """The runs the filters keep, grouped, largest group first (at most 500 groups): each group's runs by
    status and the mean of their latest and best returns."""
    where = SessionFilter(status, plant, algorithm, experiment, tag, q)
    try:
        groups = repo.group_sessions(by, where)
    except ListingError as exc:
        invalid_query(str(exc))
    return SessionGroups(
        by=by,
        groups=[SessionGroupOut.model_validate(g) for g in groups],
        total=repo.count_sessions(**vars(where)),
    )

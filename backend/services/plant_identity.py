"""Which plant a session ran: its identity at creation, its spec to read its data by (the registry's, or
the one stored when the plug-in is gone), and whether it may run again here (the same fingerprint)."""

from __future__ import annotations

from typing import Any

import plants
from plants import PlantError, PlantSpec
from storage import Repository, SessionRecord


def identity(name: str) -> dict[str, Any]:
    """What a session records of the registered plant ``name``: name, origin, spec and fingerprint."""
    plants.refresh()  # a plant file changed or added since: the one on disk now is what runs
    entry = plants.entry(name)
    return {**entry.identity(), "spec": entry.spec.to_dict()}


def describe(entry: plants.PlantEntry) -> dict[str, Any]:
    """A registered plant as ``GET /api/plants`` lists it."""
    return {
        **entry.spec.to_dict(),
        "kind": "simulated",
        "origin": entry.origin.to_dict(),
        "version": entry.origin.version,
        "fingerprint": entry.fingerprint,
    }


def spec_of(repo: Repository, rec: SessionRecord) -> PlantSpec:
    """The spec to read a session's data by: the registered plant's while it has the session's fingerprint,
    else the spec the session stored. ``PlantError`` where neither exists."""
    stored = None if rec.plant_fingerprint is None else repo.plant_version(rec.plant_fingerprint)
    try:
        entry = plants.entry(rec.plant)
    except PlantError:
        if stored is None:
            raise
        return PlantSpec.from_dict(stored["spec"])
    if stored is not None and entry.fingerprint != rec.plant_fingerprint:
        return PlantSpec.from_dict(stored["spec"])
    return entry.spec


def run_refusal(repo: Repository, rec: SessionRecord) -> str | None:
    """Why the session cannot run (start, resume, maps, rollouts) on this lab's plants now, or None."""
    plants.refresh()  # a few stat calls: the plant files as they are now
    try:
        entry = plants.entry(rec.plant)
    except PlantError:
        return f"plant {rec.plant!r} is not registered on this lab (its plug-in or plant file is gone); " + (
            "the session's data stays readable"
        )
    if rec.plant_fingerprint is None or entry.fingerprint == rec.plant_fingerprint:
        return None
    stored = repo.plant_version(rec.plant_fingerprint)
    then = "" if stored is None else _version(stored["origin"])
    return (
        f"plant {rec.plant!r} changed since this session was created: it ran fingerprint "
        f"{rec.plant_fingerprint[:12]}{then}, this lab has {entry.fingerprint[:12]}"
        f"{_version(entry.origin.to_dict())}"
    )


def _version(origin: dict[str, Any]) -> str:
    name, version = origin.get("name", "?"), origin.get("version") or ""
    return f" ({name} {version})" if version else f" ({name})"

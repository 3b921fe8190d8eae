"""The dashboard's typed client (frontend/src/api.ts) against the service's OpenAPI schema."""

from __future__ import annotations

import re

from backend.app import create_app
from backend.config import Settings
from tests.conftest import REPO

API_TS = (REPO / "frontend" / "src" / "api.ts").read_text()


def ts_fields(interface: str) -> set[str]:
    """Top-level field names of a TypeScript interface (nested object types skipped)."""
    start = API_TS.find(f"export interface {interface} {{")
    assert start >= 0, f"interface {interface} not in api.ts"
    i = API_TS.index("{", start) + 1
    depth, top = 1, []
    while depth:
        c = API_TS[i]
        if c in "{[(<":
            depth += 1
        elif c in "}])>":
            depth -= 1
        if depth == 1 or (depth == 0 and c == "}"):
            top.append(c if depth == 1 else "")
        i += 1
    return set(re.findall(r"(\w+)\??:", "".join(top)))


def schema_fields(name: str) -> set[str]:
    schema = create_app(Settings(zenoh_enabled=False)).openapi()
    return set(schema["components"]["schemas"][name]["properties"])


def test_session_types_match_the_schema() -> None:
    assert ts_fields("Session") == schema_fields("SessionOut")
    assert ts_fields("Progress") == schema_fields("Progress")
    assert ts_fields("SessionPage") == schema_fields("SessionPage")
    assert ts_fields("SessionGroup") == schema_fields("SessionGroupOut")
    assert ts_fields("SessionGroups") == schema_fields("SessionGroups")
    assert ts_fields("Experiment") == schema_fields("ExperimentOut")
    assert ts_fields("Health") == schema_fields("Health")
    assert ts_fields("Rig") == schema_fields("RigOut")
    assert ts_fields("RigState") == schema_fields("RigStateOut")
    assert ts_fields("RigSafe") == schema_fields("RigSafeOut")
    assert ts_fields("ExperimentSummary") == schema_fields("ExperimentSummaryOut")
    assert ts_fields("Sweep") == schema_fields("SweepOut")
    assert ts_fields("SweepPoint") == schema_fields("SweepPointOut")
    assert ts_fields("SweepScore") == schema_fields("SweepScoreOut")
    assert ts_fields("BulkResult") == schema_fields("BulkOut")


def test_every_route_the_client_calls_exists() -> None:
    schema = create_app(Settings(zenoh_enabled=False)).openapi()
    paths = set(schema["paths"])
    templates = [p.replace("${action}", "start") for p in re.findall(r"`(/api/[^`?]*)", API_TS)]
    called = set(re.findall(r'"(/api/[^"?`$]*)', API_TS)) | {
        re.sub(r"\$\{[^}]+\}", "{x}", p) for p in templates
    }
    normalized = {re.sub(r"\{[^}]+\}", "{x}", p) for p in paths}
    for path in called:
        # an action in the path is a route per action (…/sessions/{id}/start) or one with the action as a
        # parameter (…/experiments/{id}/{action})
        generic = re.sub(r"/start$", "/{x}", path)
        if re.sub(r"\{[^}]+\}", "{x}", generic) in normalized:
            continue
        assert re.sub(r"\{[^}]+\}", "{x}", path) in normalized, (
            f"api.ts calls {path}, which the service does not serve"
        )

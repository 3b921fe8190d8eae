"""Experiments: many seeds × algorithms on one plant, and their aggregated curves (the paper's Fig. 4 form)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.responses import StreamingResponse

from backend.api.deps import ExperimentDep, LabDep, RepoDep
from backend.api.errors import invalid, invalid_query
from backend.api.routes.sessions import resolve_config, source_of
from backend.api.schemas import CSV, ExperimentCreate, ExperimentOut, ExperimentSummaryOut
from backend.services import plant_identity
from backend.services.aggregate import aggregate
from backend.services.budget import queue_refusal
from backend.state import LabState
from storage import ExperimentRecord

router = APIRouter(prefix="/experiments", tags=["experiments"])


def _out(lab: LabState, exp: ExperimentRecord) -> ExperimentOut:
    sessions = lab.repo.list_sessions(experiment_id=exp.id, limit=10_000)
    return ExperimentOut.of(exp, sessions, lab.pool.placement)


@router.post("", status_code=201, response_model=ExperimentOut)
def create_experiment(body: ExperimentCreate, lab: LabDep) -> ExperimentOut:
    return _out(lab, lab.repo.get_experiment(start_experiment(lab, body)))


def start_experiment(lab: LabState, body: ExperimentCreate) -> int:
    """Store the experiment and its sessions (queued unless ``start`` is false); 422 before anything is
    stored when a setting or the source is wrong. Returns its id."""
    if len(set(body.algorithms)) != len(body.algorithms):
        invalid(("algorithms",), "each algorithm once")
    configs = {
        alg: resolve_config(body.plant, alg, body.params, body.trajectories, lab.settings)
        for alg in body.algorithms
    }
    sources = _sources(lab, body)
    if body.start:
        refused = queue_refusal(
            lab.pool.queued(), len(body.algorithms) * body.runs, limit=lab.settings.max_queued_sessions
        )
        if refused is not None:
            invalid(("runs",), refused)
    repo = lab.repo
    identity = plant_identity.identity(body.plant)
    eid = repo.create_experiment(
        name=body.name,
        plant=body.plant,
        algorithms=body.algorithms,
        runs=body.runs,
        params={**body.params, "trajectories": body.trajectories, "seed": body.seed},
        plant_identity=identity,
    )
    ids: list[int] = []
    for alg in body.algorithms:
        for run in range(body.runs):
            # the k-th session of the experiment on rig k mod n: the rigs share the work evenly
            source, rig_options = sources[len(ids) % len(sources)]
            config = {**configs[alg], **({"rig": rig_options} if rig_options else {})}
            ids.append(
                repo.create_session(
                    plant=body.plant,
                    algorithm=alg,
                    config=config,
                    seed=body.seed + run,
                    experiment_id=eid,
                    source=source,
                    plant_identity=identity,
                )
            )
    if body.start:
        for sid in ids:
            lab.pool.submit(sid)
    return eid


def _sources(lab: Any, body: ExperimentCreate) -> list[tuple[str, dict[str, Any]]]:
    """Where the runs go: [('simulated', {})] or one ('rig:<id>', options) per rig, each checked online."""
    source = body.source
    if isinstance(source, dict) and isinstance(source.get("rig"), list):
        rigs = source["rig"]
        if not rigs or len(set(map(str, rigs))) != len(rigs):
            invalid(("source", "rig"), "a non-empty list of different rig ids")
        return [source_of(lab, body.plant, {**source, "rig": rig}) for rig in rigs]
    return [source_of(lab, body.plant, source)]


@router.get("", response_model=list[ExperimentSummaryOut])
def list_experiments(
    repo: RepoDep,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
) -> list[ExperimentSummaryOut]:
    """Experiments newest first, with their sessions counted by status (the sessions themselves:
    GET /api/experiments/{id})."""
    return [
        ExperimentSummaryOut.model_validate(
            {**vars(exp), "sessions": sum(counts.values()), "statuses": counts}
        )
        for exp, counts in repo.list_experiments(offset=offset, limit=limit)
    ]


@router.get("/{experiment_id}", response_model=ExperimentOut)
def get_experiment(exp: ExperimentDep, lab: LabDep) -> ExperimentOut:
    return _out(lab, exp)


@router.get("/{experiment_id}/curves")
def experiment_curves(
    exp: ExperimentDep,
    repo: RepoDep,
    per_run: bool = False,
    points: Annotated[int, Query(ge=0, le=100_000)] = 0,
) -> dict[str, Any]:
    sessions = repo.list_sessions(experiment_id=exp.id, limit=10_000)
    out: dict[str, Any] = {"experiment": exp.id, "algorithms": {}}
    for alg in exp.algorithms:
        runs = [(s.id, s.seed, repo.curve(s.id)) for s in sessions if s.algorithm == alg]
        entry = aggregate([c for _, _, c in runs], points=points)
        if per_run:
            entry["per_run"] = [{"session": sid, "seed": seed, "curve": c} for sid, seed, c in runs]
        out["algorithms"][alg] = entry
    return out


@router.get("/{experiment_id}/export", response_class=StreamingResponse, responses=CSV)
def export_experiment(
    exp: ExperimentDep,
    repo: RepoDep,
    algorithm: Annotated[str | None, Query(max_length=100, description="only this algorithm's runs")] = None,
) -> StreamingResponse:
    """Every run's curve as CSV (or every run of one ``algorithm``): algorithm, session, seed, source, then
    every hyperparameter of the runs (one column each, empty where an algorithm has no such setting), l,
    interaction_time, return."""
    if algorithm is not None and algorithm not in exp.algorithms:
        invalid_query(f"algorithm: one of the experiment's {exp.algorithms}, got {algorithm!r}")
    sessions = [
        s
        for s in repo.list_sessions(experiment_id=exp.id, limit=10_000)
        if algorithm is None or s.algorithm == algorithm
    ]
    settings = sorted({k for s in sessions for k in s.config if k != "rig"})

    def cell(value: object) -> str:
        text = "" if value is None else json.dumps(value) if isinstance(value, list | dict) else str(value)
        return '"' + text.replace('"', '""') + '"' if any(c in text for c in ',"\n') else text

    def rows() -> Iterator[str]:
        yield (
            ",".join(["algorithm", "session", "seed", "source", *settings, "l", "interaction_time", "return"])
            + "\n"
        )
        for s in sessions:
            config = ",".join(cell(s.config.get(k)) for k in settings)
            for point in repo.curve(s.id):
                yield (
                    f"{s.algorithm},{s.id},{s.seed},{s.source},{config},"
                    f"{point['l']},{point['interaction_time']!r},{point['return']!r}\n"
                )

    return StreamingResponse(
        rows(),
        media_type="text/csv",
        headers={
            "Content-Disposition": f'attachment; filename="experiment-{exp.id}{"-" + algorithm if algorithm else ""}.csv"'
        },
    )

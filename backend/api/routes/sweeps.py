"""Sweeps: a grid or random search over one algorithm's hyperparameters on one plant, each point an
experiment of R runs, ranked by a metric with 95% CIs (``backend.services.sweeps``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Query

from backend.api.deps import LabDep, SettingsDep, SweepDep
from backend.api.errors import invalid, invalid_query
from backend.api.routes.experiments import start_experiment
from backend.api.routes.sessions import resolve_config
from backend.api.schemas import ExperimentCreate, SweepCreate, SweepOut, SweepPointOut, SweepScoreOut
from backend.services import plant_identity, sweeps
from backend.services.budget import queue_refusal
from backend.services.reference import reference
from backend.services.sweep_importance import importance
from backend.state import LabState
from storage import SweepRecord

router = APIRouter(prefix="/sweeps", tags=["sweeps"])


def _label(params: dict[str, object]) -> str:
    return ", ".join(f"{k}={v}" for k, v in params.items())


@router.post("", status_code=201, response_model=SweepOut)
def create_sweep(body: SweepCreate, lab: LabDep, settings: SettingsDep) -> SweepOut:
    """Every point's experiment is created and queued; all settings are checked before anything is stored."""
    try:
        settings_of_points = sweeps.expand(body.space, body.method, samples=body.samples, seed=body.seed)
    except sweeps.SweepError as exc:
        invalid((exc.field,) if exc.field != "space" else ("space",), str(exc))
    shared = set(body.params) & set(body.space)
    if shared:
        invalid(("params",), f"params: {sorted(shared)} are swept; leave them out of params")
    if body.metric == "time_to_5" and reference(body.plant, settings.data_dir)["mean_return"] is None:
        invalid(("metric",), f"metric time_to_5: the {body.plant} has no near-optimal reference")
    sessions, most = len(settings_of_points) * body.runs, settings.max_sweep_sessions
    if sessions > most:
        invalid(
            ("runs",),
            f"{len(settings_of_points)} points × {body.runs} runs: at most {most} sessions a sweep "
            "(ERLAB_MAX_SWEEP_SESSIONS)",
        )
    refused = queue_refusal(lab.pool.queued(), sessions, limit=settings.max_queued_sessions)
    if refused is not None:
        invalid(("runs",), refused)
    for point in settings_of_points:  # 422 naming the field, before anything is stored
        resolve_config(body.plant, body.algorithm, {**body.params, **point}, body.trajectories, lab.settings)
    points = []
    for point in settings_of_points:
        experiment = ExperimentCreate(
            name=f"{body.name}: {_label(point)}",
            plant=body.plant,
            algorithms=[body.algorithm],
            runs=body.runs,
            params={**body.params, **point},
            trajectories=body.trajectories,
            seed=body.seed,
        )
        points.append({"params": point, "experiment": start_experiment(lab, experiment)})
    spec = body.model_dump(exclude={"name", "plant", "algorithm"})
    sweep_id = lab.repo.create_sweep(
        name=body.name,
        plant=body.plant,
        algorithm=body.algorithm,
        spec=spec,
        points=points,
        plant_identity=plant_identity.identity(body.plant),
    )
    return _out(lab, lab.repo.get_sweep(sweep_id), body.metric, settings.data_dir)


@router.get("", response_model=list[SweepOut])
def list_sweeps(
    lab: LabDep,
    settings: SettingsDep,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
) -> list[SweepOut]:
    return [
        _out(lab, s, s.spec.get("metric", "final"), settings.data_dir)
        for s in lab.repo.list_sweeps(offset=offset, limit=limit)
    ]


@router.get("/{sweep_id}", response_model=SweepOut)
def get_sweep(
    sweep: SweepDep,
    lab: LabDep,
    settings: SettingsDep,
    metric: Annotated[sweeps.Metric | None, Query(description="rank by another metric")] = None,
) -> SweepOut:
    """The points with their progress and scores, and the ranking (by the sweep's metric unless told)."""
    chosen = metric or sweep.spec.get("metric", "final")
    if chosen == "time_to_5" and reference(sweep.plant, settings.data_dir)["mean_return"] is None:
        invalid_query(f"metric time_to_5: the {sweep.plant} has no near-optimal reference")
    return _out(lab, sweep, chosen, settings.data_dir)


def _out(lab: LabState, sweep: SweepRecord, metric: sweeps.Metric, data_dir: Path) -> SweepOut:
    repo = lab.repo
    ref = reference(sweep.plant, data_dir)["mean_return"] if metric == "time_to_5" else None
    points, scores, total, finished = [], [], 0, 0
    for index, point in enumerate(sweep.points):
        runs = repo.list_sessions(experiment_id=point["experiment"], limit=10_000)
        done = [s for s in runs if s.status == "finished"]
        score = sweeps.score([repo.curve(s.id) for s in done], metric, ref)
        scores.append(score)
        total += len(runs)
        finished += len(done)
        points.append(
            SweepPointOut(
                index=index,
                params=point["params"],
                experiment=point["experiment"],
                sessions=len(runs),
                finished=len(done),
                failed=sum(s.status == "failed" for s in runs),
                score=SweepScoreOut(value=score.value, ci_low=score.low, ci_high=score.high, runs=score.runs),
            )
        )
    return SweepOut(
        id=sweep.id,
        name=sweep.name,
        plant=sweep.plant,
        algorithm=sweep.algorithm,
        created_at=sweep.created_at,
        spec=sweep.spec,
        metric=metric,
        reference=ref,
        sessions=total,
        finished=finished,
        points=points,
        ranking=sweeps.rank(scores, metric),
        importance=importance([(p.params, p.score.value) for p in points]),
    )

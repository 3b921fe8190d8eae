"""Sessions, experiments and sweeps as objects: what a script reads of them and does with them. Each holds
the lab's latest answer about it (``refresh()`` reads it again) and reaches the lab through its ``Lab``."""

from __future__ import annotations

import io
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from erlab._errors import SessionFailedError
from erlab._table import Table

if TYPE_CHECKING:
    from erlab._client import Lab

ENDED = ("finished", "stopped", "failed")
"""A session in one of these runs no more (a stop is final)."""
RUNNING = ("queued", "running")
"""A session in one of these is on its way: ``wait()`` waits while it is."""
CHECK_EVERY = 10.0
"""Seconds a wait on a stream goes without a message before it reads the status (a message it missed)."""


class Session:
    """One learning session of the lab."""

    def __init__(self, lab: Lab, data: dict[str, Any]) -> None:
        self._lab = lab
        self.data = data
        """The lab's latest answer (``GET /api/sessions/{id}``)."""

    def __repr__(self) -> str:
        return f"Session({self.id}, {self.algorithm} on {self.plant}, seed {self.seed}, {self.status})"

    # --- what it is --------------------------------------------------------------------------------
    @property
    def id(self) -> int:
        return int(self.data["id"])

    @property
    def status(self) -> str:
        return str(self.data["status"])

    @property
    def plant(self) -> str:
        return str(self.data["plant"])

    @property
    def algorithm(self) -> str:
        return str(self.data["algorithm"])

    @property
    def seed(self) -> int:
        return int(self.data["seed"])

    @property
    def config(self) -> dict[str, Any]:
        """The full configuration it runs with (every hyperparameter)."""
        return dict(self.data["config"])

    @property
    def progress(self) -> dict[str, Any]:
        return dict(self.data["progress"])

    @property
    def error(self) -> str | None:
        return self.data.get("error")

    @property
    def name(self) -> str | None:
        return self.data.get("name")

    @property
    def tags(self) -> list[str]:
        return list(self.data.get("tags") or [])

    @property
    def notes(self) -> str:
        return str(self.data.get("notes") or "")

    @property
    def provenance(self) -> dict[str, Any]:
        """Where and on what its latest run ran (host, cores, Python, the lab's commit, the kernels) and the
        exact plant (its fingerprint and origin)."""
        return {
            **(self.data.get("placement") or {}),
            "plant_fingerprint": self.data.get("plant_fingerprint"),
            "plant_origin": self.data.get("plant_origin"),
        }

    # --- what one does with it ---------------------------------------------------------------------
    def refresh(self) -> Session:
        self.data = self._lab._http.get(f"/api/sessions/{self.id}")
        return self

    def _act(self, action: str) -> Session:
        self.data = self._lab._http.post(f"/api/sessions/{self.id}/{action}")
        return self

    def start(self) -> Session:
        return self._act("start")

    def pause(self) -> Session:
        return self._act("pause")

    def resume(self) -> Session:
        return self._act("resume")

    def stop(self) -> Session:
        """The emergency stop: final, whatever it was doing."""
        return self._act("stop")

    def delete(self) -> None:
        self._lab._http.request("DELETE", f"/api/sessions/{self.id}")

    def annotate(
        self, *, name: str | None = None, tags: list[str] | None = None, notes: str | None = None
    ) -> Session:
        """Name, tag or annotate it (given fields only; in any status)."""
        body = {k: v for k, v in (("name", name), ("tags", tags), ("notes", notes)) if v is not None}
        self.data = self._lab._http.request("PATCH", f"/api/sessions/{self.id}", body=body)
        return self

    def tag(self, *tags: str) -> Session:
        return self.annotate(tags=[*self.tags, *(t for t in tags if t not in self.tags)])

    def untag(self, *tags: str) -> Session:
        return self.annotate(tags=[t for t in self.tags if t not in tags])

    # --- following it ------------------------------------------------------------------------------
    def events(self, *, since: int = -1) -> Iterator[dict[str, Any]]:
        """Its live messages (status, trajectory, stage, evaluation, …) from its stream, until it is no
        longer queued or running."""
        for message in self._lab._http.stream(
            f"/api/sessions/{self.id}/stream?since={since}", timeout=CHECK_EVERY
        ):
            if message is None:
                if self.refresh().status not in RUNNING:
                    return
                continue
            if message.get("type") == "hello":
                self.data["status"] = message["status"]
                if message["status"] not in RUNNING:
                    return
                continue
            yield message
            if message.get("type") == "status":
                self.data["status"] = message["status"]
                if message["status"] not in RUNNING:
                    return

    def live_curve(self) -> Iterator[dict[str, Any]]:
        """Its evaluation points as they come (the stored ones first), until it ends."""
        stored = self.curve_points()
        yield from stored
        last = stored[-1]["l"] if stored else -1
        for message in self.events(since=last):
            if message.get("type") == "evaluation" and message["l"] > last:
                last = message["l"]
                yield {k: message[k] for k in ("l", "interaction_time", "return")}

    def wait(self, timeout: float | None = None) -> Session:
        """Follow its stream until it is no longer queued or running (no polling loop); the session then.
        Raises ``SessionFailedError`` with its own error when it failed, ``TimeoutError`` after ``timeout`` s."""
        deadline = None if timeout is None else time.monotonic() + timeout
        if self.refresh().status in RUNNING:
            for _ in self.events():
                if deadline is not None and time.monotonic() > deadline:
                    raise TimeoutError(f"session {self.id} still {self.status} after {timeout} s")
        self.refresh()
        if self.status == "failed":
            raise SessionFailedError(f"session {self.id} failed: {self.error}", session=self)
        return self

    # --- its data ----------------------------------------------------------------------------------
    def curve_points(self) -> list[dict[str, Any]]:
        return list(self._lab._http.get(f"/api/sessions/{self.id}/curve", compute="true"))

    def curve(self) -> Table:
        """Its learning curve: ``l``, ``interaction_time``, ``return`` (the greedy policy's average over X0),
        ``updates`` and ``wall`` (compute seconds) by then."""
        return Table.of_rows(self.curve_points(), ("l", "interaction_time", "return", "updates", "wall"))

    def evaluations(self) -> list[dict[str, Any]]:
        """Every evaluation with each start state's return."""
        return list(self._lab._http.get(f"/api/sessions/{self.id}/evaluations"))

    def metrics(self) -> Table:
        """Every series its learning stages reported (the learner's own scalars, ε, replay size), long form:
        ``name``, ``l``, ``interaction_time``, ``value``."""
        answer = self._lab._http.get(f"/api/sessions/{self.id}/metrics")
        rows = [
            {"name": name, "l": l, "interaction_time": t, "value": v}
            for name, s in answer["series"].items()
            for l, t, v in zip(s["l"], s["interaction_time"], s["value"], strict=True)
        ]
        return Table.of_rows(rows, ("name", "l", "interaction_time", "value"))

    def trajectories(self) -> Table:
        """Every stored trajectory: ``l``, ``first_k``, ``length``, ``outcome``, ``fault``, ``learned_from``."""
        rows = self._lab._http.get(f"/api/sessions/{self.id}/trajectories")
        return Table.of_rows(rows, ("l", "first_k", "length", "outcome", "fault", "learned_from"))

    def samples(self) -> dict[str, np.ndarray]:
        """Every stored sample (k, l, τ, x, u, x′, r, …) as arrays, through the NPZ export."""
        blob = self._lab._http.get(f"/api/sessions/{self.id}/export", format="npz", what="samples")
        with np.load(io.BytesIO(blob)) as npz:
            return {name: npz[name] for name in npz.files}

    def trajectory(self, l: int) -> dict[str, Any]:
        """Trajectory l in full: states, actions as applied, rewards, outcome, a rig's timing."""
        return dict(self._lab._http.get(f"/api/sessions/{self.id}/trajectories/{int(l)}"))

    def sample_page(
        self, *, offset: int = 0, limit: int = 10_000, every: int = 1, fields: str | None = None
    ) -> dict[str, Any]:
        """A page of its stored samples (``every``-th from ``offset``; ``fields`` e.g. ``"x,r"``)."""
        return dict(
            self._lab._http.get(
                f"/api/sessions/{self.id}/samples", offset=offset, limit=limit, every=every, fields=fields
            )
        )

    def policy(
        self,
        *,
        resolution: int = 50,
        dims: tuple[int, int] | None = None,
        fixed: list[float] | None = None,
        l: int | None = None,
    ) -> dict[str, Any]:
        """Its greedy action and max-Q on a grid over two state dimensions (the snapshot at l, or the latest)."""
        return dict(
            self._lab._http.get(
                f"/api/sessions/{self.id}/policy",
                resolution=resolution,
                dims=None if dims is None else f"{dims[0]},{dims[1]}",
                fixed=None if fixed is None else ",".join(repr(float(v)) for v in fixed),
                l=l,
            )
        )

    def rollout(self, start: list[float], *, seconds: float = 3.0, l: int | None = None) -> dict[str, Any]:
        """Its greedy policy from ``start`` on the simulator: t, states, actions, rewards, the return."""
        return dict(
            self._lab._http.get(
                f"/api/sessions/{self.id}/rollout",
                start=",".join(repr(float(v)) for v in start),
                seconds=seconds,
                l=l,
            )
        )

    def lifecycle(self) -> list[dict[str, Any]]:
        """Its lifecycle log: status changes, run epochs, placements, resumes."""
        return list(self._lab._http.get(f"/api/sessions/{self.id}/events", limit=1000))


class Experiment:
    """Runs of several algorithms over seeds on one plant."""

    def __init__(self, lab: Lab, data: dict[str, Any]) -> None:
        self._lab = lab
        self.data = data

    def __repr__(self) -> str:
        return f"Experiment({self.id}, {self.name!r}, {len(self.data.get('sessions', []))} sessions)"

    @property
    def id(self) -> int:
        return int(self.data["id"])

    @property
    def name(self) -> str:
        return str(self.data["name"])

    @property
    def sessions(self) -> list[Session]:
        return [Session(self._lab, s) for s in self.data.get("sessions", [])]

    def refresh(self) -> Experiment:
        self.data = self._lab._http.get(f"/api/experiments/{self.id}")
        return self

    def _act(self, action: str) -> dict[str, Any]:
        answer: dict[str, Any] = self._lab._http.post(f"/api/experiments/{self.id}/{action}")
        self.refresh()
        return answer

    def start(self) -> dict[str, Any]:
        return self._act("start")

    def pause(self) -> dict[str, Any]:
        return self._act("pause")

    def resume(self) -> dict[str, Any]:
        return self._act("resume")

    def stop(self) -> dict[str, Any]:
        return self._act("stop")

    def wait(self, timeout: float | None = None) -> Experiment:
        """Every session followed to its end (each by its stream); raises ``SessionFailedError`` for the first
        that failed."""
        deadline = None if timeout is None else time.monotonic() + timeout
        for session in self.refresh().sessions:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            session.wait(timeout=left)
        return self.refresh()

    def aggregates(self, *, per_run: bool = False) -> dict[str, Any]:
        """The lab's answer as it is: per algorithm its grid, mean, CI, min/max (and each run's curve)."""
        return dict(
            self._lab._http.get(f"/api/experiments/{self.id}/curves", per_run="true" if per_run else None)
        )

    def curves(self) -> Table:
        """Each algorithm's mean curve with its 95% CI and min/max over the runs, long form: ``algorithm``,
        ``interaction_time``, ``mean``, ``ci_low``, ``ci_high``, ``min``, ``max``, ``runs``."""
        answer = self._lab._http.get(f"/api/experiments/{self.id}/curves")
        rows = [
            {
                "algorithm": algorithm,
                "interaction_time": t,
                "mean": entry["mean"][i],
                "ci_low": entry["ci_low"][i],
                "ci_high": entry["ci_high"][i],
                "min": entry["min"][i],
                "max": entry["max"][i],
                "runs": entry["runs"],
            }
            for algorithm, entry in answer["algorithms"].items()
            for i, t in enumerate(entry["time"])
        ]
        return Table.of_rows(
            rows, ("algorithm", "interaction_time", "mean", "ci_low", "ci_high", "min", "max", "runs")
        )

    def runs(self) -> Table:
        """Every run's curve, long form: ``session``, ``algorithm``, ``seed``, ``l``, ``interaction_time``,
        ``return``."""
        answer = self._lab._http.get(f"/api/experiments/{self.id}/curves", per_run="true")
        rows = [
            {"session": run["session"], "algorithm": algorithm, "seed": run["seed"], **point}
            for algorithm, entry in answer["algorithms"].items()
            for run in entry.get("per_run", [])
            for point in run["curve"]
        ]
        return Table.of_rows(rows, ("session", "algorithm", "seed", "l", "interaction_time", "return"))


class Sweep:
    """A hyperparameter search: each point an experiment, ranked by a metric with 95% CIs."""

    def __init__(self, lab: Lab, data: dict[str, Any]) -> None:
        self._lab = lab
        self.data = data

    def __repr__(self) -> str:
        return f"Sweep({self.id}, {self.data.get('name')!r}, {len(self.data.get('points', []))} points)"

    @property
    def id(self) -> int:
        return int(self.data["id"])

    def refresh(self, *, metric: str | None = None) -> Sweep:
        self.data = self._lab._http.get(f"/api/sweeps/{self.id}", metric=metric)
        return self

    def wait(self, timeout: float | None = None) -> Sweep:
        deadline = None if timeout is None else time.monotonic() + timeout
        for point in self.refresh().data["points"]:
            left = None if deadline is None else max(0.0, deadline - time.monotonic())
            self._lab.experiment(point["experiment"]).wait(timeout=left)
        return self.refresh()

    def points(self) -> Table:
        """Each point's settings (a column each), score with its CI, and runs, in the lab's ranking order
        (``rank`` 0 is the best)."""
        data = self.data
        rank = {index: r for r, index in enumerate(data["ranking"])}
        rows = [
            {
                "rank": rank.get(p["index"]),
                "experiment": p["experiment"],
                **{f"params.{k}": v for k, v in p["params"].items()},
                "score": p["score"].get("value"),
                "ci_low": p["score"].get("ci_low"),
                "ci_high": p["score"].get("ci_high"),
                "runs": p["score"].get("runs"),
            }
            for p in data["points"]
        ]
        rows.sort(key=lambda r: (r["rank"] is None, r["rank"]))
        columns = list(dict.fromkeys(k for r in rows for k in r))
        return Table.of_rows(rows, columns)

    def best(self) -> dict[str, Any]:
        """The best-ranked point: its ``params``, ``experiment`` and ``score``."""
        return dict(self.data["points"][self.data["ranking"][0]])

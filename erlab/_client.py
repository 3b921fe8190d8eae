"""``Lab``: a running ER Lab as a Python object — its sessions, experiments, sweeps, plants, algorithms and
rigs — over its REST API and event streams (nothing of the lab's own code runs in the script)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import Any

from erlab._http import DEFAULT_URL, Transport
from erlab._objects import Experiment, Session, Sweep
from erlab._table import Table

PAGE = 500
"""Sessions read a request when ``Lab.sessions`` is iterated (the API's page is at most 1 000)."""
SUMMARY = ("id", "name", "plant", "algorithm", "seed", "status", "experiment_id", "created_at", "finished_at")


class SessionQuery:
    """Sessions that pass filters, read lazily a page at a time as they are iterated (thousands are fine):
    ``for s in lab.sessions(...)``, ``.count()``, ``.to_frame()``."""

    def __init__(self, lab: Lab, params: dict[str, Any], page: int) -> None:
        self._lab, self._params, self._page = lab, params, page

    def _pages(self) -> Iterator[dict[str, Any]]:
        offset = 0
        while True:
            answer = self._lab._http.get("/api/sessions", **self._params, offset=offset, limit=self._page)
            yield answer
            offset += len(answer["items"])
            if not answer["items"] or offset >= answer["total"]:
                return

    def __iter__(self) -> Iterator[Session]:
        for page in self._pages():
            for item in page["items"]:
                yield Session(self._lab, item)

    def count(self) -> int:
        """How many sessions pass (one request)."""
        return int(self._lab._http.get("/api/sessions", **self._params, limit=1)["total"])

    def table(self) -> Table:
        """One row per session: its summary, progress and every setting (``config.<name>``)."""
        rows = []
        for s in self:
            d = s.data
            rows.append(
                {
                    **{k: d.get(k) for k in SUMMARY},
                    "tags": ",".join(d.get("tags") or []),
                    **{f"progress.{k}": v for k, v in d["progress"].items() if not isinstance(v, dict)},
                    **{f"config.{k}": v for k, v in d["config"].items() if not isinstance(v, dict | list)},
                }
            )
        columns = list(dict.fromkeys(k for r in rows for k in r)) or list(SUMMARY)
        return Table.of_rows(rows, columns)

    def to_frame(self) -> Any:
        return self.table().to_frame()


class Lab:
    """A running lab. ``token`` defaults to ``ERLAB_TOKEN``, then to the login URL a local lab wrote in its
    data dir. ``timeout`` is per request (long runs are followed by streams, not held requests)."""

    def __init__(self, url: str = DEFAULT_URL, token: str | None = None, *, timeout: float = 60.0) -> None:
        self._http = Transport(url, token, timeout=timeout)
        self.url = self._http.url
        self.token = self._http.token

    def __enter__(self) -> Lab:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def close(self) -> None:
        self._http.close()

    def __repr__(self) -> str:
        return f"Lab({self.url!r})"

    # --- the lab itself ----------------------------------------------------------------------------
    def health(self) -> dict[str, Any]:
        return dict(self._http.get("/api/health"))

    def plants(self) -> Table:
        """Every registered plant (its name, title, kind, origin, version, fingerprint, Ts, γ, T), then the
        rigs online (kind ``rig``); ``.records`` holds each whole spec."""
        answer = list(self._http.get("/api/plants"))
        columns = (
            "name",
            "title",
            "kind",
            "rig",
            "origin",
            "version",
            "fingerprint",
            "ts",
            "gamma",
            "trial_steps",
        )
        rows = [{**p, "origin": (p.get("origin") or {}).get("kind")} for p in answer]
        return Table({c: [r.get(c) for r in rows] for c in columns}, records=answer)

    def plant(self, name: str) -> dict[str, Any]:
        return dict(self._http.get(f"/api/plants/{name}"))

    def reference(self, plant: str) -> dict[str, Any]:
        """The plant's near-optimal average return over its X0, where tractable (``mean_return`` None else)."""
        return dict(self._http.get(f"/api/plants/{plant}/reference"))

    def algorithms(self) -> Table:
        """Every registered algorithm: name, summary, origin, installed; ``.records`` holds each whole, its
        hyperparameters per plant (type, range, default, doc) among them."""
        answer = list(self._http.get("/api/algorithms"))
        rows = [{**a, "origin": (a.get("origin") or {}).get("kind")} for a in answer]
        return Table(
            {c: [r.get(c) for r in rows] for c in ("name", "summary", "origin", "installed")}, records=answer
        )

    def rigs(self) -> Table:
        """Every rig the lab has seen: its id (``rig``), plant, online, valid, conflict and problem; ``.records``
        holds each whole (its last state, its stop's acknowledgement)."""
        answer = list(self._http.get("/api/rigs"))
        columns = ("rig", "plant", "online", "valid", "conflict", "problem")
        return Table({c: [r.get(c) for r in answer] for c in columns}, records=answer)

    # --- sessions ----------------------------------------------------------------------------------
    def session(self, session_id: int) -> Session:
        return Session(self, self._http.get(f"/api/sessions/{int(session_id)}"))

    def create_session(
        self,
        plant: str,
        algorithm: str,
        *,
        params: dict[str, Any] | None = None,
        seed: int = 0,
        trajectories: int | None = None,
        source: str | dict[str, Any] | None = None,
        start: bool = False,
    ) -> Session:
        """A new session (``InvalidError`` names any setting that is wrong); ``start=True`` queues it at once."""
        body: dict[str, Any] = {"plant": plant, "algorithm": algorithm, "params": params or {}, "seed": seed}
        if trajectories is not None:
            body["trajectories"] = trajectories
        if source is not None:
            body["source"] = source
        session = Session(self, self._http.post("/api/sessions", body))
        return session.start() if start else session

    def sessions(
        self,
        *,
        where: str | Sequence[str] = (),
        plant: str | None = None,
        algorithm: str | None = None,
        status: str | None = None,
        experiment: int | None = None,
        tag: str | None = None,
        ids: Sequence[int] | None = None,
        sort: str | None = None,
        descending: bool = False,
        page: int = PAGE,
    ) -> SessionQuery:
        """Sessions that pass the filters, evaluated on the lab: ``where`` holds words and conditions on
        settings and results — ``"alpha>=0.1"``, ``"final_return>-1500"``, ``"best_return<=-800"``,
        ``"N=10"``, words found in names, tags and notes — as the run table's search takes them; ``sort``
        a column or ``setting.<name>``."""
        words = where.split() if isinstance(where, str) else list(where)
        params = {
            "q": " ".join(words) or None,
            "plant": plant,
            "algorithm": algorithm,
            "status": status,
            "experiment": experiment,
            "tag": tag,
            "ids": None if ids is None else ",".join(str(int(i)) for i in ids),
            "sort": sort,
            "dir": "desc" if descending else "asc",
        }
        return SessionQuery(self, {k: v for k, v in params.items() if v is not None}, page)

    def act(self, ids: Sequence[int], action: str, *, tag: str | None = None) -> dict[str, Any]:
        """One action on many sessions (``start``, ``pause``, ``resume``, ``stop``, ``delete``, ``tag``,
        ``untag``): what changed, and what was skipped with why."""
        body: dict[str, Any] = {"ids": [int(i) for i in ids], "action": action}
        if tag is not None:
            body["tag"] = tag
        return dict(self._http.post("/api/session-actions", body))

    # --- experiments and sweeps --------------------------------------------------------------------
    def experiment(self, experiment_id: int) -> Experiment:
        return Experiment(self, self._http.get(f"/api/experiments/{int(experiment_id)}"))

    def experiments(self, *, offset: int = 0, limit: int = 100) -> list[dict[str, Any]]:
        return list(self._http.get("/api/experiments", offset=offset, limit=limit))

    def create_experiment(
        self,
        name: str,
        plant: str,
        algorithms: Sequence[str],
        *,
        runs: int,
        params: dict[str, Any] | None = None,
        trajectories: int | None = None,
        seed: int = 0,
        start: bool = True,
        source: str | dict[str, Any] | None = None,
    ) -> Experiment:
        """``runs`` seeds (seed, seed + 1, …) of each algorithm on the plant; queued at once unless
        ``start=False``."""
        body: dict[str, Any] = {
            "name": name,
            "plant": plant,
            "algorithms": list(algorithms),
            "runs": runs,
            "params": params or {},
            "seed": seed,
            "start": start,
        }
        if trajectories is not None:
            body["trajectories"] = trajectories
        if source is not None:
            body["source"] = source
        return Experiment(self, self._http.post("/api/experiments", body))

    def sweep(self, sweep_id: int, *, metric: str | None = None) -> Sweep:
        return Sweep(self, self._http.get(f"/api/sweeps/{int(sweep_id)}", metric=metric))

    def sweeps(self, *, offset: int = 0, limit: int = 20) -> list[Sweep]:
        return [Sweep(self, s) for s in self._http.get("/api/sweeps", offset=offset, limit=limit)]

    def create_sweep(
        self,
        name: str,
        plant: str,
        algorithm: str,
        space: dict[str, Any],
        *,
        runs: int = 3,
        method: str = "grid",
        samples: int | None = None,
        metric: str = "final",
        params: dict[str, Any] | None = None,
        trajectories: int | None = None,
        seed: int = 0,
    ) -> Sweep:
        """Each point of ``space`` (a list of values per setting, or ``{low, high, log?, integer?}`` for a
        random search) an experiment of ``runs`` runs, ranked by ``metric``."""
        body: dict[str, Any] = {
            "name": name,
            "plant": plant,
            "algorithm": algorithm,
            "space": space,
            "runs": runs,
            "method": method,
            "metric": metric,
            "params": params or {},
            "seed": seed,
        }
        if samples is not None:
            body["samples"] = samples
        if trajectories is not None:
            body["trajectories"] = trajectories
        return Sweep(self, self._http.post("/api/sweeps", body))

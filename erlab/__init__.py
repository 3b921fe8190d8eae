"""ER Lab from Python: ``erlab.Lab`` drives a running lab over its REST API and event streams.

    import erlab

    lab = erlab.Lab("http://127.0.0.1:8000")            # token: ERLAB_TOKEN, or a local lab's login file
    exp = lab.create_experiment("er vs q", "pendulum", ["er-q-samples", "q-lambda"], runs=3, trajectories=40)
    exp.wait()                                           # follows the lab's streams, no polling loop
    curves = exp.curves().to_frame()                     # mean, 95% CI, min/max per algorithm (pandas)
    good = lab.sessions(where="alpha>=0.1 final_return>-1500").to_frame()

Errors are typed (``NotFoundError``, ``ConflictError``, ``InvalidError``, ``UnauthorizedError``, ``UnreachableError``, ``BusyError``,
``StorageFullError``, ``SessionFailedError``; all ``LabError``) and carry the lab's own message. Plug-ins (plants,
learners) register through the ``plants`` and ``learners`` registries: docs/plugins.md.
"""

from erlab._client import Lab, SessionQuery
from erlab._errors import (
    BusyError,
    ConflictError,
    InvalidError,
    LabError,
    NotFoundError,
    SessionFailedError,
    StorageFullError,
    UnauthorizedError,
    UnreachableError,
)
from erlab._objects import Experiment, Session, Sweep
from erlab._table import Table

__all__ = [
    "BusyError",
    "ConflictError",
    "Experiment",
    "InvalidError",
    "Lab",
    "LabError",
    "NotFoundError",
    "Session",
    "SessionFailedError",
    "SessionQuery",
    "StorageFullError",
    "Sweep",
    "Table",
    "UnauthorizedError",
    "UnreachableError",
]

"""The learner registry: every algorithm the lab runs, the built-ins and a user's own, through one record.

An ``Algorithm`` says everything the lab needs of an algorithm: its name and summary, its hyperparameter
dataclass (``learners.hp`` fields, each with its doc and range), how to build its learner from a stored
configuration (``build``), what its θ stands for (``q_function``), whether it chooses its own actions,
what compiled code it runs on (``provenance``) and, where a dependency is optional, whether it is installed
and how to install it. The built-ins (``learners/_builtin_algorithms.py``) register through it as a
plug-in does:

- ``learners.register_algorithm(Algorithm(...))`` from Python;
- Python entry points of group ``erlab.learners`` naming an ``Algorithm``, a function that registers, or a
  module with ``register_learners()``;
- ``ERLAB_PLUGINS=mod1,mod2``: modules whose ``register_learners()`` is called (inherited by spawned workers
  and passed to Ray actors, as for plants).

What fails to load is listed (``failures``), what is malformed refused with the reason.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
from numpy.typing import NDArray

from learners.hp import Session
from plants._plugin_loading import BUILT_IN, LoadFailure, Origin, PluginLoading

if TYPE_CHECKING:
    from learners.memory import SampleMemory
    from learners.qfunction import QFunction
    from plants.spec import PlantSpec

FloatArray = NDArray[np.float64]
ENTRY_POINT_GROUP = "erlab.learners"


class Learner(Protocol):
    """What the loop asks of a learner (``learners/loop.py``)."""

    online: bool
    """True: ``observe`` learns from every sample during the trial; False: it learns at the trial's end."""

    theta: FloatArray
    """What a snapshot stores and ``q_function`` reads (any float64 array; a resume sets it)."""

    def begin_trajectory(self) -> None: ...

    def observe(self, *args: Any, **kwargs: Any) -> None:
        """One sample, for an online learner's update: ``(x, a, r, x_next, a_next, terminal,
        explored_next, applied=u)`` — the state, the action's index, the reward, the next state, the next
        action's index, whether x_next ended the trial, whether the next action was exploratory, and the
        action as applied."""
        ...

    def end_trajectory(self, memory: SampleMemory, rng: np.random.Generator) -> dict[str, float]:
        """The trial's learning stage; every scalar it returns is stored as a named series (``updates``
        counts the updates)."""
        ...


@dataclass(frozen=True)
class BuildContext:
    """What ``Algorithm.build`` gets to make a learner."""

    algorithm: str
    cfg: Session
    spec: PlantSpec
    q: QFunction
    """The representation θ stands for (``Algorithm.q_function``'s)."""
    memory: SampleMemory
    """The sample database D (a learner that keeps a buffer of its own reads it)."""
    seed: int
    progress: Callable[[float], None] | None = None
    """Called with the fraction done during a long learning stage."""


def _numba_version() -> str:
    try:
        return f"numba {version('numba')}"
    except PackageNotFoundError:
        return "numba not installed"


def _default_q_function(spec: PlantSpec, config: Mapping[str, Any]) -> QFunction:
    from learners.rbf import Approximator, RBFGrid

    points = config.get("rbf_points")
    grid = RBFGrid.for_spec(
        spec, None if points is None else tuple(points), circular=bool(config.get("circular_features", False))
    )
    return Approximator(grid, spec.n_actions)


@dataclass(frozen=True, kw_only=True)
class Algorithm:
    """One algorithm of the lab (see the module docstring)."""

    name: str
    summary: str
    config: type[Session]
    """Its hyperparameters: a dataclass of ``learners.hp`` fields (``Session``'s among them)."""
    build: Callable[[BuildContext], Learner]
    q_function: Callable[[PlantSpec, Mapping[str, Any]], QFunction] = _default_q_function
    """The object that reads θ for a plant and a (stored) configuration: normalized RBFs by default."""
    acts: bool = False
    """True where the learner chooses each action itself (``act(x) -> (u, index)`` and ``exploration()``);
    False: the lab's explorer does, from the Q-values (ε-greedy, softmax)."""
    provenance: Callable[[Mapping[str, Any], PlantSpec], str] = field(default=lambda _c, _s: _numba_version())
    """A short description of the code its learning runs on here (a session's provenance)."""
    available: Callable[[], bool] = field(default=lambda: True)
    install: str | None = None
    """How to install what it needs, said when it is not ``available``."""
    check: Callable[[Session], None] | None = None
    """Checks of its configuration beyond the fields' own (raise ``ConfigError``)."""
    origin: Origin = BUILT_IN


class AlgorithmError(ValueError):
    """An algorithm that cannot be registered, with the reason."""


class AlgorithmRegistry(PluginLoading):
    """Name → ``Algorithm``: the built-ins first, then the entry points and ``ERLAB_PLUGINS`` modules."""

    group = ENTRY_POINT_GROUP
    hook = "register_learners"
    refusal = AlgorithmError

    def __init__(self) -> None:
        super().__init__()
        self._entries: dict[str, Algorithm] = {}
        self._loaded = False
        self._builtins: Callable[[], None] | None = None

    def set_builtins(self, load: Callable[[], None]) -> None:
        self._builtins = load

    def register(self, algorithm: Algorithm) -> Algorithm:
        """Register an algorithm; refused (``AlgorithmError``) when malformed or its name is taken."""
        self._ensure_loaded()
        if not isinstance(algorithm, Algorithm):
            raise AlgorithmError(f"{algorithm!r}: register an Algorithm record")
        name = algorithm.name
        if not isinstance(name, str) or not name or len(name) > 64 or not name.replace("-", "").isalnum():
            raise AlgorithmError(f"algorithm name {name!r}: 1 to 64 letters, digits or '-'")
        if not (dataclasses.is_dataclass(algorithm.config) and issubclass(algorithm.config, Session)):
            raise AlgorithmError(f"{name}: config must be a dataclass derived from learners.hp.Session")
        try:
            algorithm.config()
        except Exception as exc:
            raise AlgorithmError(f"{name}: its config has no defaults for every field: {exc}") from None
        if not callable(algorithm.build) or not callable(algorithm.q_function):
            raise AlgorithmError(f"{name}: build and q_function must be callables")
        if (
            self._loading is not None
            and algorithm.origin.kind == "built-in"
            and self._loading.kind != "built-in"
        ):
            algorithm = dataclasses.replace(algorithm, origin=self._loading)
        with self._lock:
            held = self._entries.get(name)
            if held is not None and held is not algorithm:
                raise AlgorithmError(
                    f"algorithm name {name!r} is taken by the {held.origin.kind} algorithm from {held.origin.name}"
                )
            self._entries[name] = algorithm
        return algorithm

    # --- loading -----------------------------------------------------------------------------------
    def _ensure_loaded(self) -> None:
        if self._loaded:
            return
        with self._lock:
            if self._loaded:
                return
            self._loaded = True
            if self._builtins is None and self is ALGORITHM_REGISTRY:
                import learners._builtin_algorithms  # noqa: F401  (it sets the built-ins)
            if self._builtins is not None:
                self._builtins()
            self._load_plugins()

    def _load_plugins(self) -> None:
        self._load_entry_points()
        self._load_env_modules(list_import_failures=False)  # the plant registry lists those

    def _adopt_object(self, loaded: Any, origin: Origin) -> bool:
        """An entry point that names an ``Algorithm`` registers it, as from its distribution."""
        if isinstance(loaded, Algorithm):
            self.register(dataclasses.replace(loaded, origin=origin))
            return True
        return False

    # --- reading -----------------------------------------------------------------------------------
    def get(self, name: str) -> Algorithm:
        self._ensure_loaded()
        with self._lock:
            found = self._entries.get(name) if isinstance(name, str) else None
            if found is None:
                raise AlgorithmError(f"unknown algorithm {name!r}; allowed: {list(self._entries)}")
            return found

    def names(self) -> tuple[str, ...]:
        self._ensure_loaded()
        with self._lock:
            return tuple(self._entries)

    def entries(self) -> list[Algorithm]:
        self._ensure_loaded()
        with self._lock:
            return list(self._entries.values())

    def failures(self) -> list[LoadFailure]:
        self._ensure_loaded()
        with self._lock:
            return list(self._failures.values())


ALGORITHM_REGISTRY = AlgorithmRegistry()


class AlgorithmsView(Mapping[str, Algorithm]):
    """The registry as a read-only mapping, name → ``Algorithm`` (``learners.ALGORITHMS``)."""

    def __getitem__(self, name: str) -> Algorithm:
        try:
            return ALGORITHM_REGISTRY.get(name)
        except AlgorithmError:
            raise KeyError(name) from None

    def __iter__(self) -> Iterator[str]:
        return iter(ALGORITHM_REGISTRY.names())

    def __len__(self) -> int:
        return len(ALGORITHM_REGISTRY.names())

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in ALGORITHM_REGISTRY.names()


def register_algorithm(algorithm: Algorithm) -> Algorithm:
    return ALGORITHM_REGISTRY.register(algorithm)

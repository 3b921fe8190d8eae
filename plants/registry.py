"""The plant registry: one table of every plant the lab can run, filled the same way in every process.

Three ways in, and the built-ins use the first:

- ``plants.register(EnvClass)`` from Python — a ``gymnasium.Env`` subclass with a ``spec_`` (``PlantSpec``);
  the built-ins register this way, and so does a plug-in's module;
- Python entry points of group ``erlab.plants`` (an installed package): each names a class to register, a
  function that registers, or a module that registers on import;
- ``ERLAB_PLUGINS=mod1,mod2``: modules imported at start (a local module on ``PYTHONPATH``);
- plant files (TOML, ``plants/_plant_file.py``): ``ERLAB_PLANT_PATH`` names files or folders of them; a lab
  puts its data dir's ``plants/`` there, so its workers see what ``erlab plants add`` kept.

The environment variables are inherited by spawned workers and passed to Ray actors, so a worker's
registry is the server's. What fails to load is kept as a ``LoadFailure`` (the lab starts; ``/api/plants``
and health say what failed) and what is malformed is refused with the reason (``PlantError``).

Each entry carries its *origin* (built-in, a distribution and its version, a plant file) and a
*fingerprint*: a hash of the spec and of the code that steps it, which a session records so that a resume
on changed code is refused.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import inspect
import json
import os
import re
import threading
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from plants.spec import PlantSpec

ENTRY_POINT_GROUP = "erlab.plants"
PLUGINS_ENV = "ERLAB_PLUGINS"
PLANT_PATH_ENV = "ERLAB_PLANT_PATH"
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_.-]{0,63}$")
MAX_GRID_FEATURES = 200_000
"""The most RBF centres a plant's default grid may have (the learners' own bound on θ per action)."""


class PlantError(ValueError):
    """A plant that cannot be registered or made, with the reason (a plug-in's mistake, a bad plant file)."""


@dataclass(frozen=True)
class Origin:
    """Where a plant comes from."""

    kind: str
    """'built-in', 'plugin' (an entry point or an ``ERLAB_PLUGINS`` module) or 'plant file'."""
    name: str
    """The distribution, module or file that registered it."""
    version: str
    """Its version ('' where it has none)."""

    def to_dict(self) -> dict[str, str]:
        return {"kind": self.kind, "name": self.name, "version": self.version}


@dataclass(frozen=True)
class LoadFailure:
    """A plug-in or plant file that did not load, and why."""

    source: str
    error: str

    def to_dict(self) -> dict[str, str]:
        return {"source": self.source, "error": self.error}


@dataclass(frozen=True)
class PlantEntry:
    """One registered plant: its spec, how to make it, where it is from, and its fingerprint."""

    name: str
    spec: PlantSpec
    factory: Callable[..., Any]
    """Makes a new environment: ``factory(realism=..., **physical_parameters)``."""
    origin: Origin
    fingerprint: str
    definition: Mapping[str, Any] | None = None
    """A plant file's parsed table (sent to Ray actors, which may not share the lab's disk)."""

    def identity(self) -> dict[str, Any]:
        """What a session records of its plant."""
        return {"name": self.name, "origin": self.origin.to_dict(), "fingerprint": self.fingerprint}


BUILT_IN = Origin("built-in", "erlab", "")


def _erlab_version() -> str:
    try:
        return metadata.version("erlab")
    except metadata.PackageNotFoundError:
        return ""


def spec_json(spec: PlantSpec) -> str:
    """The spec as canonical JSON (sorted keys; anything not JSON by nature as its text)."""
    return json.dumps(spec.to_dict(), sort_keys=True, default=str, allow_nan=False)


def _code_digest(obj: Any) -> bytes:
    """The bytes of the file that defines ``obj`` (its class or function), or its qualified name where
    there is no file (a class made at run time)."""
    target = obj if inspect.isclass(obj) or inspect.isfunction(obj) else type(obj)
    with contextlib.suppress(TypeError, OSError):
        source = inspect.getsourcefile(target)
        if source is not None:
            return Path(source).read_bytes()
    return f"{target.__module__}.{target.__qualname__}".encode()


def fingerprint(spec: PlantSpec, code: bytes, version: str) -> str:
    """sha256 over the spec, the code that steps the plant and its version: the same on every machine that
    runs the same plant."""
    h = hashlib.sha256()
    for part in (spec_json(spec).encode(), code, version.encode()):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


def check_spec(spec: PlantSpec) -> None:
    """Raise ``PlantError`` naming the first thing a learner could not work with."""
    name = spec.name
    if not isinstance(name, str) or not NAME_PATTERN.match(name):
        raise PlantError(
            f"plant name {name!r}: 1 to 64 letters, digits, '_', '.' or '-', starting with a letter"
        )
    sd, ad = spec.state_dim, spec.action_dim
    if sd < 1 or ad < 1:
        raise PlantError(f"{name}: needs at least one state and one action dimension")
    for what, value, size in (
        ("state_low", spec.state_low, sd),
        ("state_high", spec.state_high, sd),
        ("action_low", spec.action_low, ad),
        ("action_high", spec.action_high, ad),
    ):
        arr = np.asarray(value)
        if arr.shape != (size,):
            raise PlantError(f"{name}: {what} has shape {arr.shape}, expected ({size},)")
        if not np.all(np.isfinite(arr)):
            raise PlantError(
                f"{name}: {what} is not finite ({arr.tolist()}); declare finite bounds (a plant file's "
                "[state] low/high) where the space has none"
            )
    if len(spec.state_units) != sd or len(spec.wraps) != sd:
        raise PlantError(f"{name}: state_units and wraps need {sd} entries, one per state dimension")
    if len(spec.action_units) != ad:
        raise PlantError(f"{name}: action_units needs {ad} entries")
    if np.any(spec.state_low >= spec.state_high) or np.any(spec.action_low > spec.action_high):
        raise PlantError(f"{name}: every low bound must lie below its high bound")
    try:
        spec.validate_actions(spec.actions)
    except ValueError as exc:
        raise PlantError(f"{name}: {exc}") from None
    if not (np.isfinite(spec.ts) and spec.ts > 0):
        raise PlantError(f"{name}: ts must be a positive number of seconds, got {spec.ts}")
    if not (0.0 < spec.gamma < 1.0):
        raise PlantError(f"{name}: gamma must lie in (0, 1), got {spec.gamma}")
    if not (isinstance(spec.trial_steps, int) and 1 <= spec.trial_steps <= 100_000):
        raise PlantError(f"{name}: trial_steps must be a whole number in [1, 100000], got {spec.trial_steps}")
    points = tuple(spec.rbf_points)
    if len(points) != sd or any(not isinstance(p, int) or p < 2 for p in points):
        raise PlantError(f"{name}: rbf_points needs {sd} whole numbers ≥ 2, got {list(points)}")
    if int(np.prod(points)) > MAX_GRID_FEATURES:
        raise PlantError(f"{name}: rbf_points {list(points)} make more than {MAX_GRID_FEATURES} features")
    x0 = np.asarray(spec.x0_eval)
    if x0.ndim != 2 or x0.shape[1] != sd or x0.shape[0] < 1 or not np.all(np.isfinite(x0)):
        raise PlantError(
            f"{name}: x0_eval needs at least one finite row of {sd} values, got shape {x0.shape}"
        )
    if spec.reward_source not in ("quadratic", "env"):
        raise PlantError(f"{name}: reward_source is 'quadratic' or 'env', got {spec.reward_source!r}")
    try:
        spec_json(spec)
    except ValueError as exc:
        raise PlantError(f"{name}: the spec is not JSON: {exc}") from None


class PlantRegistry:
    """Name → ``PlantEntry``. Filled on first use with the built-ins, the entry points, ``ERLAB_PLUGINS``
    and the plant files on ``ERLAB_PLANT_PATH``; plant files are looked at again by ``refresh``."""

    def __init__(self, *, load: bool = True) -> None:
        """``load=False``: a registry of only what is registered into it (to check a plant on its own)."""
        self._entries: dict[str, PlantEntry] = {}
        self._failures: dict[str, LoadFailure] = {}
        self._loaded = not load
        self._loading: Origin | None = None
        self._files: dict[Path, tuple[float, int, str | None]] = {}
        """Each plant file seen: its mtime, its size, and the plant it registered (None: it failed)."""
        self._builtins: Callable[[], None] | None = None
        # the API reads from its thread pool while a refresh may add or drop a plant file's entry
        self._lock = threading.RLock()

    # --- registration ------------------------------------------------------------------------------
    def register(
        self,
        env: type[Any] | Callable[..., Any],
        *,
        spec: PlantSpec | None = None,
        origin: Origin | None = None,
        code: bytes | None = None,
        definition: Mapping[str, Any] | None = None,
    ) -> PlantEntry:
        """Register a plant: ``env`` a class whose instances are Gymnasium environments with the lab's reset
        (``options={"state": x}``), or a factory with ``spec`` given. Refused (``PlantError``) when the spec
        is malformed or the name is taken by another plant."""
        self._ensure_loaded()  # the built-ins first: a plug-in cannot take their names
        spec = spec if spec is not None else getattr(env, "spec_", None)
        if not isinstance(spec, PlantSpec):
            raise PlantError(
                f"{getattr(env, '__name__', env)!r}: a plant needs a PlantSpec (a class attribute spec_, "
                "or spec=...)"
            )
        check_spec(spec)
        origin = origin or self._loading or Origin("plugin", getattr(env, "__module__", "?"), "")
        version = origin.version or (_erlab_version() if origin.kind == "built-in" else "")
        origin = Origin(origin.kind, origin.name, version)
        entry = PlantEntry(
            name=spec.name,
            spec=spec,
            factory=env,
            origin=origin,
            fingerprint=fingerprint(spec, code if code is not None else _code_digest(env), version),
            definition=definition,
        )
        with self._lock:
            held = self._entries.get(spec.name)
            if held is not None and held.fingerprint != entry.fingerprint:
                raise PlantError(
                    f"plant name {spec.name!r} is taken by the {held.origin.kind} plant from {held.origin.name}"
                    + (f" {held.origin.version}" if held.origin.version else "")
                )
            self._entries[spec.name] = entry
        return entry

    @property
    def loading_origin(self) -> Origin | None:
        """The origin of the plug-in being loaded now (what its registrations are attributed to)."""
        return self._loading

    def set_builtins(self, load: Callable[[], None]) -> None:
        """The function that registers the built-ins (first, before any plug-in can take their names)."""
        self._builtins = load

    # --- loading -----------------------------------------------------------------------------------
    def _ensure_loaded(self) -> None:
        if self._loaded:
            return
        with self._lock:
            if not self._loaded:
                self._load_all()

    def _load_all(self) -> None:
        self._loaded = True
        if self._builtins is not None:
            with self._origin(BUILT_IN):
                self._builtins()
        self._load_entry_points()
        self._load_env_modules()
        self._load_plant_files()

    @contextlib.contextmanager
    def _origin(self, origin: Origin) -> Iterator[None]:
        previous, self._loading = self._loading, origin
        try:
            yield
        finally:
            self._loading = previous

    def _fail(self, source: str, exc: BaseException) -> None:
        text = str(exc) if isinstance(exc, PlantError) else f"{type(exc).__name__}: {exc}"
        self._failures[source] = LoadFailure(source, text)

    def _load_entry_points(self) -> None:
        try:
            points = metadata.entry_points(group=ENTRY_POINT_GROUP)
        except Exception as exc:  # a broken distribution's metadata must not stop the lab
            self._fail(f"entry points {ENTRY_POINT_GROUP}", exc)
            return
        for point in points:
            dist = point.dist
            origin = Origin(
                "plugin", dist.name if dist is not None else point.module, dist.version if dist else ""
            )
            source = f"entry point {point.name} = {point.value}"
            try:
                with self._origin(origin):
                    self._adopt(point.load())
            except Exception as exc:  # a plug-in's mistake is listed, never raised into the lab
                self._fail(source, exc)

    def _load_env_modules(self) -> None:
        for module_name in plugin_modules():
            try:
                module = importlib.import_module(module_name)
                version = str(getattr(module, "__version__", ""))
                with self._origin(Origin("plugin", module_name, version)):
                    hook = getattr(module, "register_plants", None)
                    if callable(hook):
                        hook()
            except Exception as exc:
                self._fail(f"{PLUGINS_ENV} module {module_name}", exc)

    def _adopt(self, loaded: Any) -> None:
        """What an entry point names: a plant class (registered), a function (called: it registers), or a
        module (its import registered)."""
        if inspect.isclass(loaded):
            self.register(loaded)
        elif inspect.ismodule(loaded):
            hook = getattr(loaded, "register_plants", None)
            if callable(hook):
                hook()
        elif callable(loaded):
            loaded()
        else:
            raise PlantError(f"names {type(loaded).__name__}, not a plant class, a function or a module")

    def _plant_files(self) -> list[Path]:
        found: list[Path] = []
        for part in os.environ.get(PLANT_PATH_ENV, "").split(os.pathsep):
            if not part:
                continue
            path = Path(part)
            if path.is_dir():
                found.extend(sorted(p for p in path.glob("*.toml") if p.is_file()))
            elif path.is_file():
                found.append(path)
        return found

    def _load_plant_files(self) -> None:
        from plants._plant_file import load_plant_file

        present = self._plant_files()
        for gone in set(self._files) - set(present):  # removed: its plant is no longer registered
            name = self._files.pop(gone)[2]
            if name is not None:
                self._entries.pop(name, None)
            self._failures.pop(f"plant file {gone}", None)
        for path in present:
            try:
                stat = path.stat()
            except OSError:
                continue
            seen = self._files.get(path)
            if seen is not None and seen[:2] == (stat.st_mtime, stat.st_size):
                continue
            if seen is not None and seen[2] is not None:
                self._entries.pop(seen[2], None)  # the file changed: its new text decides
            self._failures.pop(f"plant file {path}", None)
            try:
                entry = load_plant_file(path, registry=self)
                self._files[path] = (stat.st_mtime, stat.st_size, entry.name)
            except Exception as exc:
                self._files[path] = (stat.st_mtime, stat.st_size, None)
                self._fail(f"plant file {path}", exc)

    def refresh(self) -> None:
        """Look at the plant files again (one added by ``erlab plants add`` while the lab runs)."""
        self._ensure_loaded()
        with self._lock:
            self._load_plant_files()

    # --- reading -----------------------------------------------------------------------------------
    def names(self) -> tuple[str, ...]:
        self._ensure_loaded()
        with self._lock:
            return tuple(self._entries)

    def entry(self, name: str) -> PlantEntry:
        self._ensure_loaded()
        with self._lock:
            found = self._entries.get(name) if isinstance(name, str) else None
            if found is None and isinstance(name, str):
                self._load_plant_files()  # added since: a running lab needs no restart
                found = self._entries.get(name)
            if found is None:
                raise PlantError(f"unknown plant {name!r}; allowed: {list(self._entries)}")
            return found

    def entries(self) -> list[PlantEntry]:
        self._ensure_loaded()
        with self._lock:
            return list(self._entries.values())

    def failures(self) -> list[LoadFailure]:
        self._ensure_loaded()
        with self._lock:
            return list(self._failures.values())

    def plant_file_tables(self) -> dict[str, Mapping[str, Any]]:
        """Each plant file's parsed table by plant name (what a Ray actor registers)."""
        self._ensure_loaded()
        return {e.name: e.definition for e in self._entries.values() if e.definition is not None}


def plugin_modules() -> list[str]:
    return [m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(",") if m.strip()]


REGISTRY = PlantRegistry()


def plugin_environment() -> dict[str, str]:
    """The variables that give another process (a Ray actor) this process's registry."""
    return {key: os.environ[key] for key in (PLUGINS_ENV, PLANT_PATH_ENV) if os.environ.get(key)}


__all__ = [
    "ENTRY_POINT_GROUP",
    "PLANT_PATH_ENV",
    "PLUGINS_ENV",
    "REGISTRY",
    "LoadFailure",
    "Origin",
    "PlantEntry",
    "PlantError",
    "PlantRegistry",
    "check_spec",
    "fingerprint",
    "plugin_environment",
]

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
import inspect
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from plants._checks import MAX_GRID_FEATURES, PlantError, check_spec, spec_json
from plants._plugin_loading import BUILT_IN, PLUGINS_ENV, LoadFailure, Origin, PluginLoading
from plants.spec import PlantSpec

ENTRY_POINT_GROUP = "erlab.plants"
PLANT_PATH_ENV = "ERLAB_PLANT_PATH"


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


def _erlab_version() -> str:
    try:
        return metadata.version("erlab")
    except metadata.PackageNotFoundError:
        return ""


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


class PlantRegistry(PluginLoading):
    """Name → ``PlantEntry``. Filled on first use with the built-ins, the entry points, ``ERLAB_PLUGINS``
    and the plant files on ``ERLAB_PLANT_PATH``; plant files are looked at again by ``refresh``."""

    group = ENTRY_POINT_GROUP
    hook = "register_plants"
    refusal = PlantError

    def __init__(self, *, load: bool = True) -> None:
        """``load=False``: a registry of only what is registered into it (to check a plant on its own)."""
        super().__init__()
        self._entries: dict[str, PlantEntry] = {}
        self._loaded = not load
        self._files: dict[Path, tuple[float, int, str | None]] = {}
        """Each plant file seen: its mtime, its size, and the plant it registered (None: it failed)."""
        self._builtins: Callable[[], None] | None = None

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
        self._load_env_modules(list_import_failures=True)  # listed here once, for both registries
        self._load_plant_files()

    def _adopt_object(self, loaded: Any, origin: Origin) -> bool:
        """An entry point that names a plant class registers it."""
        if inspect.isclass(loaded):
            self.register(loaded)
            return True
        return False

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


REGISTRY = PlantRegistry()


def plugin_environment() -> dict[str, str]:
    """The variables that give another process (a Ray actor) this process's registry."""
    return {key: os.environ[key] for key in (PLUGINS_ENV, PLANT_PATH_ENV) if os.environ.get(key)}


__all__ = [
    "ENTRY_POINT_GROUP",
    "MAX_GRID_FEATURES",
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

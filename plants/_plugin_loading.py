"""What the plant and learner registries share in loading plug-ins: the origin their registrations are
attributed to while a plug-in loads, entry points and ``ERLAB_PLUGINS`` modules, and the failures listed
instead of raised into the lab."""

from __future__ import annotations

import abc
import contextlib
import importlib
import inspect
import os
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from importlib import metadata
from typing import Any, ClassVar

PLUGINS_ENV = "ERLAB_PLUGINS"


@dataclass(frozen=True)
class Origin:
    """Where a plant or an algorithm comes from."""

    kind: str
    """'built-in', 'plugin' (an entry point or an ``ERLAB_PLUGINS`` module) or 'plant file'."""
    name: str
    """The distribution, module or file that registered it."""
    version: str
    """Its version ('' where it has none)."""

    def to_dict(self) -> dict[str, str]:
        return {"kind": self.kind, "name": self.name, "version": self.version}


BUILT_IN = Origin("built-in", "erlab", "")


@dataclass(frozen=True)
class LoadFailure:
    """A plug-in or plant file that did not load, and why."""

    source: str
    error: str

    def to_dict(self) -> dict[str, str]:
        return {"source": self.source, "error": self.error}


def plugin_modules() -> list[str]:
    return [m.strip() for m in os.environ.get(PLUGINS_ENV, "").split(",") if m.strip()]


class PluginLoading(abc.ABC):
    """The loading half of a registry; a registry says its entry-point ``group``, the ``hook`` an
    ``ERLAB_PLUGINS`` module or an entry point's module defines, its own ``refusal`` error (whose message
    is listed as it is) and what an entry point's object means (``_adopt_object``)."""

    group: ClassVar[str]
    hook: ClassVar[str]
    refusal: ClassVar[type[Exception]]

    def __init__(self) -> None:
        self._failures: dict[str, LoadFailure] = {}
        self._loading: Origin | None = None
        self._lock = threading.RLock()

    @property
    def loading_origin(self) -> Origin | None:
        """The origin of the plug-in being loaded now (what its registrations are attributed to)."""
        return self._loading

    @contextlib.contextmanager
    def _origin(self, origin: Origin) -> Iterator[None]:
        previous, self._loading = self._loading, origin
        try:
            yield
        finally:
            self._loading = previous

    def _fail(self, source: str, exc: BaseException) -> None:
        text = str(exc) if isinstance(exc, self.refusal) else f"{type(exc).__name__}: {exc}"
        self._failures[source] = LoadFailure(source, text)

    def _call_hook(self, module: Any) -> None:
        hook = getattr(module, self.hook, None)
        if callable(hook):
            hook()

    @abc.abstractmethod
    def _adopt_object(self, loaded: Any, origin: Origin) -> bool:
        """Register what an entry point names when it is the registry's own kind of thing; False else."""

    def _adopt(self, loaded: Any, origin: Origin) -> None:
        """What an entry point names: the registry's own kind of thing, a module (its hook is called), or a
        function (called: it registers)."""
        if self._adopt_object(loaded, origin):
            return
        if inspect.ismodule(loaded):
            self._call_hook(loaded)
        elif callable(loaded):
            loaded()
        else:
            raise self.refusal(f"names {type(loaded).__name__}, which this registry cannot take")

    def _load_entry_points(self) -> None:
        try:
            points = list(metadata.entry_points(group=self.group))
        except Exception as exc:  # a broken distribution's metadata must not stop the lab
            self._fail(f"entry points {self.group}", exc)
            return
        for point in points:
            dist = point.dist
            origin = Origin(
                "plugin", dist.name if dist is not None else point.module, dist.version if dist else ""
            )
            try:
                with self._origin(origin):
                    self._adopt(point.load(), origin)
            except Exception as exc:  # a plug-in's mistake is listed, never raised into the lab
                self._fail(f"entry point {point.name} = {point.value}", exc)

    def _load_env_modules(self, *, list_import_failures: bool) -> None:
        """Each ``ERLAB_PLUGINS`` module's hook, called with the module as the origin (a module that does
        not import is listed once, by the registry that says ``list_import_failures``)."""
        for module_name in plugin_modules():
            try:
                module = importlib.import_module(module_name)
            except Exception as exc:
                if list_import_failures:
                    self._fail(f"{PLUGINS_ENV} module {module_name}", exc)
                continue
            try:
                with self._origin(Origin("plugin", module_name, str(getattr(module, "__version__", "")))):
                    self._call_hook(module)
            except Exception as exc:
                self._fail(f"{PLUGINS_ENV} module {module_name}", exc)

"""A plug-in's code inside a session: what it raises fails that session, named and with its exception,
instead of passing for the lab's own failure (which a resume would retry)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class PluginError(RuntimeError):
    """A plug-in's learner or plant raised inside a session: the session fails with it."""


class Guarded:
    """``inner`` with every method call's exception turned into a ``PluginError`` naming ``who`` and the
    method; attributes read and written through (a learner's θ)."""

    def __init__(self, inner: Any, who: str) -> None:
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_who", who)

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._inner, name)
        if name.startswith("__") or not callable(value):
            return value
        return _guarded(value, f"{self._who}: {name}")

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._inner, name, value)


def _guarded(fn: Callable[..., Any], where: str) -> Callable[..., Any]:
    def call(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except PluginError:
            raise
        except Exception as exc:
            raise PluginError(f"{where} raised {type(exc).__name__}: {exc}") from exc

    return call


def guarded_call(fn: Callable[..., Any], where: str, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)``, its exception a ``PluginError`` naming ``where``."""
    return _guarded(fn, where)(*args, **kwargs)

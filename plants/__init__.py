"""The lab's plants: Gymnasium environments with the specs learners read, found through one registry.

Public face::

    plants.make("pendulum", realism=Realism(sensor_noise=0.01))   # a new environment
    plants.spec("manipulator")                                      # its PlantSpec
    plants.names()                                                  # every registered plant
    plants.entry("pendulum")                                        # spec, origin, fingerprint
    plants.register(MyEnv)                                          # a plug-in's own plant
    plants.register_definition({...})                               # a plant file's table, from Python
    plants.failures()                                               # plug-ins and plant files that did not load

The paper's three plants register through ``plants.register`` like any plug-in (``plants/registry.py`` says
the other ways in: entry points, ``ERLAB_PLUGINS``, plant files). Registered Gymnasium ids of the built-ins:
``erlab/Pendulum-v0``, ``erlab/Manipulator-v0``, ``erlab/Goalkeeper-v0``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from plants._env import PlantEnv, Realism
from plants._plant_file import load_plant_file, register_definition
from plants.registry import REGISTRY, LoadFailure, Origin, PlantEntry, PlantError
from plants.spec import PlantSpec


def _register_builtins() -> None:
    from plants.goalkeeper import GoalkeeperEnv
    from plants.manipulator import ManipulatorEnv
    from plants.pendulum import PendulumEnv

    for env, gym_id in (
        (PendulumEnv, "erlab/Pendulum-v0"),
        (ManipulatorEnv, "erlab/Manipulator-v0"),
        (GoalkeeperEnv, "erlab/Goalkeeper-v0"),
    ):
        REGISTRY.register(env)
        if gym_id not in gym.registry:
            gym.register(
                id=gym_id,
                entry_point=f"{env.__module__}:{env.__name__}",
                max_episode_steps=env.spec_.trial_steps,
            )


REGISTRY.set_builtins(_register_builtins)


def names() -> tuple[str, ...]:
    return REGISTRY.names()


def entry(name: str) -> PlantEntry:
    """A registered plant: spec, factory, origin, fingerprint (``PlantError``, a ValueError, if unknown)."""
    return REGISTRY.entry(name)


def spec(name: str) -> PlantSpec:
    """The spec of a plant by name."""
    return REGISTRY.entry(name).spec


def make(name: str, **params: Any) -> Any:
    """A new environment of the named plant; ``params`` go to its factory (``realism=...``, physics)."""
    return REGISTRY.entry(name).factory(**params)


def register(env: Any, **options: Any) -> PlantEntry:
    """Register a plant class (a ``gymnasium.Env`` with ``spec_``); see ``PlantRegistry.register``."""
    return REGISTRY.register(env, **options)


def failures() -> list[LoadFailure]:
    return REGISTRY.failures()


def refresh() -> None:
    """Look at the plant files again (added while the lab runs)."""
    REGISTRY.refresh()


__all__ = [
    "REGISTRY",
    "LoadFailure",
    "Origin",
    "PlantEntry",
    "PlantEnv",
    "PlantError",
    "PlantSpec",
    "Realism",
    "entry",
    "failures",
    "load_plant_file",
    "make",
    "names",
    "refresh",
    "register",
    "register_definition",
    "spec",
]

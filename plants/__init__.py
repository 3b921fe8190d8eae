"""The paper's three plants as Gymnasium environments, with the specs learners read.

Public face::

    plants.make("pendulum", realism=Realism(sensor_noise=0.01))   # a PlantEnv
    plants.spec("manipulator")                                      # a PlantSpec
    plants.names()                                                  # ("pendulum", "manipulator", "goalkeeper")

Registered Gymnasium ids: ``erlab/Pendulum-v0``, ``erlab/Manipulator-v0``, ``erlab/Goalkeeper-v0``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from plants._env import PlantEnv, Realism
from plants.goalkeeper import GoalkeeperEnv
from plants.manipulator import ManipulatorEnv
from plants.pendulum import PendulumEnv
from plants.spec import PlantSpec

_ENVS: dict[str, type[PlantEnv]] = {
    "pendulum": PendulumEnv,
    "manipulator": ManipulatorEnv,
    "goalkeeper": GoalkeeperEnv,
}
GYM_IDS = {
    "pendulum": "erlab/Pendulum-v0",
    "manipulator": "erlab/Manipulator-v0",
    "goalkeeper": "erlab/Goalkeeper-v0",
}


def names() -> tuple[str, ...]:
    return tuple(_ENVS)


def _env_class(name: str) -> type[PlantEnv]:
    try:
        return _ENVS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown plant {name!r}; allowed: {list(_ENVS)}") from None


def spec(name: str) -> PlantSpec:
    """The spec of a plant by name."""
    return _env_class(name).spec_


def make(name: str, **params: Any) -> PlantEnv:
    """A new environment of the named plant; ``params`` go to its constructor (``realism=...``, physics)."""
    return _env_class(name)(**params)


for _name, _id in GYM_IDS.items():
    if _id not in gym.registry:
        gym.register(
            id=_id,
            entry_point=f"{_ENVS[_name].__module__}:{_ENVS[_name].__name__}",
            max_episode_steps=_ENVS[_name].spec_.trial_steps,
        )

__all__ = ["GYM_IDS", "PlantEnv", "PlantSpec", "Realism", "make", "names", "spec"]

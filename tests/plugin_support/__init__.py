"""Plug-ins the registry tests install: the documented plug-in package laid out as an installed
distribution (its ``.dist-info`` with entry points) in a folder put on ``PYTHONPATH``, and small
environments that misbehave on purpose."""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[2] / "docs" / "plugins.md"


def doc_blocks(language: str) -> list[str]:
    """The fenced code blocks of docs/plugins.md in ``language``, in order."""
    text = DOCS.read_text(encoding="utf-8")
    return re.findall(rf"```{language}\n(.*?)```", text, flags=re.S)


def install_documented_plugin(site: Path) -> Path:
    """The documented plug-in package installed into ``site`` (a folder for PYTHONPATH): its module and
    the distribution metadata with its entry points, as pip lays them out."""
    python = doc_blocks("python")[0]
    package = site / "my_plant"
    package.mkdir(parents=True, exist_ok=True)
    (package / "__init__.py").write_text(python, encoding="utf-8")
    info = site / "my_plant-0.1.0.dist-info"
    info.mkdir(exist_ok=True)
    (info / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: my-plant\nVersion: 0.1.0\n", encoding="utf-8"
    )
    (info / "entry_points.txt").write_text(
        "[erlab.plants]\ncart = my_plant:CartEnv\n\n[erlab.learners]\ntd-zero = my_plant:TD_ZERO\n",
        encoding="utf-8",
    )
    (info / "RECORD").write_text("", encoding="utf-8")
    return site


BAD_ENVS = '''
"""Environments that get things wrong, for the registry's refusals and the run-time faults."""
import gymnasium as gym
import numpy as np


class DictObservation(gym.Env):
    observation_space = gym.spaces.Dict({"a": gym.spaces.Box(-1, 1, (1,))})
    action_space = gym.spaces.Discrete(2)


class MultiDiscreteAction(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), dtype=np.float64)
    action_space = gym.spaces.MultiDiscrete([2, 2])


class Unbounded(gym.Env):
    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), dtype=np.float64)
    action_space = gym.spaces.Discrete(2)


class GoesNaN(gym.Env):
    """A drifting point whose observation turns NaN at step ``nan_at`` of every trial."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float64)

    def __init__(self, nan_at=5):
        self.nan_at = nan_at
        self.k = 0
        self.x = np.zeros(1)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        self.x = self.np_random.uniform(-0.5, 0.5, 1)
        return self.x.copy(), {}

    def step(self, u):
        self.k += 1
        self.x = np.clip(self.x + 0.01 * np.asarray(u, dtype=np.float64).reshape(1), -1.0, 1.0)
        obs = self.x.copy()
        if self.k >= self.nan_at:
            obs[0] = np.nan
        return obs, -float(self.x[0] ** 2), False, False, {}


class FailsAtTwo:
    """A learner whose second learning stage raises (a plug-in's bug)."""

    online = False

    def __init__(self, ctx):
        self.theta = ctx.q.zeros()
        self.stages = 0

    def begin_trajectory(self):
        pass

    def observe(self, *args, **kwargs):
        pass

    def end_trajectory(self, memory, rng):
        self.stages += 1
        if self.stages == 2:
            raise ZeroDivisionError("the plug-in divided by zero")
        return {"updates": 0}


def register_learners():
    import learners

    learners.register_algorithm(
        learners.Algorithm(name="fails-at-two", summary="raises in its second stage", config=learners.Common, build=FailsAtTwo)
    )


def register_plants():
    import plants

    plants.register_definition(
        {
            "name": "nan-point",
            "env": "bad_envs:GoesNaN",
            "ts": 0.1,
            "gamma": 0.9,
            "trial_steps": 20,
            "state": {"grid": [5]},
            "action": {"set": [[-1.0], [0.0], [1.0]]},
            "evaluation": {"seeds": [0, 1]},
        }
    )
'''


def install_bad_envs(site: Path) -> Path:
    site.mkdir(parents=True, exist_ok=True)
    (site / "bad_envs.py").write_text(BAD_ENVS, encoding="utf-8")
    return site

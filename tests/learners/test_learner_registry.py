"""The learner registry: the built-ins through the public ``Algorithm`` record, the documented plug-in's
learner by its entry point (in a fresh interpreter, as a worker starts), refusals with their reasons."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import learners
from learners import ALGORITHMS, Algorithm, Common, LearningSession, resolve, simulated
from learners.registry import AlgorithmError, AlgorithmRegistry
from tests.plants.test_registry import in_fresh_interpreter
from tests.plugin_support import install_documented_plugin

BUILT_INS = (
    "er-q-samples", "er-q-trajectories", "er-sarsa-samples", "er-sarsa-trajectories", "q-lambda",
    "sarsa-lambda", "lspi-online", "fqi-trees", "q-batch-end", "dqn", "sac",
)  # fmt: skip


def test_the_built_ins_register_through_the_registry() -> None:
    assert tuple(a for a in ALGORITHMS if ALGORITHMS[a].origin.kind == "built-in") == BUILT_INS
    assert ALGORITHMS["dqn"].acts and not ALGORITHMS["er-q-samples"].acts
    assert ALGORITHMS["sac"].install is not None  # an optional install says how to add it


def test_the_documented_plug_in_learner_is_found_by_its_entry_point_in_a_new_process(tmp_path: Path) -> None:
    site = install_documented_plugin(tmp_path / "site")
    code = (
        "import json, learners; a = learners.ALGORITHMS['td-zero'];"
        "print(json.dumps({'origin': a.origin.to_dict(), 'names': list(learners.ALGORITHMS),"
        " 'failures': [f.to_dict() for f in learners.ALGORITHM_REGISTRY.failures()]}))"
    )
    seen = in_fresh_interpreter(code, PYTHONPATH=str(site))
    assert seen["origin"] == {"kind": "plugin", "name": "my-plant", "version": "0.1.0"}
    assert seen["names"][: len(BUILT_INS)] == list(BUILT_INS) and seen["failures"] == []


def test_a_plug_in_learner_learns_on_a_plug_in_plant_and_reports_its_own_scalars(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(install_documented_plugin(tmp_path)))
    from my_plant import TD_ZERO, CartEnv  # type: ignore[import-not-found]

    import plants

    if "cart" not in plants.names():
        plants.register(CartEnv)
    if "td-zero" not in ALGORITHMS:
        learners.register_algorithm(TD_ZERO)
    cfg = resolve("td-zero", "cart", {"trajectories": 4, "T": 50, "eval_every": 2})
    session = LearningSession(simulated("cart"), "td-zero", cfg, seed=0)
    stages = []
    while not session.done:
        stages += [e for e in session.step() if e.kind == "stage"]
    assert len(stages) == 4 and all(s.metrics["td_error"] > 0 for s in stages)
    assert {"td_error", "td_error_max", "updates"} <= set(stages[0].metrics)
    assert np.any(session.theta != 0) and all(np.isfinite(p["return"]) for p in session.curve)


def test_a_bad_algorithm_is_refused_with_the_reason() -> None:
    registry = AlgorithmRegistry()
    registry.set_builtins(lambda: [registry.register(a) for a in ALGORITHMS.values()])
    good = ALGORITHMS["q-lambda"]
    with pytest.raises(AlgorithmError, match="taken by the built-in"):
        registry.register(dataclasses.replace(good, summary="another"))
    with pytest.raises(AlgorithmError, match="algorithm name"):
        registry.register(dataclasses.replace(good, name="no spaces allowed"))

    class NotADataclass:
        pass

    with pytest.raises(AlgorithmError, match=r"dataclass derived from learners\.hp\.Session"):
        registry.register(dataclasses.replace(good, name="broken", config=NotADataclass))  # type: ignore[arg-type]
    with pytest.raises(AlgorithmError, match="register an Algorithm record"):
        registry.register("td-zero")  # type: ignore[arg-type]


def test_an_unknown_algorithm_is_a_config_error_naming_the_registered_ones() -> None:
    from learners.config import ConfigError

    with pytest.raises(ConfigError, match="unknown algorithm 'ppo'"):
        resolve("ppo", "pendulum")
    assert isinstance(Algorithm, type) and Common is learners.config.Common

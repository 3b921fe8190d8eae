"""The plant registry: built-ins through the public interface, plant files, plug-ins by entry point and
ERLAB_PLUGINS (each in a fresh interpreter, as a worker starts), refusals with their reasons, faults at run
time that never leave a NaN."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import plants
from learners import LearningSession, resolve, simulated
from plants._plant_file import register_definition
from plants.registry import PlantError, PlantRegistry
from tests.plugin_support import doc_blocks, install_bad_envs, install_documented_plugin

REPO = Path(__file__).resolve().parents[2]


def documented_plant_file() -> dict[str, Any]:
    return tomllib.loads(doc_blocks("toml")[0])


def fresh(d: dict[str, Any]) -> plants.PlantEntry:
    return register_definition(d, registry=PlantRegistry(load=False))


def in_fresh_interpreter(code: str, **env: str) -> Any:
    """Run ``code`` (which prints one JSON value) in a new interpreter with ``env`` added: what a spawned
    worker or a Ray actor sees."""
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_built_ins_register_through_the_registry_with_origin_and_fingerprint() -> None:
    entries = {e.name: e for e in plants.REGISTRY.entries()}
    assert {"pendulum", "manipulator", "goalkeeper"} <= set(entries)
    for entry in entries.values():
        if entry.origin.kind == "built-in":
            assert entry.origin.name == "erlab" and len(entry.fingerprint) == 64
    assert len({e.fingerprint for e in entries.values()}) == len(entries)
    again = in_fresh_interpreter(
        "import json, plants; print(json.dumps({e.name: e.fingerprint for e in plants.REGISTRY.entries()}))"
    )
    assert again["pendulum"] == entries["pendulum"].fingerprint  # the same in every process


def test_the_documented_plant_file_registers_gymnasiums_pendulum() -> None:
    entry = fresh(documented_plant_file())
    spec = entry.spec
    assert (spec.name, spec.state_dim, spec.n_actions, spec.reward_source) == ("gym-pendulum", 3, 3, "env")
    assert spec.x0_eval.shape == (10, 3) and np.all(np.isfinite(spec.x0_eval))
    assert entry.origin.version  # gymnasium's version
    env = entry.factory()
    first, _ = env.reset(seed=0, options={"state": spec.x0_eval[4]})
    assert np.array_equal(first, spec.x0_eval[4])  # an evaluation start is reached by its seed, exactly
    assert fresh(documented_plant_file()).fingerprint == entry.fingerprint
    changed = {**documented_plant_file(), "gamma": 0.95}
    assert fresh(changed).fingerprint != entry.fingerprint


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({"env": "bad_envs:DictObservation"}, "the lab's approximators need a flat Box"),
        ({"env": "bad_envs:Unbounded", "action": {}}, "infinite bounds"),
        ({"env": "bad_envs:MultiDiscreteAction", "action": {}}, "neither|a flat Box or a Discrete"),
        ({"name": "pendulum"}, "taken by the built-in plant"),
        ({"colour": "red"}, "unknown keys ['colour']"),
        ({"action": {"set": [[5.0]]}}, "outside the bounds"),
        ({"state": {"grid": [5, 5]}}, "rbf_points needs 3"),
        ({"evaluation": {}}, "either seeds"),
        ({"gamma": 1.5}, "gamma must lie in (0, 1)"),
        ({"name": "a/b"}, "plant name"),
        ({"ts": float("nan")}, "ts: expected a finite number"),  # TOML has nan and inf literals
        ({"state": {"grid": [5, 5, 9], "low": [-1, -1, float("-inf")]}}, "must be finite|infinite"),
        ({"defaults": {"alpha": float("inf")}}, "not JSON"),
        ({"kwargs": {"no_such_argument": 1}}, "making Pendulum-v1 raised TypeError"),
    ],
)
def test_a_bad_plant_is_refused_with_the_reason(
    change: dict[str, Any], reason: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(install_bad_envs(tmp_path)))
    d = {**documented_plant_file(), **change}
    registry = PlantRegistry()
    registry.set_builtins(
        lambda: [registry.register(e.factory, spec=e.spec) for e in plants.REGISTRY.entries()]
    )
    with pytest.raises(PlantError) as raised:
        register_definition(d, registry=registry)
    assert any(part in str(raised.value) for part in reason.split("|")), str(raised.value)


def test_a_plant_file_that_is_not_toml_is_refused(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n", encoding="utf-8")
    with pytest.raises(PlantError, match="not TOML"):
        plants.load_plant_file(bad, registry=PlantRegistry(load=False))


def test_entry_points_and_erlab_plugins_reach_a_new_process(tmp_path: Path) -> None:
    """The documented plug-in package (installed: module and dist-info) and a local module by
    ERLAB_PLUGINS are in the registry of a process that starts fresh, as a worker does; a plug-in that
    fails to import is listed and the built-ins still work."""
    site = install_bad_envs(install_documented_plugin(tmp_path / "site"))
    code = (
        "import json, plants; e = plants.entry('cart'); n = plants.entry('nan-point');"
        "print(json.dumps({'names': list(plants.names()), 'cart': e.origin.to_dict(),"
        " 'nan': n.origin.to_dict(), 'failures': [f.to_dict() for f in plants.failures()],"
        " 'pendulum': plants.spec('pendulum').ts}))"
    )
    seen = in_fresh_interpreter(code, PYTHONPATH=str(site), ERLAB_PLUGINS="bad_envs,erlab_no_such_plugin")
    assert seen["cart"] == {"kind": "plugin", "name": "my-plant", "version": "0.1.0"}
    assert seen["nan"]["kind"] == "plugin" and seen["nan"]["name"] == "bad_envs"
    assert seen["pendulum"] == 0.005
    (failure,) = seen["failures"]
    assert "erlab_no_such_plugin" in failure["source"] and "ModuleNotFoundError" in failure["error"]


def test_a_plug_in_plant_passes_check_and_learns(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The documented plug-in, found by its entry point in a registry that loads now, passes the lab's
    check and runs a learning session whose evaluations are finite."""
    monkeypatch.syspath_prepend(str(install_documented_plugin(tmp_path)))
    registry = PlantRegistry()
    entry = registry.entry("cart")
    assert entry.origin.to_dict() == {"kind": "plugin", "name": "my-plant", "version": "0.1.0"}
    monkeypatch.setattr(plants, "REGISTRY", registry)
    monkeypatch.setattr("plants.check.REGISTRY", registry)
    from plants.check import check_plant

    assert check_plant("cart")[0] == []
    cfg = resolve("er-q-samples", "cart", {"trajectories": 3, "T": 50})
    session = LearningSession(simulated("cart"), "er-q-samples", cfg, seed=0)
    while not session.done:
        session.step()
    assert len(session.curve) >= 2 and all(np.isfinite(p["return"]) for p in session.curve)


def test_a_non_finite_observation_ends_the_trial_as_a_fault_and_stores_nothing_non_finite(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.syspath_prepend(str(install_bad_envs(tmp_path)))
    import bad_envs  # type: ignore[import-not-found]

    if "nan-point" not in plants.names():
        bad_envs.register_plants()  # into the lab's registry, as ERLAB_PLUGINS would
    session = LearningSession(
        simulated("nan-point"),
        "er-q-samples",
        resolve("er-q-samples", "nan-point", {"trajectories": 2}),
        seed=0,
    )
    events = session.step()
    (traj,) = [e.trajectory for e in events if e.kind == "trajectory"]
    assert traj.fault is not None and "non-finite observation at step 5" in traj.fault
    assert traj.length == 5 and np.all(np.isfinite(traj.x_next)) and np.all(np.isfinite(traj.r))
    assert session.memory.size == 0  # not learned from


def test_check_finds_what_the_lab_relies_on(tmp_path: Path) -> None:
    from plants.check import check_plant

    text = doc_blocks("toml")[0].replace("[state]\n", "[state]\nlow = [-1, -1, -4]\nhigh = [1, 1, 4]\n")
    path = tmp_path / "narrow.toml"
    path.write_text(text, encoding="utf-8")
    problems, _ = check_plant(str(path))
    assert len(problems) == 1 and "theta_dot left its bounds [-4, 4]" in problems[0], problems


def test_a_rig_of_a_plant_whose_reward_only_its_env_knows_is_refused() -> None:
    """The lab computes a rig's rewards from its spec; an env-reward plant cannot be a rig."""
    from backend.rigs.info import info_problem
    from backend.rigs.protocol import PROTOCOL_VERSION

    if "gym-pendulum" not in plants.names():
        register_definition(documented_plant_file())
    spec = plants.spec("gym-pendulum")
    info = {
        "protocol": PROTOCOL_VERSION,
        "rig": "r1",
        "plant": "gym-pendulum",
        "state_dim": spec.state_dim,
        "action_dim": spec.action_dim,
        "ts": spec.ts,
        "watchdog": 5,
        "can_teleport": True,
        "spec": spec.to_dict(),
    }
    problem = info_problem("r1", info)
    assert problem is not None and "takes its reward from its environment" in problem

"""The lab's own algorithms, registered through the public ``Algorithm`` record like a plug-in's: the paper's
ER-Q / ER-SARSA on samples or trajectories, Q(λ)/SARSA(λ), online LSPI, fitted Q-iteration, Q(λ) whose
policy changes at a trajectory's end, and stable-baselines3's DQN and SAC."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib.metadata import PackageNotFoundError, version
from typing import Any

from learners.config import ConfigError, ERConfig, FQIConfig, LSPIConfig, TraceConfig
from learners.deep_config import DQNConfig, SACConfig
from learners.hp import Session
from learners.registry import ALGORITHM_REGISTRY, Algorithm, BuildContext, Learner
from plants.spec import PlantSpec


def _version(package: str) -> str:
    try:
        return version(package)
    except PackageNotFoundError:
        return "not installed"


def _er(*, sarsa: bool, trajectories: bool) -> Callable[[BuildContext], Learner]:
    def build(ctx: BuildContext) -> Learner:
        from learners.er import ERLearner
        from learners.rbf import Approximator

        assert isinstance(ctx.cfg, ERConfig) and isinstance(ctx.q, Approximator)
        return ERLearner(
            ctx.cfg, ctx.q, ctx.spec.gamma, sarsa=sarsa, trajectories=trajectories, progress=ctx.progress
        )

    return build


def _er_order(replays: str) -> Callable[[Session], None]:
    """Prioritized replay draws samples, backward replay walks trajectories: each only where it applies."""

    def check(cfg: Session) -> None:
        assert isinstance(cfg, ERConfig)
        if cfg.order != "uniform":
            needs = "trajectories" if cfg.order == "backward" else "samples"
            if needs != replays:
                raise ConfigError(
                    "order", f"order = {cfg.order!r} replays {needs}: use er-q-{needs} or er-sarsa-{needs}"
                )

    return check


def _er_provenance(config: Mapping[str, Any], spec: PlantSpec) -> str:
    from learners import native
    from learners.rbf import RBFGrid

    points = config.get("rbf_points")
    grid = RBFGrid.for_spec(spec, None if points is None else tuple(points))
    if not config.get("circular_features") and native.kernel_for(grid.points, spec.n_actions) is not None:
        return "C replay kernel (cc -O3 -march=native)"
    return f"numba {_version('numba')}"


def _traces(*, sarsa: bool, deferred: bool) -> Callable[[BuildContext], Learner]:
    def build(ctx: BuildContext) -> Learner:
        from learners.rbf import Approximator
        from learners.traces import TraceLearner

        assert isinstance(ctx.cfg, TraceConfig) and isinstance(ctx.q, Approximator)
        return TraceLearner(ctx.cfg, ctx.q, ctx.spec.gamma, sarsa=sarsa, deferred=deferred)

    return build


def _lspi(ctx: BuildContext) -> Learner:
    from learners.lspi import LSPILearner
    from learners.rbf import Approximator

    assert isinstance(ctx.cfg, LSPIConfig) and isinstance(ctx.q, Approximator)
    return LSPILearner(ctx.cfg, ctx.q, ctx.spec.gamma)


def _fqi(ctx: BuildContext) -> Learner:
    from learners.fqi import ForestQ, FQILearner

    assert isinstance(ctx.cfg, FQIConfig) and isinstance(ctx.q, ForestQ)
    return FQILearner(ctx.cfg, ctx.q, ctx.spec.gamma)


def _forest(spec: PlantSpec, _config: Mapping[str, Any]) -> Any:
    from learners.fqi import ForestQ

    return ForestQ(spec)


def _baseline(
    algorithm: str,
) -> tuple[Callable[[BuildContext], Learner], Callable[[PlantSpec, Mapping[str, Any]], Any]]:
    def build(ctx: BuildContext) -> Learner:
        from learners.baselines import BaselineLearner
        from learners.deep_config import DeepConfig

        assert isinstance(ctx.cfg, DeepConfig)
        return BaselineLearner(algorithm, ctx.cfg, ctx.spec, ctx.memory, seed=ctx.seed)

    def q_function(spec: PlantSpec, _config: Mapping[str, Any]) -> Any:
        from learners.baselines import BaselineQ

        return BaselineQ(spec, algorithm)

    return build, q_function


def _baselines_available() -> bool:
    from learners.baselines import available

    return available()


def register_builtins() -> None:
    register = ALGORITHM_REGISTRY.register
    er_summaries = {
        ("q", "samples"): "ER-Q-learning replaying separate samples (Alg. 2)",
        ("q", "trajectories"): "ER-Q-learning replaying trajectories (Alg. 3)",
        ("sarsa", "samples"): "ER-SARSA replaying separate samples",
        ("sarsa", "trajectories"): "ER-SARSA replaying trajectories",
    }
    for (rule, replays), summary in er_summaries.items():
        register(
            Algorithm(
                name=f"er-{rule}-{replays}",
                summary=summary,
                config=ERConfig,
                build=_er(sarsa=rule == "sarsa", trajectories=replays == "trajectories"),
                provenance=_er_provenance,
                check=_er_order(replays),
            )
        )
    register(
        Algorithm(
            name="q-lambda",
            summary="gradient Q(λ), replacing traces reset on exploration",
            config=TraceConfig,
            build=_traces(sarsa=False, deferred=False),
        )
    )
    register(
        Algorithm(
            name="sarsa-lambda",
            summary="gradient SARSA(λ) with replacing traces",
            config=TraceConfig,
            build=_traces(sarsa=True, deferred=False),
        )
    )
    register(
        Algorithm(
            name="lspi-online",
            summary="LSPI, one LSTD-Q step after each collected trajectory",
            config=LSPIConfig,
            build=_lspi,
        )
    )
    register(
        Algorithm(
            name="fqi-trees",
            summary="fitted Q-iteration with extra-trees after each trajectory (paper ref. [11])",
            config=FQIConfig,
            build=_fqi,
            q_function=_forest,
            provenance=lambda _c, _s: (
                f"scikit-learn {_version('scikit-learn')} extra-trees, numba {_version('numba')}"
            ),
        )
    )
    register(
        Algorithm(
            name="q-batch-end",
            summary="Q(λ) whose policy changes only at each trajectory's end (paper footnote 5)",
            config=TraceConfig,
            build=_traces(sarsa=False, deferred=True),
        )
    )
    from learners.baselines import INSTALL

    for name, config, summary in (
        (
            "dqn",
            DQNConfig,
            "stable-baselines3's DQN on the discrete action set (deep-RL baseline; make baselines)",
        ),
        (
            "sac",
            SACConfig,
            "stable-baselines3's SAC on the continuous action range (deep-RL baseline; make baselines)",
        ),
    ):
        build, q_function = _baseline(name)
        register(
            Algorithm(
                name=name,
                summary=summary,
                config=config,
                build=build,
                q_function=q_function,
                acts=True,
                provenance=lambda _c, _s: (
                    f"torch {_version('torch')}, stable-baselines3 {_version('stable-baselines3')}"
                ),
                available=_baselines_available,
                install=INSTALL,
            )
        )


ALGORITHM_REGISTRY.set_builtins(register_builtins)

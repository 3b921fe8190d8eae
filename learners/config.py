"""Hyperparameters: one typed dataclass per algorithm family, defaults from the paper per plant.

Every field has a one-line doc (``FIELD_DOCS``) and a range that ``validate`` enforces with an error naming
the field. ``resolve(algorithm, plant, overrides)`` gives the configuration a session runs with.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Literal

Exploration = Literal["epsilon", "softmax"]
Budget = Literal["paper", "fixed"]
Prune = Literal["none", "oldest", "prototypes"]


@dataclass(kw_only=True)
class Common:
    """Fields every algorithm has."""

    T: int = 300
    """Trajectory (trial) length in samples."""
    trajectories: int = 200
    """Number of trajectories (learning trials) in a run."""
    alpha: float = 0.1
    """Learning rate α ∈ (0, 1]."""
    exploration: Exploration = "epsilon"
    """Basic exploration strategy: ε-greedy or softmax."""
    epsilon0: float = 1.0
    """Initial exploration probability ε (kept constant along a trajectory)."""
    epsilon_decay: float = 0.9886
    """Factor applied to ε after every trajectory."""
    temperature: float = 1.0
    """Softmax temperature (Q units) at the first trajectory."""
    temperature_decay: float = 1.0
    """Factor applied to the temperature after every trajectory."""
    beta: float = 0.0
    """Dynamic exploration inertia β ∈ [0, 1]: probability of repeating the previous action."""
    easy_mission_steps: int = 0
    """Easy missions: samples led by the heuristic controller in the first trajectory (0 = off)."""
    easy_mission_shrink: int = 0
    """Easy missions: guided samples removed after every trajectory."""
    rbf_points: tuple[int, ...] | None = None
    """RBF grid points per state dimension (None = the paper's grid for the plant)."""
    eval_every: int = 10
    """Evaluate the greedy policy after every this many trajectories (and after the first and last)."""


@dataclass(kw_only=True)
class ERConfig(Common):
    """ER-Q-learning / ER-SARSA (Algorithms 1–3)."""

    N: int = 10
    """Number of replays: the paper's budget performs N·l·T updates after trajectory l."""
    budget: Budget = "paper"
    """'paper' = N·l·T updates per stage; 'fixed' = updates_per_stage updates (real-time setting)."""
    updates_per_stage: int = 30000
    """Updates per stage when budget = 'fixed'."""
    prune: Prune = "none"
    """Keep the replay set bounded: 'none', drop the 'oldest' samples, or cluster them into 'prototypes'."""
    prune_cap: int = 100_000
    """Largest replay set (samples) before pruning applies."""


@dataclass(kw_only=True)
class TraceConfig(Common):
    """Gradient Q(λ) / SARSA(λ) with replacing traces (eq. 10–11)."""

    lam: float = 0.9
    """Trace decay rate λ ∈ [0, 1)."""
    trace_gamma: bool = False
    """Decay traces by γλ (the common convention) instead of the paper's λ."""


@dataclass(kw_only=True)
class LSPIConfig(Common):
    """LSPI interleaved with online collection: one LSTD-Q + improvement step after each trajectory."""

    ridge: float = 1e-6
    """Ridge added to A's diagonal, guarding against a singular A early on."""


def _field_docs(*classes: type) -> dict[str, str]:
    """The string literal under each dataclass field (the one-line docs above), read from the source."""
    import ast
    import inspect

    docs: dict[str, str] = {}
    for cls in classes:
        body = ast.parse(inspect.getsource(cls)).body[0]
        assert isinstance(body, ast.ClassDef)
        for node, nxt in zip(body.body, body.body[1:], strict=False):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
            ):
                docs[node.target.id] = str(nxt.value.value)
    return docs


FIELD_DOCS: dict[str, str] = _field_docs(Common, ERConfig, TraceConfig, LSPIConfig)

RANGES: dict[str, tuple[float, float, bool, bool]] = {
    # name: (low, high, low inclusive, high inclusive)
    "alpha": (0.0, 1.0, False, True),
    "T": (1, 100_000, True, True),
    "trajectories": (1, 100_000, True, True),
    "epsilon0": (0.0, 1.0, True, True),
    "epsilon_decay": (0.0, 1.0, False, True),
    "temperature": (0.0, math.inf, False, False),
    "temperature_decay": (0.0, 1.0, False, True),
    "beta": (0.0, 1.0, True, True),
    "easy_mission_steps": (0, 100_000, True, True),
    "easy_mission_shrink": (0, 100_000, True, True),
    "eval_every": (1, 100_000, True, True),
    "N": (1, 10_000, True, True),
    "updates_per_stage": (1, 10**9, True, True),
    "lam": (0.0, 1.0, True, False),
    "prune_cap": (1, 10**9, True, True),
    "ridge": (0.0, math.inf, True, False),
}


MAX_RBF_POINTS = 100
"""Most RBF centres along one state dimension."""
MAX_STATE_FEATURES = 20_000
"""Most state features (the product of ``rbf_points``): θ holds this many per discrete action."""


class ConfigError(ValueError):
    """A hyperparameter that cannot be used, with the field it is about."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _check_type(name: str, annotation: str, value: Any) -> None:
    """Each field holds its declared type (JSON gives '5', 5.5 and true for an integer just as easily)."""
    if annotation == "int" and (isinstance(value, bool) or not isinstance(value, int)):
        raise ConfigError(name, f"{name}: expected an integer, got {_shown(value)}")
    if annotation == "float":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(name, f"{name}: expected a number, got {_shown(value)}")
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(name, f"{name}: expected a finite number, got {value}")
    if annotation == "bool" and not isinstance(value, bool):
        raise ConfigError(name, f"{name}: expected true or false, got {_shown(value)}")


def _check_rbf_points(points: Any) -> None:
    if points is None:
        return
    if not isinstance(points, tuple) or not points:
        raise ConfigError("rbf_points", f"rbf_points: expected a list of integers, got {_shown(points)}")
    for p in points:
        if isinstance(p, bool) or not isinstance(p, int):
            raise ConfigError("rbf_points", f"rbf_points: expected integers, got {_shown(p)}")
        if not 2 <= p <= MAX_RBF_POINTS:
            raise ConfigError(
                "rbf_points", f"rbf_points: {_shown(p)} centres; each dimension takes 2 to {MAX_RBF_POINTS}"
            )
    features = math.prod(points)
    if features > MAX_STATE_FEATURES:
        raise ConfigError(
            "rbf_points",
            f"rbf_points: {list(points)} make {features} state features; at most {MAX_STATE_FEATURES}",
        )


def validate(cfg: Common) -> None:
    """Raise ConfigError naming the first field of the wrong type or outside its range."""
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        _check_type(f.name, str(f.type), value)
        if f.name in RANGES:
            lo, hi, lo_in, hi_in = RANGES[f.name]
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f.name, f"{f.name}: expected a number, got {_shown(value)}")
            if isinstance(value, float) and math.isnan(value):
                raise ConfigError(f.name, f"{f.name}: expected a number, got nan")
            ok = (value >= lo if lo_in else value > lo) and (value <= hi if hi_in else value < hi)
            if not ok:
                left, right = "[" if lo_in else "(", "]" if hi_in else ")"
                raise ConfigError(
                    f.name,
                    f"{f.name} = {_shown(value)} is outside {left}{lo}, {hi}{right}: {FIELD_DOCS.get(f.name, '')}",
                )
    _check_rbf_points(cfg.rbf_points)
    if cfg.exploration not in ("epsilon", "softmax"):
        raise ConfigError(
            "exploration", f"exploration: expected 'epsilon' or 'softmax', got {_shown(cfg.exploration)}"
        )
    if isinstance(cfg, ERConfig) and cfg.budget not in ("paper", "fixed"):
        raise ConfigError("budget", f"budget: expected 'paper' or 'fixed', got {_shown(cfg.budget)}")
    if isinstance(cfg, ERConfig) and cfg.prune not in ("none", "oldest", "prototypes"):
        raise ConfigError(
            "prune", f"prune: expected 'none', 'oldest' or 'prototypes', got {_shown(cfg.prune)}"
        )


# The paper's settings per plant (Section IV); fields not named keep the dataclass defaults.
PLANT_DEFAULTS: dict[str, dict[str, Any]] = {
    "pendulum": {"T": 300, "alpha": 0.1, "N": 10, "trajectories": 200},
    "manipulator": {"T": 100, "alpha": 0.3, "N": 10, "trajectories": 200},
    "goalkeeper": {
        "T": 40,
        "alpha": 0.2,
        "N": 10,
        "trajectories": 50,
        "exploration": "softmax",
        "temperature": 0.5,
        "temperature_decay": 0.95,
        "beta": 0.5,
        # 0.08 s of guidance less per shot at 25 frames/s = 2 samples; all 25 samples guided at first
        "easy_mission_steps": 25,
        "easy_mission_shrink": 2,
        "eval_every": 5,
    },
}


@dataclass(frozen=True)
class AlgorithmInfo:
    name: str
    config: type[Common]
    summary: str
    defaults: dict[str, Any] = field(default_factory=dict)


ALGORITHMS: dict[str, AlgorithmInfo] = {
    "er-q-samples": AlgorithmInfo(
        "er-q-samples", ERConfig, "ER-Q-learning replaying separate samples (Alg. 2)"
    ),
    "er-q-trajectories": AlgorithmInfo(
        "er-q-trajectories", ERConfig, "ER-Q-learning replaying trajectories (Alg. 3)"
    ),
    "er-sarsa-samples": AlgorithmInfo("er-sarsa-samples", ERConfig, "ER-SARSA replaying separate samples"),
    "er-sarsa-trajectories": AlgorithmInfo(
        "er-sarsa-trajectories", ERConfig, "ER-SARSA replaying trajectories"
    ),
    "q-lambda": AlgorithmInfo(
        "q-lambda", TraceConfig, "gradient Q(λ), replacing traces reset on exploration"
    ),
    "sarsa-lambda": AlgorithmInfo("sarsa-lambda", TraceConfig, "gradient SARSA(λ) with replacing traces"),
    "lspi-online": AlgorithmInfo(
        "lspi-online", LSPIConfig, "LSPI, one LSTD-Q step after each collected trajectory"
    ),
}


def _coerce(cls: type[Common], name: str, value: Any, strict: bool = False) -> Any:
    """The value as the field's type. Strings are read (the command line's ``--param T=300``) unless
    ``strict`` (JSON, where a string for a number is a mistake to report)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        raise ConfigError(
            name, f"unknown hyperparameter {name!r} for this algorithm; allowed: {sorted(fields)}"
        )
    default = getattr(cls(), name)
    if name == "rbf_points" and isinstance(value, list):
        return tuple(value)
    if not isinstance(value, str) or strict:
        return value
    try:
        if name == "rbf_points":
            return tuple(int(p) for p in value.replace("x", ",").split(",") if p)
        if isinstance(default, bool):
            if value.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return value.lower() in ("true", "1")
        if isinstance(default, int):
            return int(value)
        if isinstance(default, float):
            return float(value)
    except ValueError:
        raise ConfigError(name, f"{name}: cannot read {_shown(value)} as {type(default).__name__}") from None
    return value


def resolve(
    algorithm: str, plant: str, overrides: dict[str, Any] | None = None, *, strict: bool = False
) -> Common:
    """The full configuration for (algorithm, plant) with overrides applied and validated (``strict``: no
    string is read as a number — for JSON input)."""
    if algorithm not in ALGORITHMS:
        raise ConfigError("algorithm", f"unknown algorithm {algorithm!r}; allowed: {list(ALGORITHMS)}")
    cls = ALGORITHMS[algorithm].config
    names = {f.name for f in dataclasses.fields(cls)}
    values = {k: v for k, v in PLANT_DEFAULTS.get(plant, {}).items() if k in names}
    for key, value in (overrides or {}).items():
        values[key] = _coerce(cls, key, value, strict)
    cfg = cls(**values)
    validate(cfg)
    return cfg


def describe(algorithm: str, plant: str) -> list[dict[str, Any]]:
    """Each hyperparameter with its type, range, default for the plant and doc (for the API and UI)."""
    cfg = resolve(algorithm, plant)
    out = []
    for f in dataclasses.fields(cfg):
        lo_hi = RANGES.get(f.name)
        out.append(
            {
                "name": f.name,
                "type": str(f.type),
                "default": getattr(cfg, f.name),
                "range": None if lo_hi is None else [lo_hi[0], lo_hi[1]],
                "doc": FIELD_DOCS.get(f.name, ""),
            }
        )
    return out

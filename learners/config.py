"""Hyperparameters: one typed dataclass per algorithm family, defaults from the paper per plant.

Every field carries its one-line doc and its range or choices (``hp``, in the field's metadata), which
``validate`` enforces with an error naming the field and ``describe`` hands to the API and the dashboard.
``resolve(algorithm, plant, overrides)`` gives the configuration a session runs with.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Literal, get_args

import plants
from learners.deep_config import MAX_LAYERS, MAX_UNITS, DeepConfig
from learners.hp import Range, Session, doc_of, hp, range_of, when_of
from learners.registry import AlgorithmsView

Exploration = Literal["epsilon", "softmax"]
Budget = Literal["paper", "fixed"]
Prune = Literal["none", "oldest", "prototypes"]
Order = Literal["uniform", "backward", "prioritized"]
PriorityWeights = Literal["mean", "max"]
FQIEnsembles = Literal["per-action", "joint"]


@dataclass(kw_only=True)
class Common(Session):
    """Fields every algorithm of the paper's family has: its step, its exploration, its RBFs."""

    alpha: float = hp(0.1, "Learning rate α ∈ (0, 1].", Range(0.0, 1.0, low_inclusive=False))
    exploration: Exploration = hp(
        "epsilon",
        "Basic exploration strategy: ε-greedy or softmax.",
        choices=get_args(Exploration),
    )
    epsilon0: float = hp(
        1.0,
        "Initial exploration probability ε (kept constant along a trajectory).",
        Range(0.0, 1.0),
        when={"exploration": ("epsilon",)},
    )
    epsilon_decay: float = hp(
        0.9886,
        "Factor applied to ε after every trajectory.",
        Range(0.0, 1.0, low_inclusive=False),
        when={"exploration": ("epsilon",)},
    )
    temperature: float = hp(
        1.0,
        "Softmax temperature (Q units) at the first trajectory.",
        Range(0.0, math.inf, low_inclusive=False, high_inclusive=False),
        when={"exploration": ("softmax",)},
    )
    temperature_decay: float = hp(
        1.0,
        "Factor applied to the temperature after every trajectory.",
        Range(0.0, 1.0, low_inclusive=False),
        when={"exploration": ("softmax",)},
    )
    beta: float = hp(
        0.0,
        "Dynamic exploration inertia β ∈ [0, 1]: probability of repeating the previous action.",
        Range(0.0, 1.0),
    )
    rbf_points: tuple[int, ...] | None = hp(
        None,
        "RBF grid points per state dimension (None = the paper's grid for the plant).",
    )
    circular_features: bool = hp(
        False,
        "RBF distances wrap around on the angles the plant marks as wrapping (−π and +π one angle).",
    )


@dataclass(kw_only=True)
class ERConfig(Common):
    """ER-Q-learning / ER-SARSA (Algorithms 1–3)."""

    N: int = hp(
        10,
        "Number of replays: the paper's budget performs N·l·T updates after trajectory l.",
        Range(1, 10_000),
    )
    budget: Budget = hp(
        "paper",
        "'paper' = N·l·T updates per stage; 'fixed' = updates_per_stage updates (real-time setting).",
        choices=get_args(Budget),
    )
    updates_per_stage: int = hp(
        30000, "Updates per stage when budget = 'fixed'.", Range(1, 10**9), when={"budget": ("fixed",)}
    )
    prune: Prune = hp(
        "none",
        "Keep the replay set bounded: 'none', drop the 'oldest' samples, or cluster them into 'prototypes'.",
        choices=get_args(Prune),
    )
    prune_cap: int = hp(
        100_000,
        "Largest replay set (samples) before pruning applies.",
        Range(1, 10**9),
        when={"prune": ("oldest", "prototypes")},
    )
    order: Order = hp(
        "uniform",
        "Replay order: 'uniform' (the paper's random samples or trajectories), 'backward' (every trajectory "
        "last sample first, newest first; *-trajectories), 'prioritized' (by |δ|; *-samples).",
        choices=get_args(Order),
    )
    priority_exponent: float = hp(
        0.6,
        "Prioritized replay: ω in P(s) ∝ (|δ_s| + 1e-4)^ω (0 = uniform).",
        Range(0.0, 10.0),
        when={"order": ("prioritized",)},
    )
    priority_correction: float = hp(
        0.4,
        "Prioritized replay: β of the importance weight (p_min / p_s)^β at the first stage (0 = none, 1 = full).",
        Range(0.0, 1.0),
        when={"order": ("prioritized",)},
    )
    priority_correction_end: float = hp(
        1.0,
        "Prioritized replay: β annealed linearly to this over priority_anneal trajectories (Schaul et al.: 1); "
        "equal to priority_correction for a fixed β.",
        Range(0.0, 1.0),
        when={"order": ("prioritized",)},
    )
    priority_anneal: int = hp(
        200,
        "Prioritized replay: trajectories over which β goes from its start to its end.",
        Range(1, 10**9),
        when={"order": ("prioritized",)},
    )
    priority_weights: PriorityWeights = hp(
        "mean",
        "Prioritized replay: normalise the importance weights by their mean under the sampling distribution "
        "at each stage's start (the expected step stays α, as uniform replay's) or by their 'max' (Schaul et "
        "al.'s: every step shrinks, to ~0.08 α on the pendulum).",
        choices=get_args(PriorityWeights),
        when={"order": ("prioritized",)},
    )
    priority_sweep: bool = hp(
        False,
        "Prioritized replay: after each update, refresh the priority of the sample leading into its state.",
        when={"order": ("prioritized",)},
    )


@dataclass(kw_only=True)
class TraceConfig(Common):
    """Gradient Q(λ) / SARSA(λ) with replacing traces (eq. 10–11)."""

    lam: float = hp(0.9, "Trace decay rate λ ∈ [0, 1).", Range(0.0, 1.0, high_inclusive=False))
    trace_gamma: bool = hp(False, "Decay traces by γλ (the common convention) instead of the paper's λ.")


@dataclass(kw_only=True)
class FQIConfig(Common):
    """Fitted Q-iteration with extremely randomized trees (Ernst, Geurts & Wehenkel 2005) at their settings:
    every fqi_every trajectories, Q-iterations on all samples (each fitting Q_k to r + γ max_u′ Q_{k−1}(x′, u′),
    warm-started from the last fit) until the greedy policy stops changing."""

    fqi_every: int = hp(20, "Refit after every this many trajectories (and not between).", Range(1, 10**6))
    fqi_iterations: int = hp(
        20, "Most Q-iterations of a refit (each starts from the previous Q).", Range(1, 1000)
    )
    fqi_plateau: float = hp(
        0.002,
        "A refit ends when the greedy action changes on fewer than this fraction of the stored successor "
        "states between iterations (0: always run fqi_iterations).",
        Range(0.0, 1.0),
    )
    trees: int = hp(50, "Trees in each ensemble (Ernst et al.'s M = 50).", Range(1, 500))
    n_min: int = hp(
        2,
        "Fewest samples a node needs to be split (Ernst et al.'s n_min = 2: trees fully grown).",
        Range(2, 10_000),
    )
    fqi_ensembles: FQIEnsembles = hp(
        "per-action",
        "One ensemble per discrete action on the state (Ernst et al.), or one 'joint' ensemble on (x, u).",
        choices=get_args(FQIEnsembles),
    )


@dataclass(kw_only=True)
class LSPIConfig(Common):
    """LSPI interleaved with online collection: one LSTD-Q + improvement step after each trajectory."""

    ridge: float = hp(
        1e-6,
        "Ridge added to A's diagonal, guarding against a singular A early on.",
        Range(0.0, math.inf, high_inclusive=False),
    )


MAX_RBF_POINTS = 100
"""Most RBF centres along one state dimension."""
MAX_STATE_FEATURES = 20_000
"""Most state features (the product of ``rbf_points``): θ holds this many per discrete action."""


class ConfigError(ValueError):
    """A hyperparameter that cannot be used, with the field it is about."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(message)
        self.field = field

    @property
    def errors(self) -> list[ConfigError]:
        """Every problem found (one here; ``MultipleConfigError`` holds several)."""
        return [self]


class MultipleConfigError(ConfigError):
    """Several hyperparameters that cannot be used: a form gets every mistake at once, not one per try."""

    def __init__(self, errors: list[ConfigError]) -> None:
        super().__init__(errors[0].field, "; ".join(str(e) for e in errors))
        self._errors = errors

    @property
    def errors(self) -> list[ConfigError]:
        return list(self._errors)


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


def _check_layers(layers: Any) -> None:
    if not isinstance(layers, tuple) or len(layers) > MAX_LAYERS:
        raise ConfigError(
            "net_arch",
            f"net_arch: expected a list of at most {MAX_LAYERS} layer widths, got {_shown(layers)}",
        )
    for width in layers:
        if isinstance(width, bool) or not isinstance(width, int) or not 1 <= width <= MAX_UNITS:
            raise ConfigError(
                "net_arch", f"net_arch: each width is an integer in 1 … {MAX_UNITS}, got {_shown(width)}"
            )


def _check_field(f: dataclasses.Field[Any], value: Any) -> None:
    _check_type(f.name, str(f.type), value)
    valid, choices = range_of(f), f.metadata.get("choices", ())
    if valid is not None:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f.name, f"{f.name}: expected a number, got {_shown(value)}")
        if isinstance(value, float) and math.isnan(value):
            raise ConfigError(f.name, f"{f.name}: expected a number, got nan")
        if value not in valid:
            raise ConfigError(f.name, f"{f.name} = {_shown(value)} is outside {valid}: {doc_of(f)}")
    if choices and value not in choices:
        allowed = " or ".join(repr(c) for c in choices)
        raise ConfigError(f.name, f"{f.name}: expected {allowed}, got {_shown(value)}")


def problems(cfg: Session) -> list[ConfigError]:
    """Every field of the wrong type, outside its range or its choices."""
    found = []
    for f in dataclasses.fields(cfg):
        try:
            _check_field(f, getattr(cfg, f.name))
        except ConfigError as exc:
            found.append(exc)
    try:
        _check_rbf_points(getattr(cfg, "rbf_points", None))
    except ConfigError as exc:
        found.append(exc)
    if isinstance(cfg, DeepConfig):
        try:
            _check_layers(cfg.net_arch)
        except ConfigError as exc:
            found.append(exc)
    return found


def _raise(found: list[ConfigError]) -> None:
    if len(found) == 1:
        raise found[0]
    if found:
        raise MultipleConfigError(found)


def validate(cfg: Session) -> None:
    """Raise ConfigError naming the field of the wrong type, outside its range or its choices (MultipleConfigError
    when there are several)."""
    _raise(problems(cfg))


ALGORITHMS = AlgorithmsView()
"""Every registered algorithm by name (``learners/registry.py``; the built-ins in
``learners/_builtin_algorithms.py``)."""


TUPLES = ("rbf_points", "net_arch")
"""Fields that hold a list of integers (JSON lists; '11x11' or '64,64' on the command line)."""


def _coerce(cls: type[Session], name: str, value: Any, strict: bool = False) -> Any:
    """The value as the field's type. Strings are read (the command line's ``--param T=300``) unless
    ``strict`` (JSON, where a string for a number is a mistake to report)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if name not in fields:
        raise ConfigError(
            name, f"unknown hyperparameter {name!r} for this algorithm; allowed: {sorted(fields)}"
        )
    default = getattr(cls(), name)
    if name in TUPLES and isinstance(value, list):
        return tuple(value)
    if not isinstance(value, str) or strict:
        return value
    try:
        if name in TUPLES:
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
) -> Session:
    """The full configuration for (algorithm, plant) with overrides applied and validated (``strict``: no
    string is read as a number — for JSON input)."""
    try:
        plants.entry(plant)  # a plant file added since is looked for too
    except ValueError:
        raise ConfigError("plant", f"unknown plant {plant!r}; allowed: {list(plants.names())}") from None
    if algorithm not in ALGORITHMS:
        raise ConfigError("algorithm", f"unknown algorithm {algorithm!r}; allowed: {list(ALGORITHMS)}")
    cls = ALGORITHMS[algorithm].config
    names = {f.name for f in dataclasses.fields(cls)}
    values = {k: v for k, v in plants.spec(plant).defaults.items() if k in names}
    found: list[ConfigError] = []
    for key, value in (overrides or {}).items():
        try:
            values[key] = _coerce(cls, key, value, strict)
        except ConfigError as exc:
            found.append(exc)
    cfg = cls(**values)
    _raise(found + problems(cfg))
    check = ALGORITHMS[algorithm].check
    if check is not None:
        check(cfg)
    dims = plants.spec(plant).state_dim
    points = getattr(cfg, "rbf_points", None)
    if points is not None and len(points) != dims:
        raise ConfigError(
            "rbf_points", f"rbf_points: need {dims} values, one per state dimension of the {plant}"
        )
    return cfg


def describe(algorithm: str, plant: str) -> list[dict[str, Any]]:
    """Each hyperparameter with its type, range, default for the plant and doc (for the API and UI)."""
    cfg = resolve(algorithm, plant)
    out = []
    for f in dataclasses.fields(cfg):
        valid = range_of(f)
        out.append(
            {
                "name": f.name,
                "type": str(f.type),
                "default": getattr(cfg, f.name),
                "range": None if valid is None else [valid.low, valid.high],
                "choices": list(f.metadata.get("choices", ())) or None,
                "doc": doc_of(f),
                "applies_when": when_of(f),
            }
        )
    return out

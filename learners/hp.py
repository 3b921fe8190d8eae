"""The parts of a hyperparameter every configuration is made of: its field (``hp``: default, one-line doc,
range or choices) and the fields every session has, whatever learns in it (``Session``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class Range:
    """The values a numeric hyperparameter may take."""

    low: float
    high: float
    low_inclusive: bool = True
    high_inclusive: bool = True

    def __contains__(self, value: float) -> bool:
        above = value >= self.low if self.low_inclusive else value > self.low
        below = value <= self.high if self.high_inclusive else value < self.high
        return above and below

    def __str__(self) -> str:
        left, right = "[" if self.low_inclusive else "(", "]" if self.high_inclusive else ")"
        return f"{left}{self.low}, {self.high}{right}"


def hp(
    default: Any,
    doc: str,
    valid: Range | None = None,
    *,
    choices: tuple[str, ...] = (),
    when: dict[str, tuple[str, ...]] | None = None,
) -> Any:
    """A hyperparameter field: its default, its one-line doc, the range or choices it must lie in, and
    ``when`` it matters at all (another setting's values: a softmax temperature means nothing to ε-greedy)."""
    return field(default=default, metadata={"doc": doc, "range": valid, "choices": choices, "when": when})


def when_of(f: dataclasses.Field[Any]) -> dict[str, list[str]] | None:
    """The other settings' values for which this one applies (None: always)."""
    when = f.metadata.get("when")
    return None if not when else {k: list(v) for k, v in when.items()}


def doc_of(f: dataclasses.Field[Any]) -> str:
    return str(f.metadata.get("doc", ""))


def range_of(f: dataclasses.Field[Any]) -> Range | None:
    valid = f.metadata.get("range")
    return valid if isinstance(valid, Range) else None


@dataclass(kw_only=True)
class Session:
    """Fields every algorithm has: the run's shape, its evaluations, its easy missions."""

    T: int = hp(300, "Trajectory (trial) length in samples.", Range(1, 100_000))
    trajectories: int = hp(200, "Number of trajectories (learning trials) in a run.", Range(1, 100_000))
    eval_every: int = hp(
        10,
        "Evaluate the greedy policy after every this many trajectories (and after the first and last).",
        Range(1, 100_000),
    )
    easy_mission_steps: int = hp(
        0,
        "Easy missions: samples led by the heuristic controller in the first trajectory (0 = off).",
        Range(0, 100_000),
    )
    easy_mission_shrink: int = hp(
        0,
        "Easy missions: guided samples removed after every trajectory.",
        Range(0, 100_000),
    )

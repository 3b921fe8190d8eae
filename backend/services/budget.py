"""What a session will hold, estimated from its configuration at creation, against the lab's budgets: the
memory its worker needs (the samples, the replay stage's draws, θ) and the disk its samples take. A session
over either is refused with a 422 that names the limit, before anything is stored (one request could
otherwise take the host: 10⁵ trajectories × 10⁵ samples asked for ~570 GB)."""

from __future__ import annotations

import math
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import plants
from learners.er import DRAW_CHUNK
from learners.fqi import CACHED

FLOAT = 8
TORCH_RUNTIME = 400 * 2**20


@dataclass(frozen=True)
class Estimate:
    samples: int
    """Transitions the run stores at most (trajectories × T)."""
    memory_bytes: int
    disk_bytes: int


def estimate(plant: str, config: dict[str, Any]) -> Estimate:
    """An upper bound for a run of ``config`` (resolved) on ``plant``."""
    spec = plants.spec(plant)
    samples = int(config["trajectories"]) * int(config["T"])
    row = (2 * spec.state_dim + spec.action_dim + 4) * FLOAT  # x, u, x', r, k, l, τ as stored
    # the worker's sample memory and the replay stage's copy of it, with room to grow
    memory = 3 * samples * row
    n = config.get("N")
    if n is not None:  # an ER stage's draws: N·|D| indices (or the fixed budget), two chunks at most held
        stage = int(config["updates_per_stage"]) if config.get("budget") == "fixed" else int(n) * samples
        memory += min(stage, 2 * DRAW_CHUNK) * FLOAT
    trees = config.get("trees")
    if trees is not None:  # fitted Q-iteration: fully grown forests, ~2 nodes a sample a tree, 32 B a node,
        # for the fitted Q-functions a process keeps and the one a refit grows beside them
        memory += (CACHED + 1) * samples * 2 * 32 * int(trees) // max(1, int(config.get("n_min", 2)) - 1)
    buffer = config.get("buffer_size")
    if buffer is not None:  # a deep baseline: SB3 allocates its whole replay buffer (float32 x, x′, u, r,
        # done, timeout) at once, and torch's own runtime (~400 MB resident) comes with it; the nets are small
        width = 2 * spec.state_dim + spec.action_dim + 3
        memory += int(buffer) * width * 4 + TORCH_RUNTIME
    points = config.get("rbf_points")
    if points:
        memory += math.prod(points) * 64 * FLOAT  # θ and traces over up to 64 discrete actions
    return Estimate(samples=samples, memory_bytes=memory, disk_bytes=samples * row)


def over_budget(estimate: Estimate, *, memory_budget: int, data_dir: Path) -> str | None:
    """Why a run of this size may not be created, or None."""
    if estimate.memory_bytes > memory_budget:
        return (
            f"this run would need about {_size(estimate.memory_bytes)} of memory ({estimate.samples:,} samples "
            f"and its replay stages), more than the lab's per-session budget of {_size(memory_budget)} "
            "(ERLAB_SESSION_MEMORY_BUDGET): fewer trajectories, a shorter T or a smaller N"
        )
    free = shutil.disk_usage(data_dir if data_dir.exists() else data_dir.parent).free
    if estimate.disk_bytes > 0.9 * free:
        return (
            f"this run would store about {_size(estimate.disk_bytes)} of samples, more than the "
            f"{_size(int(0.9 * free))} the data directory's disk has free"
        )
    return None


def _size(n: int) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n / 1e3:.0f} kB"


def queue_refusal(queued: int, adding: int, *, limit: int) -> str | None:
    """Why ``adding`` more sessions may not join a queue of ``queued`` (at most ``limit``), or None."""
    if queued + adding <= limit:
        return None
    return (
        f"the lab's queue holds {queued:,} sessions; {adding:,} more would pass its limit of {limit:,} "
        "(ERLAB_MAX_QUEUED_SESSIONS): wait for some to run, or create them without starting"
    )

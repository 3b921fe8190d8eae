"""Hyperparameters of the deep-RL baselines, stable-baselines3's DQN and SAC (``learners.baselines``).

Defaults are stable-baselines3 2.9's own, except where the lab's question fixes them: γ is the plant's (the
same MDP every learner solves), the replay buffer holds every sample of a run (as ER's D does), and the
observation the networks see is the state scaled to [−1, 1] by the plant's bounds (the range the RBF grid
covers). Which of them decides the comparison is for a sweep to say (``erlab reproduce beyond``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from learners.hp import Range, Session, hp

TrainAt = Literal["step", "trial-end"]

MAX_LAYERS = 4
"""Most hidden layers of a network (``net_arch``)."""
MAX_UNITS = 1024
"""Most units of one hidden layer."""


@dataclass(kw_only=True)
class DeepConfig(Session):
    """What DQN and SAC share: the optimiser's step, the replay buffer, when gradient steps happen, the nets."""

    learning_rate: float = hp(
        1e-4, "Adam's learning rate.", Range(0.0, 1.0, low_inclusive=False, high_inclusive=True)
    )
    buffer_size: int = hp(
        1_000_000,
        "Replay buffer capacity in samples (the default keeps every sample of a run).",
        Range(1, 10**7),
    )
    learning_starts: int = hp(
        100, "Samples collected (acting at random) before the first gradient step.", Range(0, 10**7)
    )
    batch_size: int = hp(32, "Samples per gradient step.", Range(1, 100_000))
    train_freq: int = hp(4, "A round of gradient steps after every this many samples.", Range(1, 100_000))
    gradient_steps: int = hp(1, "Gradient steps per round.", Range(1, 10_000))
    net_arch: tuple[int, ...] = hp((64, 64), "Hidden layer widths of each network.")
    train_at: TrainAt = hp(
        "step",
        "'step': gradient steps during the trial, every train_freq samples (stable-baselines3's loop); "
        "'trial-end': the same number of them after the trial, while the plant rests (what a real rig allows).",
        choices=get_args(TrainAt),
    )


@dataclass(kw_only=True)
class DQNConfig(DeepConfig):
    """stable-baselines3's DQN (Mnih et al. 2015): ε-greedy over the plant's discrete action set, a target
    network copied every target_update_interval samples, Huber loss, gradients clipped."""

    target_update_interval: int = hp(
        10_000,
        "Copy the online network into the target network after every this many samples.",
        Range(1, 10**7),
    )
    exploration_fraction: float = hp(
        0.1,
        "Fraction of the run's samples over which ε falls linearly from its start to its end.",
        Range(0.0, 1.0),
    )
    exploration_initial_eps: float = hp(1.0, "ε at the first sample.", Range(0.0, 1.0))
    exploration_final_eps: float = hp(0.05, "ε from the end of the fall on.", Range(0.0, 1.0))
    max_grad_norm: float = hp(
        10.0,
        "Gradients clipped to this norm.",
        Range(0.0, math.inf, low_inclusive=False, high_inclusive=False),
    )


@dataclass(kw_only=True)
class SACConfig(DeepConfig):
    """stable-baselines3's SAC (Haarnoja et al. 2018): a squashed-Gaussian actor over the continuous action
    range of the plant (not its discrete set), twin critics with Polyak-averaged targets, the entropy
    coefficient tuned to the target entropy −dim(u)."""

    learning_rate: float = hp(
        3e-4,
        "Adam's learning rate (actor, critics, entropy coefficient).",
        Range(0.0, 1.0, low_inclusive=False),
    )
    batch_size: int = hp(256, "Samples per gradient step.", Range(1, 100_000))
    train_freq: int = hp(1, "A round of gradient steps after every this many samples.", Range(1, 100_000))
    net_arch: tuple[int, ...] = hp((256, 256), "Hidden layer widths of the actor and of each critic.")
    tau: float = hp(
        0.005, "Polyak coefficient of the target critics' update.", Range(0.0, 1.0, low_inclusive=False)
    )
    target_update_interval: int = hp(
        1, "Update the target critics after every this many gradient steps.", Range(1, 10**7)
    )
    ent_auto: bool = hp(True, "Tune the entropy coefficient towards the target entropy −dim(u).")
    ent_coef: float = hp(
        1.0,
        "The entropy coefficient: its start when ent_auto, its value otherwise.",
        Range(0.0, math.inf, low_inclusive=False, high_inclusive=False),
    )

"""The paper's learners: ER-Q-learning and ER-SARSA on samples or trajectories, Q(λ)/SARSA(λ), online LSPI.

Public face::

    from learners import LearningSession, resolve, simulated
    session = LearningSession(simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum"), seed=0)
    curve = session.run()
"""

from learners.config import ALGORITHMS, describe, resolve
from learners.events import Evaluated, Event, StageDone, TrajectoryCollected, TrialFaulted
from learners.loop import LearningSession
from learners.plant import CompiledPlant, GymPlant, Plant, simulated

__all__ = [
    "ALGORITHMS",
    "CompiledPlant",
    "Evaluated",
    "Event",
    "GymPlant",
    "LearningSession",
    "Plant",
    "StageDone",
    "TrajectoryCollected",
    "TrialFaulted",
    "describe",
    "resolve",
    "simulated",
]

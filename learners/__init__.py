"""The lab's learners — ER-Q-learning and ER-SARSA on samples or trajectories, Q(λ)/SARSA(λ), online LSPI,
FQI, DQN and SAC — and a user's own, all through one registry (``learners/registry.py``).

Public face::

    from learners import LearningSession, resolve, simulated
    session = LearningSession(simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum"), seed=0)
    curve = session.run()

    from learners import Algorithm, Common, register_algorithm   # a plug-in's own algorithm
"""

from learners.config import ALGORITHMS, Common, describe, resolve
from learners.events import Evaluated, Event, StageDone, TrajectoryCollected, TrialFaulted
from learners.loop import LearningSession
from learners.plant import CompiledPlant, GymPlant, Plant, simulated
from learners.registry import ALGORITHM_REGISTRY, Algorithm, BuildContext, Learner, register_algorithm

__all__ = [
    "ALGORITHMS",
    "ALGORITHM_REGISTRY",
    "Algorithm",
    "BuildContext",
    "Common",
    "CompiledPlant",
    "Evaluated",
    "Event",
    "GymPlant",
    "Learner",
    "LearningSession",
    "Plant",
    "StageDone",
    "TrajectoryCollected",
    "TrialFaulted",
    "describe",
    "register_algorithm",
    "resolve",
    "simulated",
]

"""The paper's learners: ER-Q-learning and ER-SARSA on samples or trajectories, Q(λ)/SARSA(λ), online LSPI.

Public face::

    from learners import LearningSession, resolve, simulated
    session = LearningSession(simulated("pendulum"), "er-q-samples", resolve("er-q-samples", "pendulum"), seed=0)
    curve = session.run()
"""

from learners.config import ALGORITHMS, describe, resolve
from learners.loop import Event, LearningSession
from learners.plant import CompiledPlant, GymPlant, Plant, simulated

__all__ = [
    "ALGORITHMS",
    "CompiledPlant",
    "Event",
    "GymPlant",
    "LearningSession",
    "Plant",
    "describe",
    "resolve",
    "simulated",
]

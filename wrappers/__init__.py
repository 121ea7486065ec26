"""Gymnasium wrappers that expose HDT sub-goals to other agents.

>>> from hdt_agent.wrappers import SubGoalObservationWrapper                      # doctest: +SKIP
>>> env = SubGoalObservationWrapper(make_env("umaze"), agent)            # doctest: +SKIP
>>> PPO("MultiInputPolicy", env).learn(10_000)                           # doctest: +SKIP

- :class:`SubGoalObservationWrapper`: one ``gymnasium.Env``, sub-goal in the observation.
- :class:`SubGoalVecEnvWrapper`: the same on an SB3 VecEnv, the high level batched.
- :class:`SubGoalEnvFactory`: a picklable factory for ``SubprocVecEnv`` workers.

``mode="goal"`` makes the sub-goal the ``desired_goal`` of a goal-reaching learner (SAC + HER),
rewarded for reaching it (:mod:`hdt_agent.wrappers.goal`).
"""

from .bonus import SubGoalBonus
from .factory import SubGoalEnvFactory
from .high_level import HighLevel, SubGoalFunction
from .layout import SubGoalLayout
from .subgoal import SubGoalObservationWrapper
from .vec_env import SubGoalVecEnvWrapper

__all__ = [
    "SubGoalObservationWrapper", "SubGoalVecEnvWrapper", "SubGoalEnvFactory",
    "HighLevel", "SubGoalFunction", "SubGoalLayout", "SubGoalBonus",
]

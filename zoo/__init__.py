"""Comparison agents, configs, dataset makers and benchmarks.

Importing ``hdt_agent.zoo`` registers its Gymnasium envs (:mod:`hdt_agent.zoo.envs`) and makes
FrankaKitchen-v1 work on new mujoco versions.
"""

from hdt_agent.zoo import envs  # noqa: F401  (registers the envs on import)

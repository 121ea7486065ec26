"""Comparison agents, configs, dataset makers and benchmarks.

Importing ``zoo`` registers its Gymnasium envs (:mod:`zoo.envs`) and makes FrankaKitchen-v1 work
on new mujoco versions.
"""

from zoo import envs  # noqa: F401  (registers the envs on import)

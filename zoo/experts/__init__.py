"""Scripted demonstrators for the zoo's datasets: controllers that act through an env's own
action space and read the simulation for where things are, as a person looks at a scene.

:mod:`~hdt_agent.zoo.experts.hand` holds what the four Adroit demonstrators share (joint-target
actions, site Jacobians of the hand); each task has its own module beside it.
"""

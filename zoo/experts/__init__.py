"""Scripted demonstrators for the zoo's datasets: controllers that act through an env's own
action space and read the simulation for where things are, as a person looks at a scene.

One module per expert family: :mod:`~hdt_agent.zoo.experts.pointmaze` (maze search and a PD
controller), :mod:`~hdt_agent.zoo.experts.kitchen` (FrankaKitchen's end-effector controller)
and the Adroit demonstrators, one module per task (``door``, ``hammer``, ``pen``,
``relocate``) beside what they share: :mod:`~hdt_agent.zoo.experts.hand` (joint-target actions,
site Jacobians of the hand) and :mod:`~hdt_agent.zoo.experts.stage` (a stage of a plan). The
recipes in :mod:`hdt_agent.zoo.datasets` play them into Minari datasets.
"""

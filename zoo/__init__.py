"""Comparison agents, configs, dataset makers and benchmarks.

Importing ``hdt_agent.zoo`` registers its Gymnasium envs (:mod:`hdt_agent.zoo.envs`) and makes
FrankaKitchen-v1 work on new mujoco versions.
"""


def _drop_adroit_notice() -> None:
    """gymnasium-robotics prints, on import, a notice about the reward versions of its Adroit
    envs (from ``farama_notifications``): on every zoo command, though it concerns only the
    Dense reward versions, which the zoo never makes. Drop exactly that notice before the
    first import; any other stays."""
    try:
        from farama_notifications import notifications
    except ImportError:
        return
    versions = notifications.get("gymnasium_robotics", {})
    for version, message in list(versions.items()):
        if message.startswith("AdroitHandRelocateDense-v1, AdroitHandHammerDense-v1"):
            del versions[version]


_drop_adroit_notice()

from hdt_agent.zoo import envs  # noqa: E402, F401  (registers the envs on import)

"""Hierarchical Decision Transformer with Stable-Baselines3's verbs and Minari's datasets.

>>> from hdt_agent import HDTAgent                                    # doctest: +SKIP
>>> agent = HDTAgent.from_minari("hdt/pointmaze/umaze-v0", seed=0)   # doctest: +SKIP
>>> agent.learn(5_000, progress_bar=True)                            # doctest: +SKIP
"""

from hdt_agent._version import __version__
from hdt_agent.base import OfflineAgent
from hdt_agent.config import AgentSpec, DataStats, OfflineConfig
from hdt_agent.data import (
    Batch,
    DatasetLike,
    TrajectoryDataset,
    WindowSampler,
    load_minari_dataset,
)
from hdt_agent.hdt import HDTAgent, HDTConfig
from hdt_agent.rollout import RolloutContext
from hdt_agent.save_format import AgentFileError
from hdt_agent.subgoals import SELECTORS, label_subgoals

__all__ = [
    # agents
    "HDTAgent", "HDTConfig", "OfflineAgent", "OfflineConfig", "RolloutContext", "AgentSpec",
    "DataStats", "__version__",
    # data
    "TrajectoryDataset", "DatasetLike", "WindowSampler", "Batch", "load_minari_dataset",
    # sub-goals
    "label_subgoals", "SELECTORS",
    # files
    "AgentFileError",
]

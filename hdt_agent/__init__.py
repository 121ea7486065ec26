"""Hierarchical Decision Transformer with Stable-Baselines3's verbs and Minari's datasets.

>>> from hdt_agent import HDTAgent                                    # doctest: +SKIP
>>> agent = HDTAgent.from_minari("hdt/pointmaze/umaze-v0", seed=0)   # doctest: +SKIP
>>> agent.learn(5_000, progress_bar=True)                            # doctest: +SKIP
"""

__version__ = "0.1.0"

from hdt_agent.base import OfflineAgent, OfflineConfig, RolloutContext
from hdt_agent.data import Batch, TrajectoryDataset, WindowSampler, load_minari_dataset
from hdt_agent.hdt import HDTAgent, HDTConfig
from hdt_agent.save_format import AgentFileError
from hdt_agent.subgoals import SELECTORS, label_subgoals

__all__ = [
    # agents
    "HDTAgent", "HDTConfig", "OfflineAgent", "OfflineConfig", "RolloutContext",
    # data
    "TrajectoryDataset", "WindowSampler", "Batch", "load_minari_dataset",
    # sub-goals
    "label_subgoals", "SELECTORS",
    # files
    "AgentFileError",
]

"""Trajectory storage and training-window sampling."""

from hdt_agent.data.sampler import Batch, WindowSampler
from hdt_agent.data.trajectories import (
    DatasetLike,
    Episode,
    TrajectoryDataset,
    load_minari_dataset,
)

__all__ = ["Batch", "DatasetLike", "Episode", "TrajectoryDataset", "WindowSampler",
           "load_minari_dataset"]

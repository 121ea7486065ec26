"""What learn() logs: each train/ value is the mean of the steps since the last dump, kept as
tensors between dumps and written as plain floats."""

import csv

import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import configure

from hdt_agent import HDTAgent
from hdt_agent.training import LogSums

SMALL = dict(batch_size=8, context_length=4, embed_dim=16, n_layers=1, warmup_steps=1)


def test_logged_values_are_the_means_of_the_steps_since_the_last_dump(random_dataset,
                                                                       tmp_path):
    agent = HDTAgent(random_dataset(), seed=0, **SMALL)
    steps = []
    train_step = agent._train_step

    def recording(batch):
        logs = train_step(batch)
        assert all(isinstance(v, torch.Tensor) and not v.requires_grad for v in logs.values())
        steps.append({k: float(v) for k, v in logs.items()})
        return logs

    agent._train_step = recording
    agent.set_logger(configure(str(tmp_path), ["csv"]))
    agent.learn(10, log_interval=4)  # dumps after steps 4 and 8
    with open(tmp_path / "progress.csv") as file:
        rows = list(csv.DictReader(file))
    assert [int(r["train/n_updates"]) for r in rows] == [4, 8]
    for row, (first, last) in zip(rows, [(0, 4), (4, 8)], strict=True):
        for key in ("high_level_loss", "high_level_grad_norm", "low_level_loss",
                    "low_level_grad_norm"):
            expected = np.mean([s[key] for s in steps[first:last]])
            assert float(row[f"train/{key}"]) == pytest.approx(expected, rel=1e-6)


def test_log_sums_take_tensors_and_numbers_and_start_again_after_each_mean():
    sums = LogSums()
    sums.add({"loss": torch.tensor(1.0), "norm": 3.0})
    sums.add({"loss": torch.tensor(2.0), "norm": 5.0})
    assert sums.means() == {"loss": 1.5, "norm": 4.0}
    assert sums.means() == {}
    sums.add({"loss": torch.tensor(4.0, requires_grad=True)})
    means = sums.means()
    assert means == {"loss": 4.0} and isinstance(means["loss"], float)

"""Delayed baselines: each trains on the delayed env with the right observation layout."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from fxdelay.common.errors import ConfigError
from fxdelay.control.baselines import BaselineConfig, train_baseline
from fxdelay.control.envs import TaskSpec


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.mark.parametrize("name", ["m-sac", "a-sac", "m-trpo", "a-trpo"])
def test_baseline_trains_and_records_a_curve(name: str) -> None:
    kwargs = {"n_steps": 128, "batch_size": 64} if name.endswith("trpo") else {"batch_size": 32}
    cfg = BaselineConfig(
        name=name, steps=256, eval_every=128, eval_episodes=1, algo_kwargs=tuple(kwargs.items())
    )
    res = train_baseline(TaskSpec("Pendulum-v1", delay=3), cfg)
    assert res.steps[0] == 128 and res.steps[-1] >= 256
    assert len(res.scores) == len(res.steps) and all(np.isfinite(res.scores))
    assert all(-2000 < s <= 0 for s in res.scores)


def test_unknown_baseline() -> None:
    with pytest.raises(ConfigError):
        BaselineConfig(name="x-ppo")  # type: ignore[arg-type]


def test_baseline_checkpoints_and_resumes(tmp_path: Path) -> None:
    """A checkpointed run stopped half-way continues from its last save to the full budget."""
    task = TaskSpec("Pendulum-v1", delay=3)
    kw = {"eval_every": 100, "eval_episodes": 1, "checkpoint_every": 100}
    kw["algo_kwargs"] = (("batch_size", 32), ("learning_starts", 50))
    half = train_baseline(task, BaselineConfig(steps=200, **kw), checkpoint=tmp_path)
    assert half.steps == (100, 200) and (tmp_path / "model.zip").is_file()
    full = train_baseline(task, BaselineConfig(steps=300, **kw), checkpoint=tmp_path)
    # the first two points come from the checkpoint, only the last one was trained now
    assert full.steps == (100, 200, 300) and full.scores[:2] == half.scores

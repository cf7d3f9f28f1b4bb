"""DIDA machinery: the ring buffer, β routine, discrete and continuous actions, Pendulum."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from control_fixtures import experts_available

from fxdelay.common.errors import ConfigError
from fxdelay.control.dida import DIDA, DIDAConfig, RingBuffer
from fxdelay.control.envs import TaskSpec
from fxdelay.control.experts import ExpertSpec, load_expert


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def test_ring_buffer_keeps_the_newest_rows() -> None:
    buf = RingBuffer(5, obs_dim=2, label_dim=1)
    for start in (0, 3, 6):
        rows = np.arange(start, start + 3, dtype=np.float32)
        buf.add(np.stack([rows, rows], 1), rows)
    assert buf.size == 5
    assert sorted(buf.labels[:, 0].tolist()) == [4, 5, 6, 7, 8]
    x, y = buf.sample(100, torch.Generator().manual_seed(0))
    assert x.shape == (100, 2) and set(y[:, 0].tolist()) <= {4, 5, 6, 7, 8}
    assert np.shares_memory(buf.obs_t.numpy(), buf.obs)


def test_beta_routine_and_defaults() -> None:
    cfg = DIDAConfig.for_task("Pendulum-v1")
    assert [cfg.beta(i) for i in range(4)] == [1.0, 0.0, 0.0, 0.0]
    assert cfg.iterations == 245 and cfg.net_arch == (100, 100, 10)
    mj = DIDAConfig.for_task("HalfCheetah-v5", iterations=None, epochs=2)
    assert mj.iterations == 400 and mj.net_arch == (100, 100, 100, 10) and mj.epochs == 2
    # batch 256 with the learning rate scaled linearly from the paper's 64 / 1e-3
    assert (cfg.learning_rate, cfg.batch_size, cfg.steps_per_iter, cfg.buffer_iterations) == (
        4e-3,
        256,
        10_000,
        10,
    )
    assert cfg.eval_episodes == 10
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.epochs = 1.0  # type: ignore[misc]
    for bad in ({"betas": (1.5,)}, {"iterations": 0}, {"eval_episodes": 0}, {"learning_rate": 0}):
        with pytest.raises(ConfigError):
            DIDAConfig.for_task("Pendulum-v1", **bad)


class CartPoleExpert:
    """A hand-made CartPole controller: push towards where the pole is falling."""

    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        return (obs[:, 2] + 0.5 * obs[:, 3] > 0).astype(np.int64)


def test_dida_with_discrete_actions_learns_the_expert() -> None:
    task = TaskSpec("CartPole-v1", delay=1, episode_length=200)
    cfg = DIDAConfig(
        iterations=4, steps_per_iter=2_000, net_arch=(32, 32), n_envs=4, eval_episodes=5
    )
    algo = DIDA(task, CartPoleExpert(), cfg)
    res = algo.learn()
    assert isinstance(algo.loss_fn, torch.nn.CrossEntropyLoss)
    assert [h.env_steps for h in res.history] == [2_000, 4_000, 6_000, 8_000]
    assert len(res.history) == 4 and all(np.isfinite(h.score) for h in res.history)
    # a delay of one step barely hurts this controller; the imitator should keep the pole up
    assert res.best_score > 100


def test_collect_labels_with_the_true_state() -> None:
    """Every label is the expert's action on the *undelayed* state of the same step."""

    class Recorder:
        def __init__(self) -> None:
            self.seen: list[np.ndarray] = []

        def predict_batch(self, obs: np.ndarray) -> np.ndarray:
            self.seen.append(obs.copy())
            return np.clip(-obs[:, :1] * 0.1, -2, 2)  # a function of the true state

    rec = Recorder()
    algo = DIDA(
        TaskSpec("Pendulum-v1", delay=3),
        rec,
        DIDAConfig(iterations=1, steps_per_iter=40, n_envs=4),
    )
    algo.collect(beta=1.0)
    true = np.concatenate(rec.seen)[:40]
    assert np.allclose(algo.buffer.labels[:40, 0], np.clip(-true[:, 0] * 0.1, -2, 2), atol=1e-6)
    # the augmented state holds a *delayed* state, not the labelled one
    assert not np.allclose(algo.buffer.obs[4:40, :3], true[4:40])


@pytest.mark.experiment
def test_dida_pendulum_reaches_the_expert() -> None:
    experts_available()
    expert = load_expert("Pendulum-v1", ExpertSpec())
    cfg = DIDAConfig.for_task("Pendulum-v1", iterations=10, steps_per_iter=5_000)
    res = DIDA(TaskSpec("Pendulum-v1", delay=5), expert, cfg).learn()
    assert res.best_score > -300


def test_eval_every_scores_only_due_iterations_and_the_last() -> None:
    task = TaskSpec("CartPole-v1", delay=1, episode_length=50)
    cfg = DIDAConfig(
        iterations=5, steps_per_iter=200, net_arch=(8,), n_envs=4, eval_episodes=2, eval_every=2
    )
    res = DIDA(task, CartPoleExpert(), cfg).learn()
    assert [h.score is not None for h in res.history] == [False, True, False, True, True]
    assert [h.iteration for h in res.tested] == [2, 4, 5]
    assert all(len(h.scores) == 2 for h in res.tested)


def test_fast_expert_matches_sb3_predict() -> None:
    root = experts_available()
    expert = load_expert("Pendulum-v1", ExpertSpec(), experts_root=root)
    obs = np.random.default_rng(0).normal(size=(13, 3)).astype(np.float32)
    slow = expert.model.predict(obs, deterministic=True)[0]
    assert np.allclose(expert.predict_batch(obs), slow, atol=1e-6)

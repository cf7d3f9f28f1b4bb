"""DIDA machinery: the ring buffer, β routine, discrete and continuous actions, Pendulum."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
import torch
from control_fixtures import experts_available

from fxdelay.common.errors import ConfigError
from fxdelay.control.dida import DIDA, DIDAConfig, RingBuffer
from fxdelay.control.envs import TaskSpec, eval_seed
from fxdelay.control.experts import ExpertSpec, expert_scores, load_expert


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


def _hand_expert(obs: np.ndarray) -> np.ndarray:
    """A fixed, nonlinear function of the true Pendulum state (cos, sin, velocity)."""
    return (2.0 * np.tanh(-(0.5 * obs[:, 1] + 0.2 * obs[:, 2])))[:, None].astype(np.float32)


class HandExpert:
    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        return _hand_expert(obs)


def _replay_by_hand(reset_seed: int, steps: int, act, delay: int = 3):
    """One training episode stepped on a plain Gymnasium Pendulum, with the history kept
    by hand: the paper's reset (``delay - 1`` random actions from the action space seeded
    with the reset seed; the oldest pending slot a zero action applied to s_0), then
    ``act(augmented state, label)`` each step. Returns the augmented states and the
    expert's labels on the true states, step by step."""
    env = gym.make("Pendulum-v1")
    s, _ = env.reset(seed=reset_seed)
    env.action_space.seed(reset_seed)
    states, actions = [s], [np.zeros(1, np.float32)]
    for _ in range(delay - 1):
        a = env.action_space.sample()
        actions.append(a)
        states.append(env.step(a)[0])
    aug, labels = [], []
    for _ in range(steps):
        # the delayed agent sees the state `delay` steps back (s_0 before the start) and
        # the `delay` actions taken since
        seen = states[-1 - delay] if len(states) > delay else states[0]
        x = np.concatenate([seen, *actions[-delay:]]).astype(np.float32)
        label = _hand_expert(states[-1][None])[0]
        a = np.clip(act(x, label), -2.0, 2.0).astype(np.float32)
        aug.append(x)
        labels.append(label)
        actions.append(a)
        states.append(env.step(a)[0])
    env.close()
    return np.array(aug), np.array(labels)


def test_collect_labels_with_the_true_state() -> None:
    """Every label is the expert's action on the *undelayed* state of the same step, checked
    against plain Gymnasium Pendulums stepped by hand with the same resets and actions, both
    when the expert samples (β = 1) and when the imitator does (β = 0)."""
    n_envs, rounds = 4, 10
    algo = DIDA(
        TaskSpec("Pendulum-v1", delay=3),
        HandExpert(),
        DIDAConfig(iterations=1, steps_per_iter=n_envs * rounds, n_envs=n_envs),
    )
    algo.collect(beta=1.0)  # rows 0..39: round r, env i at row 4 r + i
    algo.collect(beta=0.0)  # rows 40..79: the (untrained) imitator acts
    imitator = algo.policy.predict_batch
    for i in range(n_envs):
        seed = 1_000_000 + i  # train_seed(0, 0, i): run 0, iteration 0, i-th reset
        for block, act in (
            (0, lambda x, label: label),
            (1, lambda x, label: imitator(x[None])[0]),
        ):
            aug, labels = _replay_by_hand(seed, rounds, act)
            rows = block * n_envs * rounds + i + n_envs * np.arange(rounds)
            np.testing.assert_allclose(algo.buffer.labels[rows], labels, atol=1e-5)
            np.testing.assert_allclose(algo.buffer.obs[rows], aug, atol=1e-5)
            # the labels really depend on which state: on the delayed one they differ
            assert np.abs(_hand_expert(aug[3:, :3]) - labels[3:]).max() > 0.05
    # the imitator's actions are not the labels (so β = 0 did not sample the expert)
    assert np.abs(imitator(algo.buffer.obs[40:80]) - algo.buffer.labels[40:80]).max() > 0.1


def test_dida_pendulum_far_above_the_naive_expert() -> None:
    """DIDA with the zoo SAC expert at a 5-step delay, trimmed to 8 iterations of 5,000
    steps (40k env steps; the paper runs 245 x 10k), gets most of the way from the naive
    expert (acting on the delayed state, about -680) to the undelayed expert (about -130),
    on the same 10 test episodes.

    Measured on seeds 0-6 (normalised (dida - naive) / (expert - naive) after 8 iterations):
    0.97, 0.87, 0.96, 0.94, 0.89, 0.97, 0.99 (final scores -140..-202, a spread of ~20,
    against a DIDA - naive gap of ~500); after 7 iterations seed 0 was still at 0.65, after
    10 all were 0.90-0.99 (a previous 250k-step run reached 0.97). The bound 0.75 leaves
    room for platform noise. Planted errors score at or below 0 here: labels on the delayed
    state -682 (-0.01), an imitator blind to the pending actions -721 (-0.08), behaviour
    cloning (β = 1 throughout) -893 (-0.39); unchanged, seed 0 scores -140 (0.97).
    Takes 4-9 s on the 2-core box (torch threads 1).
    """
    root = experts_available()
    expert = load_expert("Pendulum-v1", ExpertSpec(), experts_root=root)
    task = TaskSpec("Pendulum-v1", delay=5)
    cfg = DIDAConfig.for_task("Pendulum-v1", iterations=8, steps_per_iter=5_000, eval_every=8)
    res = DIDA(task, expert, cfg, seed=0).learn()
    ref = expert_scores(task, expert, n_episodes=cfg.eval_episodes, seed=eval_seed(0))
    naive, undelayed = np.mean(ref["naive"]), np.mean(ref["undelayed"])
    assert undelayed - naive > 400  # the delay costs the expert dearly (SOURCES.md: ~550)
    normalised = (res.final_score - naive) / (undelayed - naive)
    assert normalised > 0.75, (res.final_score, naive, undelayed)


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


def test_task_default_imitation_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """No variant has met issue 22's rule at the main runs' budget, so every task runs the
    paper's DIDA by default; a task entry in ``TASK_LOSS`` is what ``for_task`` reads, for
    that task family only, and an explicit loss (``--loss mse``) wins over it."""
    from fxdelay.control import dida

    assert dida.TASK_LOSS == {}
    for env_id in ("Pendulum-v1", "HalfCheetah-v5", "Walker2d-v5", "Swimmer-v5", "Reacher-v5"):
        assert DIDAConfig.for_task(env_id).loss is None
    monkeypatch.setitem(dida.TASK_LOSS, "HalfCheetah", "belief")
    assert DIDAConfig.for_task("HalfCheetah-v5").loss == "belief"
    assert DIDAConfig.for_task("HalfCheetah-v5", loss="mse").loss == "mse"
    assert DIDAConfig.for_task("HalfCheetah-v5", loss=None).loss == "belief"
    assert DIDAConfig.for_task("Walker2d-v5").loss is None

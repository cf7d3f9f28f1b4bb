"""docs/design.md §5: on the linear-Gaussian MDP, DIDA reaches the known optimal delayed return."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from fxdelay.control.dida import DIDA, DIDAConfig
from fxdelay.control.envs import LQG_ID, TaskSpec, evaluate, make_delayed_env
from fxdelay.control.lqg import LinearGaussianExpert, optimal_delayed_reward

HORIZON = 200


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.mark.parametrize("delay", [2, 3])
def test_dida_reaches_the_optimal_delayed_reward(delay: int) -> None:
    task = TaskSpec(LQG_ID, delay=delay, episode_length=HORIZON)
    cfg = DIDAConfig(
        iterations=6, steps_per_iter=3_000, net_arch=(), fit="lstsq", n_envs=8, eval_episodes=100
    )
    result = DIDA(task, LinearGaussianExpert(), cfg).learn()
    per_step = result.final_score / HORIZON
    optimum = optimal_delayed_reward(delay)
    assert per_step == pytest.approx(optimum, rel=0.03)
    # the expert acting on the delayed state alone is clearly worse than the optimum
    naive = evaluate(
        lambda: make_delayed_env(task, memoryless=True),
        LinearGaussianExpert().predict_batch,
        n_episodes=50,
        seed=1,
    )
    assert np.mean(naive) / HORIZON < 1.3 * optimum


def test_undelayed_expert_earns_nothing_lost() -> None:
    task = TaskSpec(LQG_ID, delay=0, episode_length=HORIZON)
    scores = evaluate(
        lambda: make_delayed_env(task), LinearGaussianExpert().predict_batch, n_episodes=5, seed=0
    )
    # a = -L s cancels the state exactly (up to the float32 observation rounding)
    assert np.max(np.abs(scores)) < 1e-4


def test_neural_dida_beats_naive_on_lqg() -> None:
    task = TaskSpec(LQG_ID, delay=2, episode_length=HORIZON)
    cfg = DIDAConfig(
        iterations=4, steps_per_iter=2_000, net_arch=(32,), n_envs=8, eval_episodes=20, epochs=4
    )
    result = DIDA(task, LinearGaussianExpert(), cfg).learn()
    naive = evaluate(
        lambda: make_delayed_env(task, memoryless=True),
        LinearGaussianExpert().predict_batch,
        n_episodes=20,
        seed=10_000,
    )
    assert result.best_score > np.mean(naive)

"""``FXTradingEnv``: the gymnasium API, and exactly the vectorised engine's rewards."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from fxdelay.backtest import rollout, run_backtest
from fxdelay.market import MarketConfig, build_market
from fxdelay.market.env import ACTIONS, FXTradingEnv


@pytest.fixture(scope="module")
def market(eurusd_store):
    return build_market(MarketConfig(state="lags"), 2019, data_dir=eurusd_store)


def test_passes_gymnasium_env_checker(market):
    check_env(FXTradingEnv(market), skip_render_check=True)


def test_stepping_a_year_gives_the_engine_rewards(market):
    """A history-dependent policy (mean reversion on the last change, holding otherwise),
    stepped minute by minute through 2019, against the engine's table rollout."""
    feats = market.agent_features()
    last = feats[..., 59]
    table = np.empty((market.n_days, market.steps, 3), dtype=np.int8)
    for h, prev in enumerate((-1, 0, 1)):
        table[..., h] = np.where(last > 0.5, -1, np.where(last < -0.5, 1, prev))
    expected = run_backtest(market, table)
    env = FXTradingEnv(market)
    rewards = np.empty((market.n_days, market.steps))
    obs, _ = env.reset(seed=0)
    for d in range(market.n_days):
        if d:
            obs, _ = env.reset()
        for j in range(market.steps):
            prev = int(obs[-1])
            assert obs[59] == last[d, j]
            a = int(table[d, j, prev + 1])
            obs, r, term, trunc, info = env.step(int(np.flatnonzero(ACTIONS == a)[0]))
            rewards[d, j] = r
            assert term == (j == market.steps - 1) and not trunc
    np.testing.assert_allclose(
        rewards.ravel(), expected.frame["reward"].to_numpy(), rtol=1e-10, atol=1e-15
    )
    acts, _ = rollout(table, 1)
    assert expected.stats["# Trades"] > 1000  # the policy really trades
    assert np.array_equal(acts.ravel(), expected.actions)


def test_augmented_observation_holds_two_pending_actions_at_90s(market):
    env = FXTradingEnv(market, delay_s=90.0)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.shape == (63,)
    obs, *_ = env.step(2)
    obs, *_ = env.step(0)
    assert obs[-2:].tolist() == [-1.0, 1.0]  # newest first

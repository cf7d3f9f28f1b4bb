"""Delayed FQI: FQI whose rewards are paid at the delayed fills, worked by hand.

The hand-made market: every bar moves ``U`` pips open to close, up and down in turn
(each bar opens where the previous one closed), and the first 10 s of every bar make
the whole move (a fill model whose price 10 s into a bar is already its close). The
agent sees the last one-minute change ``r = +-U`` at each bar close.

- Undelayed (fills at the open, the previous close), holding ``a`` over bar ``j``
  earns ``a * move_j = -a * r``: the expert follows the mean-reversion signal,
  ``a = -sign(r)``, and earns ``U`` a minute less the flips.
- 10 s late, the order fills at bar ``j``'s close, after its move, and is held until
  bar ``j + 1``'s close: it earns ``a * move_{j+1} = a * r``. The signal-follower
  (the naive expert) now *loses* ``U`` a minute; the delayed optimum is
  ``a = +sign(r)``, which earns ``U`` a minute less a full spread per flip.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame, exact_xgb

from fxdelay.backtest import rollout, run_backtest
from fxdelay.common.errors import ConfigError
from fxdelay.learning.delayed_fqi import delayed_fqi_config
from fxdelay.learning.expert import ExpertConfig, load_expert, train_expert
from fxdelay.learning.fqi import FQIConfig
from fxdelay.market import MarketConfig, build_market
from fxdelay.market.prices import KNOTS, CalibratedPriceModel

PIP = 1e-4
U = 2.0  # pips per bar
SPREAD = 0.2 * PIP
STEPS = 10


def front_run_market(days: int = 8):
    frames = []
    for d in range(days):
        n = 5 + STEPS + 5
        sign = np.where((np.arange(n) + d) % 2 == 0, 1.0, -1.0)
        moves = sign * U * PIP
        closes = 1.1 + np.cumsum(moves)
        frames.append(bars_frame(closes - moves, closes, start=f"2019-01-{2 + d:02d} 06:55"))
    cfg = MarketConfig(
        spread=SPREAD,
        delay_s=10.0,
        session_start="07:00",
        session_end=f"07:{STEPS:02d}",
        state="returns",
        returns_minutes=(1,),
    )
    market = build_market(cfg, bars=pd.concat(frames))
    # the whole move in the first 10 s: coef(f) = (1, 0) from the 10-s knot on
    coef = np.zeros((KNOTS + 1, 2))
    coef[1] = (0.5, 0.0)
    coef[2:] = (1.0, 0.0)
    return dataclasses.replace(market, price_model=CalibratedPriceModel(coef=coef), _cache={})


def hand_daily(market, actions: np.ndarray) -> np.ndarray:
    """Daily return (%) of ``actions`` under the 10-s fills, by a plain loop over the
    bars: the fill bid 10 s into bar j is bar j's close."""
    grid = market.grid
    out = []
    for d in range(market.n_days):
        total, pos = 0.0, 0.0
        for j in range(market.steps + 1):
            m = market.decision_idx[d, j]
            mid = grid.close[m] + SPREAD / 2
            a = float(actions[d, j]) if j < market.steps else 0.0
            total -= abs(a - pos) * (SPREAD / 2) / mid
            if j < market.steps:
                nxt = grid.close[market.decision_idx[d, j + 1]] + SPREAD / 2
                total += a * (nxt - mid) / mid
            pos = a
        out.append(100 * total)
    return np.array(out)


FQI = FQIConfig(gamma=0.9, iterations=3, xgb=exact_xgb(n_estimators=20, max_depth=6))


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    m = front_run_market()
    root = tmp_path_factory.mktemp("dfqi")
    base = ExpertConfig(market=m.config, fqi=FQI, train_years=(2019,), validation_year=2020)
    expert = train_expert(base, 0, m, m, root)
    dcfg = delayed_fqi_config(base, 10.0, price_model="linear")
    delayed = train_expert(dcfg, 0, m, m, root)
    return m, expert, delayed, root, dcfg


def test_delayed_fqi_learns_the_delayed_optimum_and_the_expert_does_not(trained):
    m, expert, delayed, _, _ = trained
    r = m.agent_features()[..., 0]  # the last one-minute change, +-U pips
    assert set(np.round(np.abs(r), 6).ravel()) == {U}
    e_acts, _ = rollout(expert.table(m), 1)
    d_acts, _ = rollout(delayed.table(m), 1)
    np.testing.assert_array_equal(e_acts, -np.sign(r))  # the signal-follower
    np.testing.assert_array_equal(d_acts, np.sign(r))  # the delayed optimum
    # by hand: U pips a minute less a full spread a flip (half at entry and at the close)
    per_day = (STEPS * U * PIP - STEPS * SPREAD) / 1.1 * 100
    naive = run_backtest(m, expert.table(m), delay_s=10.0)
    dfqi = run_backtest(m, delayed.table(m), delay_s=10.0)
    np.testing.assert_allclose(dfqi.daily.to_numpy(), hand_daily(m, d_acts), rtol=1e-9)
    np.testing.assert_allclose(naive.daily.to_numpy(), hand_daily(m, e_acts), rtol=1e-9)
    np.testing.assert_allclose(dfqi.daily.to_numpy(), per_day, rtol=2e-3)
    np.testing.assert_allclose(
        naive.daily.to_numpy(), -per_day - 2 * STEPS * SPREAD / 1.1 * 100, rtol=2e-3
    )
    # and without delay the expert is the better one: each is optimal in its own problem
    undelayed = run_backtest(m, expert.table(m), delay_s=0.0)
    assert undelayed.daily.sum() > 0 > naive.daily.sum()


def test_delayed_fqi_is_stored_apart_and_selected_under_the_delay(trained):
    m, expert, delayed, root, dcfg = trained
    assert dcfg.folder_name().startswith("delayed-fqi-")
    assert dcfg.folder_name() != expert.config.folder_name()
    # the expert's folder name is what it was before delayed FQI existed (key unchanged)
    assert "fill_delay_s" not in expert.config.key()
    folder = root / "models" / dcfg.folder_name() / "seed0"
    again = load_expert(folder, expect=dcfg)
    assert again.config.fill_delay_s == 10.0
    # every iteration was scored on the validation market under the 10-s fills
    np.testing.assert_array_equal(again.table(m), delayed.table(m))
    assert all(row["validation_return_pct"] > 0 for row in delayed.scores)
    best = max(delayed.scores, key=lambda r: r["validation_return_pct"])
    assert delayed.iteration == best["iteration"]


def test_delayed_fqi_refusals():
    base = ExpertConfig()
    with pytest.raises(ConfigError, match="0 < delay <= 60"):
        delayed_fqi_config(base, 61.0)
    with pytest.raises(ConfigError, match=r"\[0, 60\]"):
        dataclasses.replace(base, fill_delay_s=75.0)

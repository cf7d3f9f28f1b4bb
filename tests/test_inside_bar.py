"""No look-ahead inside a bar: the price known at a fill instant is the bar's open.

Minute bars say nothing about where the price was 10 s into a bar, so what an
observer at ``D_j + delay`` may know is the open of the bar holding that instant
(docs/design.md §2, §7). The fill itself may lie anywhere on the bar (the line, a bridge,
the calibrated curve); no state may be built from it. Two independent checks:

- hand-made bars whose open, 1/6-line and close all differ, with the known prices
  and the feature windows worked by hand;
- a scramble that cuts *inside* the bar holding a fill instant (its high, low,
  close and every later bar change, its open does not): nothing an observer at
  that instant may know can change, while the fill price does.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame

from fxdelay.data import load_bars
from fxdelay.market import MarketConfig, build_market

PIP = 1e-4

# Bars from 06:55 (index 0) in pips above 1.1; each moves 6 or 12 pips so that the
# line at 1/6 of the bar (the 10-s fill) is a whole pip, and each opens away from the
# previous close, so that the open, the line and the close of every bar differ.
#          06:55 06:56 06:57 06:58 06:59 07:00 07:01 07:02 07:03 07:04 07:05
OPENS = [10, 14, 9, 20, 15, 25, 22, 30, 21, 35, 28]
CLOSES = [16, 8, 21, 14, 27, 19, 34, 18, 33, 29, 40]
LINE = [11, 13, 11, 19, 17, 24, 24, 28, 23, 34, 30]  # open + (close - open) / 6, by hand


def hand_market(model: str = "linear", delay_s: float = 10.0):
    bars = bars_frame(1.1 + np.array(OPENS) * PIP, 1.1 + np.array(CLOSES) * PIP)
    cfg = MarketConfig(
        spread=0.0,
        delay_s=delay_s,
        session_start="07:00",
        session_end="07:03",
        window=3,
        state="lags",
        price_model=model,
    )
    return build_market(cfg, bars=bars)


def test_hand_made_bars_open_line_and_close_all_differ():
    for k in range(len(OPENS)):  # the premise of every check below
        assert len({OPENS[k], LINE[k], CLOSES[k]}) == 3
        assert OPENS[k] + (CLOSES[k] - OPENS[k]) / 6 == LINE[k]
        if k:
            assert OPENS[k] != CLOSES[k - 1]


@pytest.mark.parametrize("model", ["linear", "bridge", "bridge:5"])
def test_price_known_inside_a_bar_is_its_open(model):
    """Decisions at 07:00, 07:01, 07:02 (bars 5, 6, 7) and the forced close at 07:03."""
    m = hand_market(model)
    pm, idx = m.price_model, m.decision_idx[0]

    def pips(x):
        return np.round((x - 1.1) / PIP, 6).tolist()

    # 10 s into bars 5..8: their opens, never the line (24, 24, 28, 23) nor the close
    assert pips(pm.bid_series(m.grid, 10.0, "known")[idx]) == [25, 22, 30, 21]
    # 30 s in: still the open, whatever the fraction
    assert pips(pm.bid_series(m.grid, 30.0, "known")[idx]) == [25, 22, 30, 21]
    # 70 s = one bar later, 10 s in: the next bars' opens
    assert pips(pm.bid_series(m.grid, 70.0, "known")[idx]) == [22, 30, 21, 35]
    # on a boundary: the close of the bar that just ended
    assert pips(pm.bid_series(m.grid, 0.0, "known")[idx]) == [27, 19, 34, 18]
    assert pips(pm.bid_series(m.grid, 60.0, "known")[idx]) == [19, 34, 18, 33]
    if model == "linear":  # the fill is on the line
        assert pips(m.fill_bid()[0]) == [24, 24, 28, 23]
        assert pips(pm.bid_series(m.grid, 70.0, "fill")[idx]) == [24, 28, 23, 34]


@pytest.mark.parametrize("model", ["linear", "bridge"])
def test_undelayed_and_agent_features_by_hand(model):
    """Window of 3 one-minute changes ending at the decision minute, in pips.

    At the fill instant 07:0j:10 the known series is the opens, so the window at
    07:00 holds open[3] - open[2], open[4] - open[3], open[5] - open[4]. At the bar
    close 07:0j:00 it is the closes, shifted by one bar.
    """
    m = hand_market(model)
    o, c = OPENS, CLOSES
    undelayed = [[o[k - 2] - o[k - 3], o[k - 1] - o[k - 2], o[k] - o[k - 1]] for k in (5, 6, 7)]
    agent = [[c[k - 3] - c[k - 4], c[k - 2] - c[k - 3], c[k - 1] - c[k - 2]] for k in (5, 6, 7)]
    assert undelayed == [[11, -5, 10], [-5, 10, -3], [10, -3, 8]]  # worked by hand
    assert agent == [[13, -7, 13], [-7, 13, -8], [13, -8, 15]]
    hours = [7.0, 7 + 1 / 60, 7 + 2 / 60]
    u, a = m.undelayed_features(), m.agent_features()
    np.testing.assert_allclose(u[0, :, :3], undelayed, atol=1e-4)
    np.testing.assert_allclose(a[0, :, :3], agent, atol=1e-4)
    np.testing.assert_allclose(u[0, :, 3], hours, atol=1e-6)
    np.testing.assert_allclose(a[0, :, 3], hours, atol=1e-6)
    # the same window 30 s in: the open is still all that is known
    np.testing.assert_allclose(m.undelayed_features(30.0)[0, :, :3], undelayed, atol=1e-4)
    # with no delay the undelayed state is the agent's own
    np.testing.assert_array_equal(m.undelayed_features(0.0), a)


def test_ninety_second_delay_knows_the_next_bar_open():
    """07:0j + 90 s lies 30 s into bar j + 1: the window ends with that bar's open."""
    m = hand_market(delay_s=90.0)
    o = OPENS
    want = [[o[k - 1] - o[k - 2], o[k] - o[k - 1], o[k + 1] - o[k]] for k in (5, 6, 7)]
    assert want == [[-5, 10, -3], [10, -3, 8], [-3, 8, -9]]
    np.testing.assert_allclose(m.undelayed_features()[0, :, :3], want, atol=1e-4)


# -------------------------------------------------------------------- scramble inside a bar


@pytest.fixture(scope="module")
def june_bars(eurusd_store):
    return load_bars("EURUSD", start="2019-06-05", end="2019-06-20", data_dir=eurusd_store)


@pytest.mark.parametrize(
    "model, delay_s",
    [
        ("linear", 10.0),
        ("linear", 30.0),
        ("linear", 90.0),
        ("bridge", 10.0),
        ("bridge:3", 90.0),
        ("calibrated", 10.0),
    ],
)
def test_scramble_inside_the_bar_of_a_fill(june_bars, request, eurusd_store, model, delay_s):
    """Cut at the fill instant of the 11:17 decision, inside the bar holding it: that
    bar keeps its open, its high, low and close change, as does every later bar."""
    cfg = MarketConfig(delay_s=delay_s, price_model=model, state="lags+returns")
    ticks = None
    if model == "calibrated":  # fitted on the store's tick-day bars both times
        from fxdelay.data import load_ticks

        ticks = load_ticks(data_dir=request.getfixturevalue("tick_store"))
    decision = pd.Timestamp("2019-06-12 11:17", tz="UTC")
    cut = decision + pd.Timedelta(seconds=delay_s)
    bar = cut.floor("min")  # the bar holding the fill instant
    assert bar < cut < bar + pd.Timedelta(minutes=1)
    base = build_market(cfg, 2019, bars=june_bars, ticks=ticks, data_dir=eurusd_store)
    shifted = june_bars.copy()
    later = shifted.index >= bar
    rng = np.random.default_rng(1)
    for col in ("open", "high", "low", "close"):
        shifted.loc[later, col] = shifted.loc[later, col] * (1 + rng.normal(0, 1e-3, later.sum()))
    shifted.loc[bar, "open"] = june_bars.loc[bar, "open"]  # known from the bar's start on
    assert shifted.loc[bar, "close"] != june_bars.loc[bar, "close"]
    other = build_market(cfg, 2019, bars=shifted, ticks=ticks, data_dir=eurusd_store)
    if model == "calibrated":
        np.testing.assert_array_equal(base.price_model.coef, other.price_model.coef)

    times = base.decision_times().tz_localize(None).to_numpy().reshape(base.n_days, base.steps)
    cut64 = cut.tz_localize(None).to_datetime64()
    fill_known = times + np.timedelta64(int(delay_s * 1e9), "ns") <= cut64
    d = base.days.get_loc(pd.Timestamp("2019-06-12", tz="UTC"))
    j = (decision.hour * 60 + decision.minute) - cfg.session_start_min
    assert times[d, j] == decision.tz_localize(None).to_datetime64()
    assert fill_known[d, j] and not fill_known[d, j + 1]  # the cut is this decision's fill

    ua, ub = base.undelayed_features(), other.undelayed_features()
    np.testing.assert_array_equal(ua[fill_known], ub[fill_known])
    np.testing.assert_array_equal(ua[d, j], ub[d, j])  # the state at the cut itself
    assert not np.array_equal(ua[~fill_known], ub[~fill_known])  # the scramble is seen
    fa, fb = base.agent_features(), other.agent_features()
    np.testing.assert_array_equal(fa[times <= cut64], fb[times <= cut64])
    # the fill at the cut lies on the bar (the line, a bridge, the curve): it may change,
    # and here it does, which shows the scramble reached inside the bar
    assert base.fill_bid()[d, j] != other.fill_bid()[d, j]
    # prices known at the fill instants up to the cut are the same, exactly
    kb = base.price_model.bid_series(base.grid, delay_s, "known")
    ko = other.price_model.bid_series(other.grid, delay_s, "known")
    idx = base.decision_idx[:, :-1][fill_known]
    np.testing.assert_array_equal(kb[idx], ko[idx])

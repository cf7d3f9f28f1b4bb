"""Accounting rules of docs/design.md §3, each with numbers worked by hand."""

from __future__ import annotations

import numpy as np
import pytest
from market_helpers import constant_market, ramp_market

from fxdelay.backtest import reference_actions, rollout, run_backtest
from fxdelay.backtest.engine import flat_history
from fxdelay.common.errors import ConfigError

PRICE, SPREAD = 1.1, 1e-4
MID = PRICE + SPREAD / 2  # positions are marked at mid = bid + spread / 2
HALF = (SPREAD / 2) / MID  # cost of one unit of position change


def actions(*rows):
    return np.array([rows], dtype=np.int8)


def test_flat_policy_earns_exactly_zero():
    m = constant_market()
    r = run_backtest(m, reference_actions("flat", m.n_days, m.steps))
    assert r.frame["reward"].sum() == 0.0
    assert r.stats["Return [%]"] == 0.0
    assert r.stats["# Trades"] == 0


def test_round_trip_long_then_flat_loses_one_spread():
    m = constant_market()
    r = run_backtest(m, actions(1, 0, 0, 0, 0))
    assert r.frame["reward"].sum() == pytest.approx(-SPREAD / MID, rel=1e-12)
    # entry half spread at step 0, exit half spread at step 1
    np.testing.assert_allclose(r.frame["cost"].to_numpy(), [HALF, HALF, 0, 0, 0], rtol=1e-12)
    assert len(r.trades) == 1
    assert r.trades["pnl_pct"].iloc[0] == pytest.approx(-100 * SPREAD / MID)
    assert r.trades["holding_min"].iloc[0] == 1.0


def test_flip_long_to_short_pays_a_full_spread():
    m = constant_market()
    r = run_backtest(m, actions(1, -1, -1, -1, -1))
    cost = r.frame["cost"].to_numpy()
    assert cost[1] == pytest.approx(SPREAD / MID)  # the flip: two units traded
    # entry, flip, forced close: 1/2 + 1 + 1/2 spreads
    assert r.frame["reward"].sum() == pytest.approx(-2 * SPREAD / MID)
    assert list(r.trades["side"]) == ["long", "short"]
    assert r.trades["pnl_pct"].sum() == pytest.approx(r.stats["Return [%]"])


def test_forced_close_at_session_end():
    m = constant_market()
    r = run_backtest(m, actions(0, 0, 0, 0, 1))
    cost = r.frame["cost"].to_numpy()
    # the last step opens (half spread) and is closed by force after it (half spread)
    assert cost[-1] == pytest.approx(2 * HALF)
    assert r.trades["exit_time"].iloc[0].strftime("%H:%M") == "07:05"


def test_ten_second_fill_on_a_known_price_path():
    # Every bar rises 6 pips from open to close, the next opens at that close:
    # bar at 07:00 opens 1.1030 and closes 1.1036. A decision at 07:00 fills 10 s
    # later, 1/6 into that bar, at 1.1031; the next fill (07:01 + 10 s) at 1.1037.
    m, bars = ramp_market(delay_s=10.0)
    r = run_backtest(m, actions(1, 0, 0))
    fills = r.frame["fill_bid"].to_numpy()
    np.testing.assert_allclose(fills, [1.1031, 1.1037, 1.1043], atol=1e-12)
    assert r.frame["reward"].iloc[0] == pytest.approx((1.1037 - 1.1031) / 1.1031, rel=1e-12)
    assert r.frame["fill_time"].iloc[0].strftime("%H:%M:%S") == "07:00:10"
    # without the delay the same order fills at the bar's open, 1.1030
    r0 = run_backtest(m, actions(1, 0, 0), delay_s=0.0)
    assert r0.frame["fill_bid"].iloc[0] == pytest.approx(1.1030)
    assert r0.frame["reward"].iloc[0] == pytest.approx((1.1036 - 1.1030) / 1.1030, rel=1e-12)


def test_ninety_second_delay_fills_half_way_into_the_second_bar():
    m, _ = ramp_market(delay_s=90.0)
    r = run_backtest(m, actions(1, 0, 0))
    # 07:00 + 90 s = 07:01:30, half-way through the bar opening 1.1036
    assert r.frame["fill_bid"].iloc[0] == pytest.approx(1.1039)
    assert m.config.n_pending == 2


def test_rollout_follows_the_previous_action():
    # table[j, h]: from flat go long; from long go short; from short go flat
    table = np.zeros((1, 4, 3), dtype=np.int8)
    table[..., 1] = 1
    table[..., 2] = -1
    table[..., 0] = 0
    acts, hist = rollout(table, 1)
    assert acts.tolist() == [[1, -1, 0, 1]]
    assert hist.tolist() == [[1, 2, 0, 1]]


def test_rollout_with_two_pending_actions():
    # action = the one two steps back, except from all-flat history go long
    n = 2
    hist_prev2 = np.arange(9) % 3 - 1  # a_{j-2} is the least significant digit
    table = np.broadcast_to(hist_prev2, (1, 5, 9)).astype(np.int8).copy()
    table[..., 4] = 1  # (flat, flat)
    acts, _ = rollout(table, n)
    # (0,0)->1; hist (1,0)->a_{j-2}=0; (0,1)->1; (1,0)->0 ...
    assert acts.tolist() == [[1, 0, 1, 0, 1]]


def test_stats_on_a_hand_made_series():
    m = constant_market()
    r = run_backtest(m, actions(1, 1, 0, -1, 0))
    assert r.stats["# Trades"] == 2
    assert r.stats["Exposure Time [%]"] == pytest.approx(60.0)
    assert r.stats["Long Time [%]"] == pytest.approx(40.0)
    assert r.stats["Turnover per Day [x notional]"] == pytest.approx(4.0)
    assert r.stats["Avg. Holding [min]"] == pytest.approx(1.5)
    assert r.stats["Max. Drawdown [%]"] == pytest.approx(-4 * HALF * 100)
    assert r.stats["Win Rate [%]"] == 0.0
    assert r.frame["pnl_usd"].sum() == pytest.approx(-4 * HALF * m.config.invested_usd)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((2, 5), np.int8),
        np.zeros((1, 4), np.int8),
        np.full((1, 5), 2, np.int8),
        np.zeros((1, 5, 2), np.int8),
    ],
)
def test_action_table_that_does_not_match_is_refused(bad):
    m = constant_market()
    with pytest.raises(ConfigError):
        run_backtest(m, bad)


def test_parquet_holds_the_hand_worked_pnl_of_a_policy_still_short_at_the_close(tmp_path):
    """Ramp (bars rise 6 pips each, no gaps), spread 0.2 pip, 10-s delay. Fills 1/6 into
    bars 07:00-07:03: bids 1.1031, 1.1037, 1.1043 and, for the forced close at 07:03:10,
    1.1049; mids 0.1 pip higher. Long, then short twice: still short at the session end,
    closed by force at the 07:03:10 mid, paying half a spread there.

      step 0  +1 from 0:   +6 pips on 1.10311, entry half spread  1e-5 / 1.10311
      step 1  -1 from +1:  -6 pips on 1.10371, flip (two halves)  2e-5 / 1.10371
      step 2  -1, closed:  -6 pips on 1.10431, forced close       1e-5 / 1.10491
    """
    import pandas as pd

    m, _ = ramp_market(spread=2e-5)
    r = run_backtest(m, actions(1, -1, -1))
    f = pd.read_parquet(r.to_parquet(tmp_path / "minutes.parquet"))
    mids = [1.10311, 1.10371, 1.10431, 1.10491]
    pnl = [6e-4 / 1.10311, -6e-4 / 1.10371, -6e-4 / 1.10431]
    cost = [1e-5 / 1.10311, 2e-5 / 1.10371, 1e-5 / 1.10491]
    reward = [p - c for p, c in zip(pnl, cost, strict=True)]
    np.testing.assert_allclose(f["fill_bid"], [1.1031, 1.1037, 1.1043], rtol=0, atol=1e-12)
    np.testing.assert_allclose(f["mid"], mids[:3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(f["mid_next"], mids[1:], rtol=0, atol=1e-12)
    assert f["position"].tolist() == [1, -1, -1] and f["trade"].tolist() == [1, -2, 0]
    np.testing.assert_allclose(f["pnl"], pnl, rtol=1e-9)
    np.testing.assert_allclose(f["cost"], cost, rtol=1e-9)
    np.testing.assert_allclose(f["reward"], reward, rtol=1e-9)
    np.testing.assert_allclose(f["pnl_usd"], np.array(reward) * 100_000, rtol=1e-9)
    np.testing.assert_allclose(f["equity_pct"], np.cumsum(reward) * 100, rtol=1e-9)
    total = 100 * sum(reward)  # 0.0534852 - 0.0561742 - 0.0543326 - 0.0009051 (%)
    assert total == pytest.approx(-0.0579267, abs=1e-6)
    assert r.stats["Return [%]"] == pytest.approx(total, rel=1e-9)
    assert r.daily.iloc[0] == pytest.approx(total, rel=1e-9)
    # two trades: the long closed by the flip, the short closed by force at 07:03
    t = r.trades
    assert t["side"].tolist() == ["long", "short"]
    assert [x.strftime("%H:%M") for x in t["exit_time"]] == ["07:01", "07:03"]
    long_pnl = (6e-4 - 1e-5) / 1.10311 - 1e-5 / 1.10371
    short_pnl = -6e-4 / 1.10371 - 1e-5 / 1.10371 - 6e-4 / 1.10431 - 1e-5 / 1.10491
    np.testing.assert_allclose(t["pnl_pct"], [100 * long_pnl, 100 * short_pnl], rtol=1e-9)
    np.testing.assert_allclose(t["holding_min"], [1.0, 2.0])


# ----------------------------------------------------------------- pinned by hand (issue 14)
# Each test below kills survivors of the mutation run (see /work/notes/s2/wt-d.md).


def test_flat_history_is_an_integer_index():
    # (1, 1, ..., 1) in base 3: 1, 1 + 3, 1 + 3 + 9
    assert [flat_history(n) for n in (1, 2, 3)] == [1, 4, 13]
    assert np.arange(27)[flat_history(3)] == 13  # usable as an index


def test_rollout_defaults_to_one_pending_action_and_names_a_bad_shape():
    table = np.zeros((1, 4, 3), dtype=np.int8)
    table[..., 1], table[..., 2] = 1, -1  # from flat go long, from long go short, ...
    assert rollout(table)[0].tolist() == [[1, -1, 0, 1]]
    with pytest.raises(
        ConfigError, match=r"^a policy table needs shape \(days, steps, 3\), got \(1, 4, 2\)$"
    ):
        rollout(np.zeros((1, 4, 2), np.int8))


def test_a_table_of_three_pending_actions_is_rolled_out():
    """27 histories: long when the last three actions were flat (history 1 + 3 + 9 = 13),
    flat otherwise. From flat: long, then three flats, then long again."""
    m = constant_market()
    table = np.zeros((1, 5, 27), np.int8)
    table[..., 13] = 1
    r = run_backtest(m, table)
    assert r.frame["position"].tolist() == [1, 0, 0, 0, 1]


def test_refused_policies_are_one_clear_sentence():
    m = constant_market()
    with pytest.raises(
        ConfigError, match="^the action table has 2 days x 5 steps, but the market has 1 x 5$"
    ):
        run_backtest(m, np.zeros((2, 5), np.int8))
    with pytest.raises(
        ConfigError, match=r"^actions must be -1 \(short\), 0 \(flat\) or \+1 \(long\)$"
    ):
        run_backtest(m, np.full((1, 5), 2, np.int8))


def test_result_names_its_index_series_and_delay(tmp_path):
    import pandas as pd

    m = constant_market()
    r = run_backtest(m, actions(1, 0, 0, 0, 0), delay_s=0.0)
    assert r.frame.index.name == "time"
    assert r.frame.attrs["delay_s"] == 0.0
    assert r.daily.name == "return_pct"
    assert r.meta["delay_s"] == 0.0 and r.meta["years"] == [2019]
    assert r.meta["config"] is m.config
    # the parquet goes into folders that do not exist yet, its index a "time" column
    path = r.to_parquet(tmp_path / "a" / "b" / "minutes.parquet")
    back = pd.read_parquet(path)
    assert back.index.name == "time"
    assert back.index[0] == pd.Timestamp("2019-01-02 07:00", tz="UTC")
    assert back["position"].tolist() == [1, 0, 0, 0, 0]

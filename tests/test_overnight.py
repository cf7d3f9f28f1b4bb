"""Sessions that cross midnight UTC (``--session 22:00-06:00``): the decision day is the
day the session starts, and the accounting runs on across midnight, worked by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame

from fxdelay.backtest import run_backtest
from fxdelay.cli.main import main
from fxdelay.common.errors import ConfigError
from fxdelay.market import MarketConfig, build_market

SPREAD = 1e-4


def midnight_market(delay_s: float = 10.0):
    """Bars from 2019-01-02 23:50 (a Wednesday); bar k opens at 1.1 + 6k pips and closes
    6 pips higher, where bar k + 1 opens. Session 23:58-00:02: four decisions, two on
    each side of midnight."""
    k = np.arange(20)
    opens = 1.1 + k * 6e-4
    bars = bars_frame(opens, opens + 6e-4, start="2019-01-02 23:50")
    cfg = MarketConfig(
        spread=SPREAD, delay_s=delay_s, session_start="23:58", session_end="00:02", window=3
    )
    return build_market(cfg, bars=bars)


def test_overnight_config_counts_steps_across_midnight():
    cfg = MarketConfig(session_start="22:00", session_end="06:00")
    assert cfg.overnight and cfg.steps_per_day == 8 * 60
    assert not MarketConfig().overnight and MarketConfig().steps_per_day == 600
    assert MarketConfig(session_start="00:00", session_end="24:00").steps_per_day == 1440
    with pytest.raises(ConfigError, match="empty"):
        MarketConfig(session_start="07:00", session_end="07:00")
    with pytest.raises(ConfigError, match="end of the day"):
        MarketConfig(session_start="24:00", session_end="06:00")


def test_the_session_belongs_to_the_day_it_starts():
    m = midnight_market()
    assert list(m.days.strftime("%Y-%m-%d")) == ["2019-01-02"] and m.steps == 4
    times = m.decision_times().strftime("%m-%d %H:%M")
    assert list(times) == ["01-02 23:58", "01-02 23:59", "01-03 00:00", "01-03 00:01"]
    # the time-of-day feature keeps counting past midnight: 23.97, 23.98, 24.0, 24.02 h
    np.testing.assert_allclose(
        m.agent_features()[0, :, -1], (23 * 60 + 58 + np.arange(4)) / 60, rtol=1e-6
    )


def test_accounting_across_midnight_by_hand():
    """Long from 23:58 to 00:01, flat after. A decision at D fills 10 s later, 1/6 into
    the bar at D: open + 1 pip. Fills (bid): 23:58:10 1.1049, 23:59:10 1.1055,
    00:00:10 1.1061, 00:01:10 1.1067 (and the forced close at 00:02:10, 1.1073).
    Mid = bid + half a spread. Reward r_j = a_j (p_{j+1} - p_j) / p_j - |a_j - a_{j-1}|
    (spread / 2) / p_j."""
    m = midnight_market()
    r = run_backtest(m, np.array([[1, 1, 1, 0]], dtype=np.int8))
    np.testing.assert_allclose(
        r.frame["fill_bid"].to_numpy(), [1.1049, 1.1055, 1.1061, 1.1067], atol=1e-12
    )
    p = np.array([1.1049, 1.1055, 1.1061, 1.1067]) + SPREAD / 2
    half = SPREAD / 2
    by_hand = [
        (p[1] - p[0]) / p[0] - half / p[0],  # enter long at 23:58:10, pay half a spread
        (p[2] - p[1]) / p[1],  # hold through midnight
        (p[3] - p[2]) / p[2],
        -half / p[3],  # back to flat at 00:01:10
    ]
    np.testing.assert_allclose(r.frame["reward"].to_numpy(), by_hand, rtol=1e-12)
    # one day of P&L, booked on the day the session started
    assert list(r.daily.index.strftime("%Y-%m-%d")) == ["2019-01-02"]
    assert r.daily.iloc[0] == pytest.approx(100 * sum(by_hand), rel=1e-12)
    t = r.trades.iloc[0]
    assert t["side"] == "long" and t["holding_min"] == 3.0
    # trades are stamped with their decision instants, the first before midnight
    assert t["entry_time"] == pd.Timestamp("2019-01-02 23:58", tz="UTC")
    assert t["exit_time"] == pd.Timestamp("2019-01-03 00:01", tz="UTC")


def test_a_position_open_at_the_session_end_is_closed_after_midnight():
    m = midnight_market()
    r = run_backtest(m, np.array([[0, 0, 0, -1]], dtype=np.int8))
    p3, p4 = 1.1067 + SPREAD / 2, 1.1073 + SPREAD / 2
    # short at 00:01:10 (half spread), forced flat at 00:02:10 (half spread)
    expected = -(p4 - p3) / p3 - (SPREAD / 2) / p3 - (SPREAD / 2) / p4
    assert r.frame["reward"].sum() == pytest.approx(expected, rel=1e-12)
    assert r.trades["exit_time"].iloc[0] == pd.Timestamp("2019-01-03 00:02", tz="UTC")


def test_overnight_sessions_on_the_real_year(eurusd_store):
    """22:00-06:00 on 2019: Sunday-night sessions exist (the week opens), Friday-night
    ones do not (it closes), and each session is eight hours from its start day."""
    m = build_market(
        MarketConfig(session_start="22:00", session_end="06:00"), 2019, data_dir=eurusd_store
    )
    assert m.steps == 480
    weekdays = set(m.days.day_of_week)
    assert 6 in weekdays and 4 not in weekdays and 5 not in weekdays  # Sun yes, Fri/Sat no
    assert m.days[0].year == 2019 and m.days[-1].year == 2019
    t = m.decision_times().to_numpy().reshape(m.n_days, m.steps)
    first, last = pd.DatetimeIndex(t[:, 0]), pd.DatetimeIndex(t[:, -1])
    assert (first.strftime("%H:%M") == "22:00").all() and (last.strftime("%H:%M") == "05:59").all()
    assert ((last.normalize() - first.normalize()).days == 1).all()
    assert (first.normalize().tz_localize(None) == m.days.tz_localize(None)).all()


def test_cli_accepts_an_overnight_session(tmp_path, capsys):
    """Parsing only: an overnight session is no longer refused (the store here is empty,
    so the command stops at the data, in one sentence)."""
    code = main(
        [
            "expert",
            "evaluate",
            "--year",
            "2019",
            "--session",
            "22:00-06:00",
            "--data-dir",
            str(tmp_path / "empty"),
            "--reports-dir",
            str(tmp_path / "r"),
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and "start must precede end" not in err and "session" not in err.lower()

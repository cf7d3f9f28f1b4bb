"""The backtest's statistics over several days, against numbers worked out by hand.

Four short sessions (07:00-07:04 UTC, four decisions a day, the fill 10 s into each
minute) on bars that are flat inside each minute (open = close), so the fill price is
the bar's price whatever the intra-bar model does. Mid prices p_0..p_4 (p_4 is the
forced-close fill at 07:04:10) and actions of each day:

    Wed 2019-01-02  p 1.0000 1.0010 1.0020 1.0020 1.0020   a +1 +1  0  0
    Thu 2019-01-03  p 1.0020 1.0010 1.0000 1.0010 1.0020   a +1  0 -1 -1   (short at the end)
    Fri 2019-01-04  p 1.0000 1.0030 1.0060 1.0030 1.0000   a +1 +1 -1 -1   (short at the end)
    Mon 2019-01-07  p 1.0050 1.0040 1.0040 1.0050 1.0060   a -1  0 +1 +1   (long at the end)

Spread 1 pip, so a unit of position change costs h / p = 0.5e-4 / p (docs/design.md §3).
The oracle below is a plain loop over these lists; the approximate values are written
next to each assertion.
"""

from __future__ import annotations

import math
import statistics

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame, constant_market

from fxdelay.backtest import run_backtest
from fxdelay.market import MarketConfig, build_market

SPREAD = 1e-4
H = SPREAD / 2
DAYS = ["2019-01-02", "2019-01-03", "2019-01-04", "2019-01-07"]
MIDS = [
    [1.0000, 1.0010, 1.0020, 1.0020, 1.0020],
    [1.0020, 1.0010, 1.0000, 1.0010, 1.0020],
    [1.0000, 1.0030, 1.0060, 1.0030, 1.0000],
    [1.0050, 1.0040, 1.0040, 1.0050, 1.0060],
]
ACTIONS = [
    [1, 1, 0, 0],
    [1, 0, -1, -1],
    [1, 1, -1, -1],
    [-1, 0, 1, 1],
]


def four_day_market():
    frames = []
    for day, p in zip(DAYS, MIDS, strict=True):
        # bars 06:55..07:09: five before the session at p_0, the session's five, five after
        bids = np.array([p[0]] * 5 + p + [p[-1]] * 5) - H
        frames.append(bars_frame(bids, bids, start=f"{day} 06:55"))
    cfg = MarketConfig(
        spread=SPREAD,
        delay_s=10.0,
        session_start="07:00",
        session_end="07:04",
        window=3,
        state="lags",
    )
    return build_market(cfg, bars=pd.concat(frames))


def oracle_rewards() -> list[list[float]]:
    """Step rewards r_j = a_j (p_{j+1} - p_j) / p_j - |a_j - a_{j-1}| h / p_j, a_{-1} = 0,
    and the forced close |a_3| h / p_4 charged to the last step."""
    days = []
    for p, a in zip(MIDS, ACTIONS, strict=True):
        r, prev = [], 0
        for j in range(4):
            r.append(a[j] * (p[j + 1] - p[j]) / p[j] - abs(a[j] - prev) * H / p[j])
            prev = a[j]
        r[-1] -= abs(prev) * H / p[4]
        days.append(r)
    return days


@pytest.fixture(scope="module")
def result():
    m = four_day_market()
    assert [d.date().isoformat() for d in m.days] == DAYS
    return run_backtest(m, np.array(ACTIONS, dtype=np.int8))


def test_returns_sharpe_and_sortino_over_four_days(result) -> None:
    r = oracle_rewards()
    daily = [100 * sum(day) for day in r]  # % of the invested amount
    # Wed: +0.095 + 0.0999 - 0.0050          = +0.18991 %
    # Thu: -0.1048 - 0.0050 - 0.1050 - 0.1049 = -0.31968 % (the short is closed by force)
    # Fri: +0.2950 + 0.2991 + 0.2883 + 0.2941 = +1.17648 % (the flip pays a full spread)
    # Mon: +0.0945 - 0.0050 + 0.0946 + 0.0945 = +0.27870 %
    assert daily == pytest.approx([0.189910, -0.319676, 1.176476, 0.278701], abs=5e-6)
    np.testing.assert_allclose(result.daily.to_numpy(), daily, rtol=1e-9)
    s = result.stats
    assert s["Days"] == 4 and s["Start"] == "2019-01-02" and s["End"] == "2019-01-07"
    total = sum(daily)  # simple returns: the notional is fixed, P&L adds up
    assert s["Return [%]"] == pytest.approx(total, rel=1e-9)  # ~1.3254 %
    # Annualised with the days the period trades per calendar year: 4 sessions over the
    # 6 calendar days Wed..Mon, i.e. 4 * 365.25 / 6 = 243.5 trading days a year.
    per_year = 4 * 365.25 / 6
    mean = total / 4  # ~0.33133 % a day
    assert s["Return (Ann.) [%]"] == pytest.approx(mean * per_year, rel=1e-9)  # ~80.68 %
    # Sharpe: mean over the sample standard deviation (n - 1) of the daily returns
    sd = math.sqrt(sum((d - mean) ** 2 for d in daily) / 3)  # ~0.6466 %
    assert sd == pytest.approx(statistics.stdev(daily))
    assert s["Sharpe Ratio (daily, ann.)"] == pytest.approx(
        mean / sd * math.sqrt(per_year), rel=1e-9
    )  # ~8.31
    # Sortino: downside deviation below 0 over all four days; only Thursday lost
    downside = math.sqrt(daily[1] ** 2 / 4)  # = 0.31968 / 2
    assert s["Sortino Ratio (daily, ann.)"] == pytest.approx(
        mean / downside * math.sqrt(per_year), rel=1e-9
    )  # ~32.34
    # costs: every unit of position change pays h / p at its fill
    units = 2 + 4 + 4 + 4  # Wed in/out; Thu in, out, in, forced out; Fri in, flip (2), forced
    assert s["Turnover per Day [x notional]"] == pytest.approx(units / 4)  # Mon as Thu
    costs = (
        100
        * H
        * (
            (1 / 1.0000 + 1 / 1.0020)
            + (1 / 1.0020 + 1 / 1.0010 + 1 / 1.0000 + 1 / 1.0020)
            + (1 / 1.0000 + 2 / 1.0060 + 1 / 1.0000)
            + (1 / 1.0050 + 1 / 1.0040 + 1 / 1.0040 + 1 / 1.0060)
        )
    )
    assert s["Costs [%]"] == pytest.approx(costs, rel=1e-9)  # ~0.0699 %


def test_drawdown_over_days(result) -> None:
    r = oracle_rewards()
    # Equity peaks after Wednesday's second minute (+0.095 + 0.0999 = 0.19491 %), falls by
    # Wednesday's exit cost and the whole of Thursday to its trough at Thursday's close,
    # and is first back above that peak after Friday's second minute.
    peak = 100 * (r[0][0] + r[0][1])
    trough = 100 * (sum(r[0]) + sum(r[1]))
    assert peak == pytest.approx(0.194905, abs=5e-6)
    assert trough == pytest.approx(-0.129770, abs=5e-6)
    assert result.stats["Max. Drawdown [%]"] == pytest.approx(-(peak - trough), rel=1e-9)
    # Under water from the peak (equity known after the 07:01 decision on Wednesday)
    # to the recovery (after the 07:01 decision on Friday): exactly two days. The later
    # dip (Monday's exit cost at 07:01, recovered at 07:02) lasts one minute.
    assert result.stats["Max. Drawdown Duration"] == str(pd.Timedelta(days=2))


def test_trades_win_rate_holding_and_exposure(result) -> None:
    r = oracle_rewards()
    # The trades, by hand: (day, first step, last step held); a flip ends one and starts
    # another, the forced close ends the last one of a day. Each trade's P&L is its
    # holding P&L less the half spreads paid entering and leaving.
    p = MIDS
    trades = [
        (0, 0, 1, r[0][0] + r[0][1] + r[0][2]),  # Wed long 07:00-07:02: win
        (1, 0, 0, r[1][0] + r[1][1]),  # Thu long 07:00-07:01: loss
        (1, 2, 3, r[1][2] + r[1][3]),  # Thu short 07:02-07:04 (forced close): loss
        # Fri long 07:00-07:02 pays its entry and half the flip: win
        (
            2,
            0,
            1,
            (p[2][1] - p[2][0]) / p[2][0]
            + (p[2][2] - p[2][1]) / p[2][1]
            - H / p[2][0]
            - H / p[2][2],
        ),
        # Fri short 07:02-07:04 pays the other half of the flip and the forced close: win
        (
            2,
            2,
            3,
            -(p[2][3] - p[2][2]) / p[2][2]
            - (p[2][4] - p[2][3]) / p[2][3]
            - H / p[2][2]
            - H / p[2][4],
        ),
        (3, 0, 0, r[3][0] + r[3][1]),  # Mon short 07:00-07:01: win
        (3, 2, 3, r[3][2] + r[3][3]),  # Mon long 07:02-07:04 (forced close): win
    ]
    pnl = [100 * t[3] for t in trades]
    assert sum(pnl) == pytest.approx(result.stats["Return [%]"], rel=1e-9)
    wins = [x > 0 for x in pnl]
    assert wins == [True, False, False, True, True, True, True]
    t = result.trades
    assert list(t["side"]) == ["long", "long", "short", "long", "short", "short", "long"]
    np.testing.assert_allclose(t["pnl_pct"].to_numpy(), pnl, rtol=1e-9, atol=1e-12)
    s = result.stats
    assert s["# Trades"] == 7
    assert s["Trades per Day"] == pytest.approx(7 / 4)
    assert s["Win Rate [%]"] == pytest.approx(100 * 5 / 7)  # ~71.43 %
    assert s["Avg. Trade [%]"] == pytest.approx(sum(pnl) / 7, rel=1e-9)
    # held 2, 1, 2, 2, 2, 1, 2 minutes: a trade lasts from its entry to its exit decision
    holding = [last - first + 1 for _, first, last, _ in trades]
    assert holding == [2, 1, 2, 2, 2, 1, 2]
    assert s["Avg. Holding [min]"] == pytest.approx(12 / 7)
    np.testing.assert_allclose(t["holding_min"].to_numpy(), holding)
    # the forced closes end at the session end, 07:04
    exits = t["exit_time"].dt.strftime("%m-%d %H:%M").tolist()
    assert exits[2] == "01-03 07:04" and exits[4] == "01-04 07:04" and exits[6] == "01-07 07:04"
    # in a position on 2 + 3 + 4 + 3 = 12 of the 16 minutes; long 2 + 1 + 2 + 2, short 0 + 2 + 2 + 1
    assert s["Exposure Time [%]"] == pytest.approx(100 * 12 / 16)
    assert s["Long Time [%]"] == pytest.approx(100 * 7 / 16)
    assert s["Short Time [%]"] == pytest.approx(100 * 5 / 16)


def test_drawdown_from_the_first_minute_counts_from_the_session_start() -> None:
    # Long from the 07:00 decision only, on a flat price: the entry's half spread puts the
    # account under water from the first fill (07:00:10) to the end of the period (the
    # 07:05:10 fill, the session being 07:00-07:05): five minutes, never recovered.
    m = constant_market()
    r = run_backtest(m, np.array([[1, 0, 0, 0, 0]], dtype=np.int8))
    assert r.stats["Max. Drawdown Duration"] == str(pd.Timedelta(minutes=5))
    # entering at 07:02 instead is under water from 07:02:10 to 07:05:10: three minutes
    r = run_backtest(m, np.array([[0, 0, 1, 0, 0]], dtype=np.int8))
    assert r.stats["Max. Drawdown Duration"] == str(pd.Timedelta(minutes=3))

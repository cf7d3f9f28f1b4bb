"""Speed of the market model and the backtest engine on one real year.

Run: ``python benchmarks/bench_backtest.py`` (uses the store in ./data or $FXDELAY_DATA;
import the series first). Prints the feature-table build time, the vectorised
backtest's time and bars/s, and its ratio against stepping ``FXTradingEnv`` and
against backtesting.py replaying the same positions, with the P&L shown equal. Writes
the figures with the machine's facts to ``docs/results/bench/backtest.json``.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import pandas as pd
from timing import timed, write_result

from fxdelay.backtest import run_backtest
from fxdelay.market import MarketConfig, build_market
from fxdelay.market.env import ACTIONS, FXTradingEnv

YEAR = 2019


def policy_table(market):
    """Fade the last one-minute move, else hold: a policy that trades ~100 times a day."""
    last = market.agent_features()[..., -2]
    table = np.empty((market.n_days, market.steps, 3), dtype=np.int8)
    for h, prev in enumerate((-1, 0, 1)):
        table[..., h] = np.where(last > 0.5, -1, np.where(last < -0.5, 1, prev))
    return table


def bench_env(market, table, days: int) -> tuple[float, float]:
    env = FXTradingEnv(market)
    t = time.perf_counter()
    total = 0.0
    obs, _ = env.reset(seed=0)
    for d in range(days):
        if d:
            obs, _ = env.reset()
        for j in range(market.steps):
            a = int(table[d, j, int(obs[-1]) + 1])
            obs, r, *_ = env.step(int(np.flatnonzero(ACTIONS == a)[0]))
            total += r
    return time.perf_counter() - t, total


def bench_backtesting_py(market, result, days: int) -> tuple[float, float, float]:
    """backtesting.py on the fill-instant mid prices, rebalanced to the fixed notional at
    every step (our accounting), costs off; compares the gross P&L."""
    from backtesting import Backtest, Strategy

    n = days * market.steps
    mid = result.frame["mid"].to_numpy()[:n]
    nxt = result.frame["mid_next"].to_numpy()[:n]
    pos = result.frame["position"].to_numpy()[:n].copy()
    # backtesting.py carries a position into the next bar's open; ours is closed at the
    # session end, so compare on the steps that do not cross a night
    last = np.zeros(n, bool)
    last[market.steps - 1 :: market.steps] = True
    pos[last] = 0
    idx = pd.date_range("2000-01-01", periods=n, freq="min")
    data = pd.DataFrame(
        {"Open": mid, "High": np.maximum(mid, nxt), "Low": np.minimum(mid, nxt), "Close": nxt},
        index=idx,
    )
    notional = 1e9  # whole units: rounding error ~1e-9

    class Replay(Strategy):
        def init(self):
            self.i = 0

        def next(self):
            i = len(self.data) - 1
            if self.position:
                self.position.close()
            if i + 1 < n and pos[i + 1] != 0:
                units = int(round(notional / mid[i + 1]))
                (self.buy if pos[i + 1] > 0 else self.sell)(size=units)

    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bt = Backtest(
            data, Replay, cash=1e12, commission=0.0, exclusive_orders=False, finalize_trades=True
        )
        stats = bt.run()
    elapsed = time.perf_counter() - t
    theirs = float(stats["Equity Final [$]"] - 1e12) / notional
    ret = (nxt - mid) / mid
    # backtesting.py first calls next() after bar 1 and fills at the following open:
    # steps 0 and 1 cannot be replayed
    ours = float((pos[2:] * ret[2:]).sum())
    return elapsed, theirs, ours


def main() -> None:
    cfg = MarketConfig()
    t_build, market = timed(lambda: build_market(cfg, YEAR), repeat=1)
    t_feat, _ = timed(
        lambda: (market._cache.clear(), market.agent_features(), market.undelayed_features()),
        repeat=3,
    )
    bars = market.n_days * market.steps
    print(f"{YEAR}: {market.n_days} sessions x {market.steps} minutes = {bars:,} decisions")
    print(f"market build (load + grid + sessions): {t_build:.2f} s")
    print(
        f"feature tables (agent + undelayed, {market.config.window + 1} columns, float32): {t_feat:.3f} s"
    )
    table = policy_table(market)
    t_bt, res = timed(lambda: run_backtest(market, table), repeat=3)
    print(
        f"vectorised backtest from a policy table: {t_bt:.3f} s = {bars / t_bt:,.0f} bars/s "
        f"({res.stats['# Trades']} trades, return {res.stats['Return [%]']:+.2f} %)"
    )
    figures = {
        "year": YEAR,
        "decisions": bars,
        "market_build_s": t_build,
        "feature_tables_s": t_feat,
        "backtest_s": t_bt,
        "backtest_bars_per_s": bars / t_bt,
    }
    # a full day-year of 24 h bars, for the ~372k-bar figure
    cfg24 = MarketConfig(session_start="00:00", session_end="24:00", min_session_coverage=0.3)
    m24 = build_market(cfg24, YEAR)
    t24, r24 = timed(lambda: run_backtest(m24, policy_table(m24)), repeat=3)
    print(
        f"vectorised backtest, 24 h sessions ({m24.n_days * m24.steps:,} decisions): {t24:.3f} s = "
        f"{m24.n_days * m24.steps / t24:,.0f} bars/s"
    )
    figures["backtest_24h_decisions"] = m24.n_days * m24.steps
    figures["backtest_24h_bars_per_s"] = m24.n_days * m24.steps / t24
    days = 20
    t_env, env_total = bench_env(market, table, days)
    env_rate = days * market.steps / t_env
    print(
        f"gymnasium FXTradingEnv, {days} days stepped: {env_rate:,.0f} steps/s -> vectorised is "
        f"{(bars / t_bt) / env_rate:,.0f}x faster"
    )
    figures["env_steps_per_s"] = env_rate
    figures["vectorised_over_env"] = (bars / t_bt) / env_rate
    ours_env = res.frame["reward"].to_numpy()[: days * market.steps].sum()
    print(f"  same rewards: env {env_total:.12f} vs engine {ours_env:.12f}")
    bdays = 20
    t_btpy, theirs, ours = bench_backtesting_py(market, res, bdays)
    print(
        f"backtesting.py 0.6, {bdays} days replayed ({bdays * market.steps:,} bars): "
        f"{bdays * market.steps / t_btpy:,.0f} bars/s -> vectorised is {(bars / t_bt) / (bdays * market.steps / t_btpy):,.0f}x faster"
    )
    print(
        f"  gross P&L, fraction of notional: backtesting.py {theirs:.9f} vs fxdelay {ours:.9f} "
        f"(difference {abs(theirs - ours):.2e})"
    )
    figures["backtesting_py_bars_per_s"] = bdays * market.steps / t_btpy
    figures["vectorised_over_backtesting_py"] = (bars / t_bt) / (bdays * market.steps / t_btpy)
    figures["backtesting_py_pnl_difference"] = abs(theirs - ours)
    write_result("backtest", figures)


if __name__ == "__main__":
    main()

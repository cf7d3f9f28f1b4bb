"""The trained experts on a year, with and without the delay (``fxdelay expert
evaluate``): a quick look that never trains (a missing expert is one error)."""

from __future__ import annotations

import pandas as pd

from fxdelay.backtest.engine import run_backtest
from fxdelay.pipeline import Pipeline


def expert_backtests(cache: Pipeline, year: int) -> pd.DataFrame:
    """One row per seed and delay (0 s and the configured one): return, trades per day
    and Sharpe ratio of the seed's expert table replayed on ``year``."""
    market = cache.market(year)
    rows = []
    for seed in cache.config.seeds:
        table = cache.expert(seed, train_missing=False).table(market)
        for delay in sorted({0.0, cache.config.market.delay_s}):
            r = run_backtest(market, table, delay_s=delay)
            rows.append(
                {
                    "seed": seed,
                    "delay_s": delay,
                    "return_pct": float(r.stats["Return [%]"]),
                    "trades_per_day": float(r.stats["Trades per Day"]),
                    "sharpe": float(r.stats["Sharpe Ratio (daily, ann.)"]),
                }
            )
    return pd.DataFrame(rows)


__all__ = ["expert_backtests"]

"""Small synthetic markets with prices chosen so that results can be worked by hand."""

from __future__ import annotations

import numpy as np
import pandas as pd

from fxdelay.learning.fqi import XGBParams
from fxdelay.market import MarketConfig, build_market

DAY = "2019-01-02"  # a Wednesday


def bars_frame(opens, closes, start: str = f"{DAY} 06:55", spread=None) -> pd.DataFrame:
    """Minute bars from explicit opens/closes (high/low enclose them)."""
    opens = np.asarray(opens, dtype=float)
    closes = np.asarray(closes, dtype=float)
    idx = pd.date_range(pd.Timestamp(start, tz="UTC"), periods=len(opens), freq="min", name="time")
    df = pd.DataFrame(
        {
            "open": opens,
            "high": np.maximum(opens, closes),
            "low": np.minimum(opens, closes),
            "close": closes,
        },
        index=idx,
    )
    if spread is not None:
        df["spread"] = spread
    return df


def constant_market(
    price: float = 1.1, spread: float = 1e-4, steps: int = 5, delay_s: float = 10.0
):
    """One session of ``steps`` minutes from 07:00 on a flat price."""
    n = 5 + steps + 5
    bars = bars_frame(np.full(n, price), np.full(n, price))
    cfg = MarketConfig(
        spread=spread,
        delay_s=delay_s,
        session_start="07:00",
        session_end=f"07:{steps:02d}",
        window=3,
        state="lags",
    )
    return build_market(cfg, bars=bars)


def ramp_market(delay_s: float = 10.0, spread: float = 0.0):
    """Bars from 06:55; each bar opens at its index in pips above 1.1 and closes 6 pips
    higher... see the test for the exact path."""
    n = 20
    k = np.arange(n)
    opens = 1.1 + k * 6e-4
    closes = opens + 6e-4  # every bar rises 6 pips, open to close; next opens where it closed
    bars = bars_frame(opens, closes)
    cfg = MarketConfig(
        spread=spread,
        delay_s=delay_s,
        session_start="07:00",
        session_end="07:03",
        window=3,
        state="lags",
    )
    return build_market(cfg, bars=bars), bars


def exact_xgb(n_estimators: int, max_depth: int) -> XGBParams:
    """XGBoost settings whose trees fit each cell's mean exactly (step 1, no shrinkage,
    sampling or regularisation), so FQI's Q values can be worked by hand."""
    return XGBParams(
        n_estimators=n_estimators,
        max_depth=max_depth,
        learning_rate=1.0,
        min_child_weight=0.0,
        subsample=1.0,
        colsample_bytree=1.0,
        reg_lambda=0.0,
        nthread=1,
    )

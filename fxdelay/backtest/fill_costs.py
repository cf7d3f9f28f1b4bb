"""What the execution delay costs under each intra-bar fill model.

The same policies (action tables decided on what is known at the bar closes) are
replayed on markets that differ only in where an order filled inside the bar:
the straight line, the tick-calibrated model, seeded Brownian bridges and, where
ticks exist, the real ticks. Differences between the rows are the fill model's
alone. Returns are in basis points of the invested amount (1 bp = 0.01 %).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from fxdelay.backtest.engine import rollout, step_rewards
from fxdelay.market.market import Market

if TYPE_CHECKING:  # scipy is imported only when intervals are computed
    from fxdelay.backtest.uncertainty import BootstrapConfig


def day_returns_bp(market: Market, policy: np.ndarray, delay_s: float) -> np.ndarray:
    """``(D,)`` return of each session day in bp of the invested amount."""
    policy = np.asarray(policy)
    actions = rollout(policy, market.config.n_pending)[0] if policy.ndim == 3 else policy
    ret, cost = market.returns_and_costs(delay_s)
    return np.asarray(step_rewards(actions, ret, cost)[2].sum(axis=1) * 1e4)


def block_returns_bp(
    market: Market, policy: np.ndarray, delay_s: float, days: np.ndarray, block_steps: int
) -> np.ndarray:
    """Returns (bp) of the session ``days`` (indices) cut into blocks of ``block_steps``
    decisions each (``market.steps`` for one block per day)."""
    policy = np.asarray(policy)
    actions = rollout(policy, market.config.n_pending)[0] if policy.ndim == 3 else policy
    ret, cost = market.returns_and_costs(delay_s)
    r = step_rewards(actions, ret, cost)[2][days] * 1e4
    if market.steps % block_steps:
        raise ValueError(f"{block_steps} does not divide the {market.steps} steps of a day")
    return np.asarray(r.reshape(len(days), -1, block_steps).sum(axis=2).ravel())


def compare_fill_models(
    line: Market,
    models: Mapping[str, Market],
    policies: Mapping[str, tuple[np.ndarray, float]],
    boot: BootstrapConfig,
    days: Sequence[pd.Timestamp] | None = None,
) -> pd.DataFrame:
    """Each policy's return under the line and under each of ``models``, with the paired
    bootstrap interval of (model - line) on the same blocks: trading days in blocks of
    ``boot.block_days`` over a year, or half-hours when ``days`` are a few tick days."""
    from dataclasses import replace

    from fxdelay.backtest.uncertainty import paired_bootstrap

    if days is None:
        sel, block, cfg = np.arange(line.n_days), line.steps, boot
    else:
        sel = line.days.get_indexer(pd.DatetimeIndex(days))
        # half-hours, or shorter blocks so that a short session still gives 20 or more
        fits = [b for b in range(1, 31) if line.steps % b == 0 and len(sel) * line.steps >= 20 * b]
        block, cfg = max(fits, default=1), replace(boot, block_days=1)
    rows = []
    for name, (table, delay) in policies.items():
        ref = block_returns_bp(line, table, delay, sel, block)
        rows.append({"policy": name, "model": "line", "return_bp": float(ref.sum())})
        for model, market in models.items():
            got = block_returns_bp(market, table, delay, sel, block)
            vs = paired_bootstrap(got, ref, cfg, what=f"{model} - line")
            rows.append(
                {
                    "policy": name,
                    "model": model,
                    "return_bp": float(got.sum()),
                    "minus_line_bp": vs.estimate,
                    "ci_low_bp": vs.low,
                    "ci_high_bp": vs.high,
                    "p_value": vs.p_value,
                }
            )
    return pd.DataFrame(rows)

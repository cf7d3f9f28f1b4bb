"""The backtest engine: exact reward accounting of docs/design.md §3, vectorised over a year.

A policy reaches the engine either as actions ``(D, N)`` in {-1, 0, +1}, or as a
*table* ``(D, N, 3**n)``: the action for each decision and each history of the last
``n`` actions (n = pending actions of the delay). Because orders do not move the
price, rolling a table out is a look-up per step, done for all days at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fxdelay.backtest.stats import compute_stats, extract_trades
from fxdelay.common.errors import ConfigError
from fxdelay.market.market import Market


def n_histories(n_pending: int) -> int:
    return int(3**n_pending)


def flat_history(n_pending: int) -> int:
    """History index of "every previous action flat" (the start of a session)."""
    return int((3**n_pending - 1) // 2)


def rollout(table: np.ndarray, n_pending: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Actions ``(D, N)`` and the history index each was chosen in, from a table.

    History index ``h = sum_i (a_{j-i} + 1) * 3**(n - i)``, ``a_{j-1}`` most significant;
    for one pending action it is simply ``a_{j-1} + 1``.
    """
    table = np.asarray(table)
    if table.ndim != 3 or table.shape[2] != n_histories(n_pending):
        raise ConfigError(
            f"a policy table needs shape (days, steps, {n_histories(n_pending)}), got {table.shape}"
        )
    d, n, _ = table.shape
    top = 3 ** (n_pending - 1)
    h = np.full(d, flat_history(n_pending), dtype=np.int64)
    actions = np.empty((d, n), dtype=np.int8)
    hist = np.empty((d, n), dtype=np.int16)
    rows = np.arange(d)
    for j in range(n):
        a = table[rows, j, h]
        actions[:, j] = a
        hist[:, j] = h
        h = (a.astype(np.int64) + 1) * top + h // 3
    return actions, hist


def step_rewards(
    actions: np.ndarray, ret: np.ndarray, cost: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-step holding P&L, trading cost and reward (fractions of the invested amount).

    ``r_j = a_j ret_j - |a_j - a_{j-1}| cost_j``, ``a_{-1} = 0``; the forced close at the
    session end, ``|a_{N-1}| cost_N``, is charged to the last step.
    """
    a = actions.astype(np.float64)
    prev = np.concatenate([np.zeros((a.shape[0], 1)), a[:, :-1]], axis=1)
    pnl = a * ret
    trade_cost = np.abs(a - prev) * cost[:, :-1]
    trade_cost[:, -1] += np.abs(a[:, -1]) * cost[:, -1]
    return pnl, trade_cost, pnl - trade_cost


@dataclass
class BacktestResult:
    """Everything about one policy on one period, like backtesting.py's ``Backtest.run()``."""

    name: str
    delay_s: float
    frame: pd.DataFrame  # per decision: prices, position, costs, P&L, equity
    daily: pd.Series  # daily return in % of the invested amount
    trades: pd.DataFrame
    stats: pd.Series
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def equity(self) -> pd.Series:
        """Cumulative return in % of the invested amount, after each step."""
        return self.frame["equity_pct"]

    @property
    def actions(self) -> np.ndarray:
        return np.asarray(self.frame["position"].to_numpy(np.int8))

    def to_parquet(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.tmp")
        self.frame.to_parquet(tmp, index=True)
        tmp.replace(path)
        return path

    def __repr__(self) -> str:
        return f"BacktestResult({self.name!r}, delay={self.delay_s:g}s)\n{self.stats.to_string()}"


def run_backtest(
    market: Market,
    policy: np.ndarray,
    *,
    delay_s: float | None = None,
    name: str = "policy",
) -> BacktestResult:
    """Replay ``policy`` (actions or table) on ``market`` with the execution delay.

    ``delay_s`` overrides the market's delay, so one market can replay the same policy
    with and without latency.
    """
    delay = market.config.delay_s if delay_s is None else float(delay_s)
    if delay < 0:
        raise ConfigError(f"delay must be non-negative, got {delay}")
    d, n = market.n_days, market.steps
    policy = np.asarray(policy)
    if policy.ndim not in (2, 3):
        raise ConfigError(
            f"a policy must be (days, steps) or (days, steps, histories), got {policy.shape}"
        )
    if policy.shape[:2] != (d, n):
        raise ConfigError(
            f"the action table has {policy.shape[0]} days x {policy.shape[1]} steps, but the "
            f"market has {d} x {n}"
        )
    if policy.ndim == 3:
        n_pending = max(1, round(np.log(policy.shape[2]) / np.log(3)))
        actions, _ = rollout(policy, n_pending)
    else:
        actions = policy.astype(np.int8)
    if not np.isin(actions, (-1, 0, 1)).all():
        raise ConfigError("actions must be -1 (short), 0 (flat) or +1 (long)")
    ret, cost = market.returns_and_costs(delay)
    pnl, tcost, reward = step_rewards(actions, ret, cost)
    mid = market.fill_mid(delay)
    spread = market.fill_spread(delay)
    prev = np.concatenate([np.zeros((d, 1), np.int8), actions[:, :-1]], axis=1)
    times = market.decision_times()
    delay_td = pd.to_timedelta(delay, unit="s")
    inv = market.config.invested_usd
    frame = pd.DataFrame(
        {
            "fill_time": times + delay_td,
            "day": np.repeat(np.arange(d), n),
            "fill_bid": market.fill_bid(delay)[:, :-1].ravel(),
            "spread": spread[:, :-1].ravel(),
            "mid": mid[:, :-1].ravel(),
            "mid_next": mid[:, 1:].ravel(),
            "position": actions.ravel(),
            "trade": (actions - prev).ravel().astype(np.int8),
            "pnl": pnl.ravel(),
            "cost": tcost.ravel(),
            "reward": reward.ravel(),
        },
        index=pd.Index(times, name="time"),
    )
    frame.attrs["delay_s"] = delay
    frame["pnl_usd"] = frame["reward"] * inv
    frame["equity_pct"] = frame["reward"].cumsum() * 100.0
    daily = pd.Series(reward.sum(axis=1) * 100.0, index=market.days, name="return_pct")
    trades = extract_trades(actions, pnl, cost, times, market.steps)
    stats = compute_stats(frame, daily, trades, market)
    meta = {"delay_s": delay, "years": market.years, "config": market.config}
    return BacktestResult(name, delay, frame, daily, trades, stats, meta)

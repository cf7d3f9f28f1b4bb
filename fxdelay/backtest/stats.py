"""Trades and statistics, named the way traders name them."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

if TYPE_CHECKING:
    from fxdelay.market.market import Market

_MINUTE_NS = 60_000_000_000  # one decision step


def extract_trades(
    actions: np.ndarray,
    pnl: np.ndarray,
    cost: np.ndarray,
    times: pd.DatetimeIndex,
    steps: int,
) -> pd.DataFrame:
    """One row per trade (a run of a constant non-flat position).

    A flip closes one trade and opens another: each pays its own half spread, so the
    trades' P&L add up to the backtest's total exactly.
    """
    d, n = actions.shape
    a = np.zeros((d, n + 1), dtype=np.int8)
    a[:, :n] = actions
    prev = np.zeros_like(a)
    prev[:, 1:] = a[:, :-1]
    change = a != prev
    start = change & (a != 0)
    flat_start = start.ravel()
    n_trades = int(flat_start.sum())
    cols = ["entry_time", "exit_time", "side", "holding_min", "pnl_pct", "cost_pct"]
    if n_trades == 0:
        return pd.DataFrame({c: [] for c in cols})
    tid = np.cumsum(flat_start) - 1
    af = a.ravel()
    cf = cost.ravel()
    entry_cost = np.bincount(
        tid[flat_start], weights=np.abs(af[flat_start]) * cf[flat_start], minlength=n_trades
    )
    exit_at = (change & (prev != 0)).ravel()
    exit_pos = np.flatnonzero(exit_at)
    exit_tid = tid[exit_pos - 1]
    exit_cost = np.bincount(exit_tid, weights=cf[exit_pos], minlength=n_trades)
    hold = np.zeros((d, n + 1))
    hold[:, :n] = pnl
    held = af != 0
    hold_pnl = np.bincount(tid[held], weights=hold.ravel()[held], minlength=n_trades)
    t = np.empty((d, n + 1), dtype="datetime64[ns]")
    t[:, :n] = times.tz_localize(None).to_numpy().reshape(d, n)
    t[:, n] = t[:, n - 1] + np.timedelta64(60, "s")
    tf = t.ravel()
    entry = tf[flat_start]
    exit_ = np.empty(n_trades, dtype="datetime64[ns]")
    exit_[exit_tid] = tf[exit_pos]
    total_cost = entry_cost + exit_cost
    out = pd.DataFrame(
        {
            "entry_time": pd.DatetimeIndex(entry, tz="UTC"),
            "exit_time": pd.DatetimeIndex(exit_, tz="UTC"),
            "side": np.where(af[flat_start] > 0, "long", "short"),
            "holding_min": ((exit_ - entry) / np.timedelta64(60, "s")).astype(np.float64),
            "pnl_pct": (hold_pnl - total_cost) * 100.0,
            "cost_pct": total_cost * 100.0,
        }
    )
    return out


def _max_drawdown(equity: np.ndarray, times: pd.DatetimeIndex) -> tuple[float, pd.Timedelta]:
    """Largest fall from a peak (in % points of the invested amount) and the longest time
    spent below a previous peak.

    ``equity[j]`` is the equity after step ``j``, labelled with the step's decision time
    ``times[j]`` (its reward is known one minute later, at the next fill). The starting
    equity, 0, is labelled one step before ``times[0]``, so that a drawdown from the very
    first step lasts from the start (e.g. 07:00:10 to a recovery at 07:03:10 is three
    minutes, not two). A drawdown not recovered runs to the last step.
    """
    if len(equity) == 0:
        return 0.0, pd.Timedelta(0)
    eq = np.concatenate([[0.0], equity])
    peak = np.maximum.accumulate(eq)
    dd = float((peak - eq).max())
    under = eq < peak - 1e-12
    longest = pd.Timedelta(0)
    if under.any():
        t = np.concatenate([[times[0].value - _MINUTE_NS], times.asi8])
        # runs of consecutive 'under' steps
        edges = np.diff(np.concatenate([[0], under.astype(np.int8), [0]]))
        starts = np.flatnonzero(edges == 1)
        ends = np.flatnonzero(edges == -1)  # first index back at the peak (or past the end)
        t_end = np.append(t, t[-1])
        lengths = t_end[ends] - t[starts - 1]
        longest = pd.Timedelta(int(lengths.max()), unit="ns")
    return dd, longest


def compute_stats(
    frame: pd.DataFrame, daily: pd.Series, trades: pd.DataFrame, market: Market
) -> pd.Series:
    """Return, risk and trading statistics. Returns are in % of the invested amount and
    simple (the notional is fixed, so P&L adds up rather than compounds).

    Conventions (tests/test_backtest_stats.py works them out by hand):

    - annualised with ``per_year`` = session days per calendar year of the period
      (``days * 365.25 / calendar days from the first to the last``, ~260 for a full
      year of weekdays): return = mean daily return x ``per_year``; Sharpe = mean / sample
      std (n - 1) of the daily returns x sqrt(``per_year``), no risk-free rate; Sortino =
      mean / downside deviation ``sqrt(mean(min(r, 0)^2))`` over all days (target 0);
    - drawdown on the equity curve step by step, from a starting equity of 0; its
      duration is wall-clock time (nights and weekends count), see :func:`_max_drawdown`;
    - a trade is a run of a constant non-flat position (a flip ends one and starts
      another, the session end closes it); win rate = share of trades whose P&L after
      their half spreads is > 0; holding = exit decision - entry decision, in minutes;
    - exposure (long, short) time = share of decision steps holding a position;
    - turnover counts every unit of position change, the forced closes included.
    """
    days = market.days
    span_days = (days[-1] - days[0]).days + 1 if len(days) else 1
    per_year = len(days) * 365.25 / max(span_days, 1)
    total = float(daily.sum())
    mean, std = float(daily.mean()), float(daily.std(ddof=1)) if len(daily) > 1 else 0.0
    downside = (
        float(np.sqrt(np.mean(np.minimum(daily.to_numpy(), 0.0) ** 2))) if len(daily) else 0.0
    )
    dd, dd_dur = _max_drawdown(frame["equity_pct"].to_numpy(), pd.DatetimeIndex(frame.index))
    pos = frame["position"].to_numpy()
    n_tr = len(trades)
    stats = {
        "Start": days[0].date().isoformat() if len(days) else "",
        "End": days[-1].date().isoformat() if len(days) else "",
        "Days": len(days),
        "Delay [s]": float(frame.attrs.get("delay_s", np.nan)),
        "Return [%]": total,
        "Return (Ann.) [%]": mean * per_year,
        "Sharpe Ratio (daily, ann.)": mean / std * np.sqrt(per_year) if std > 0 else 0.0,
        "Sortino Ratio (daily, ann.)": mean / downside * np.sqrt(per_year) if downside > 0 else 0.0,
        "Max. Drawdown [%]": -dd if dd > 0 else 0.0,
        "Max. Drawdown Duration": str(dd_dur),
        "Costs [%]": float(frame["cost"].sum() * 100.0),
        "# Trades": n_tr,
        "Trades per Day": n_tr / len(days) if len(days) else 0.0,
        "Turnover per Day [x notional]": float(
            np.abs(frame["trade"]).sum() + np.abs(_last_positions(frame)).sum()
        )
        / max(len(days), 1),
        "Win Rate [%]": float((trades["pnl_pct"] > 0).mean() * 100.0) if n_tr else 0.0,
        "Avg. Trade [%]": float(trades["pnl_pct"].mean()) if n_tr else 0.0,
        "Avg. Holding [min]": float(trades["holding_min"].mean()) if n_tr else 0.0,
        "Exposure Time [%]": float((pos != 0).mean() * 100.0) if len(pos) else 0.0,
        "Long Time [%]": float((pos > 0).mean() * 100.0) if len(pos) else 0.0,
        "Short Time [%]": float((pos < 0).mean() * 100.0) if len(pos) else 0.0,
    }
    return pd.Series(stats, dtype=object)


def _last_positions(frame: pd.DataFrame) -> np.ndarray:
    """Positions held at each session's end (closed by force, part of the turnover)."""
    last = frame["day"].to_numpy()
    is_last = np.append(last[1:] != last[:-1], True)
    return np.asarray(frame["position"].to_numpy()[is_last])


#: The scores a validation table keeps of a backtest, by name; the suffix says the unit:
#: ``_pct`` a return over the replayed period in % of the invested amount, ``_ann_pct``
#: the same annualised, ``_per_day`` a count per trading day, ``sharpe`` the daily Sharpe
#: ratio annualised.
SCORES = {
    "return_pct": "Return [%]",
    "return_ann_pct": "Return (Ann.) [%]",
    "trades_per_day": "Trades per Day",
    "sharpe": "Sharpe Ratio (daily, ann.)",
}


def score_row(stats: pd.Series, prefix: str, *names: str) -> dict[str, float]:
    """``{f"{prefix}_{name}": value}`` for each of ``names`` (keys of :data:`SCORES`) of a
    backtest's ``stats``: the one place where the FQI expert, the FQI search and DIDA
    name the scores they keep per iteration (``validation_return_pct``,
    ``train_return_ann_pct``, ...)."""
    unknown = [n for n in names if n not in SCORES]
    if unknown:
        raise KeyError(f"unknown scores {unknown} (choose from {', '.join(SCORES)})")
    return {f"{prefix}_{n}": float(stats[SCORES[n]]) for n in names}


#: Score names of earlier fxdelay versions, read back under their current name.
RENAMED_SCORES = {"train_return_pct": "train_return_ann_pct"}


def upgrade_score_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Score rows of an older ``scores.json`` with the current names (the training
    return was stored as ``train_return_pct`` although it is annualised)."""
    return [{RENAMED_SCORES.get(k, k): v for k, v in r.items()} for r in rows]

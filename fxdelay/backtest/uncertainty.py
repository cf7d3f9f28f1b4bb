"""Confidence intervals and paired tests for backtest returns, by day-block bootstrap.

Why days, and why blocks: a year's return is the sum of its trading days' returns.
Minutes inside a day are strongly dependent (a position is held across them), days
much less so, but volatility clusters over days and weeks. So the resampled unit is
a *block* of ``block_days`` consecutive trading days (default 5, one trading week):
the days are cut into non-overlapping blocks in calendar order, each block's summed
return is one observation, and :func:`scipy.stats.bootstrap` resamples the blocks
with replacement. The statistic is the sum of the resampled block sums, i.e. the
year's total return in % of the invested amount (the last block may be shorter; it
is resampled like the others, so the expected resampled total equals the observed).

Paired comparisons (DIDA - naive, DIDA - expert, the decomposition's terms) bootstrap
the *difference* of the two policies' daily returns on the same days, so the day's
market noise common to both cancels. The two-sided p-value is the bootstrap
percentile one: twice the smaller share of resampled differences on either side of
zero, i.e. the smallest level at which the percentile interval would exclude zero.

Everything is seeded (``seed``), so the same inputs give the same intervals.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats as sps

from fxdelay.common.errors import ConfigError

MIN_DAYS = 20


@dataclass(frozen=True)
class BootstrapConfig:
    """How intervals are computed; saved with every report."""

    block_days: int = 5
    n_resamples: int = 4999
    confidence: float = 0.95
    seed: int = 0
    method: str = "percentile"

    def __post_init__(self) -> None:
        if self.block_days < 1:
            raise ConfigError(
                f"bootstrap block length must be at least 1 day, got {self.block_days}"
            )
        if self.n_resamples < 100:
            raise ConfigError(f"the bootstrap needs at least 100 resamples, got {self.n_resamples}")
        if not 0.5 <= self.confidence < 1:
            raise ConfigError(f"confidence level must lie in [0.5, 1), got {self.confidence}")
        if self.method not in ("percentile", "basic", "BCa"):
            raise ConfigError(f"unknown bootstrap method {self.method!r} (percentile, basic, BCa)")


@dataclass(frozen=True)
class Interval:
    """A total return (or a difference of two) with its bootstrap interval; ``p_value`` is
    the two-sided bootstrap p-value of "no difference" (NaN for a single policy)."""

    estimate: float
    low: float
    high: float
    p_value: float = float("nan")
    days: int = 0
    block_days: int = 5

    @property
    def excludes_zero(self) -> bool:
        return self.low > 0 or self.high < 0

    def text(self, digits: int = 2) -> str:
        return f"{self.estimate:+.{digits}f} [{self.low:+.{digits}f}, {self.high:+.{digits}f}]"

    def as_dict(self) -> dict[str, Any]:
        return {
            "estimate": self.estimate,
            "ci_low": self.low,
            "ci_high": self.high,
            "p_value": self.p_value,
            "days": self.days,
            "block_days": self.block_days,
        }


def block_sums(daily: np.ndarray, block_days: int) -> np.ndarray:
    """Sums of consecutive non-overlapping blocks of ``block_days`` days (last one shorter)."""
    daily = np.asarray(daily, dtype=np.float64)
    starts = np.arange(0, len(daily), block_days)
    return np.add.reduceat(daily, starts) if len(daily) else daily


def _check_days(daily: np.ndarray, what: str) -> np.ndarray:
    daily = np.asarray(daily, dtype=np.float64).ravel()
    if len(daily) < MIN_DAYS:
        raise ConfigError(
            f"a day-block bootstrap of {what} needs at least {MIN_DAYS} trading days, got {len(daily)}"
        )
    if not np.isfinite(daily).all():
        raise ConfigError(f"the daily returns of {what} contain NaN or infinite values")
    return daily


def _bootstrap(daily: np.ndarray, cfg: BootstrapConfig) -> tuple[float, float, float, np.ndarray]:
    blocks = block_sums(daily, cfg.block_days)
    est = float(blocks.sum())
    if np.ptp(blocks) == 0:  # a constant series (e.g. always flat): no uncertainty
        return est, est, est, np.full(cfg.n_resamples, est)
    res = sps.bootstrap(
        (blocks,),
        np.sum,
        n_resamples=cfg.n_resamples,
        confidence_level=cfg.confidence,
        method=cfg.method,
        vectorized=True,
        rng=np.random.default_rng(cfg.seed),
    )
    ci = res.confidence_interval
    return est, float(ci.low), float(ci.high), res.bootstrap_distribution


def day_bootstrap(
    daily: Sequence[float] | np.ndarray,
    cfg: BootstrapConfig | None = None,
    what: str = "the policy",
) -> Interval:
    """Total return of ``daily`` (% per day) with its day-block bootstrap interval."""
    cfg = cfg or BootstrapConfig()
    d = _check_days(np.asarray(daily, dtype=np.float64), what)
    est, lo, hi, _ = _bootstrap(d, cfg)
    return Interval(est, lo, hi, float("nan"), len(d), cfg.block_days)


def paired_bootstrap(
    a: Sequence[float] | np.ndarray,
    b: Sequence[float] | np.ndarray,
    cfg: BootstrapConfig | None = None,
    what: str = "the difference",
) -> Interval:
    """``sum(a) - sum(b)`` on the same days, with its interval and two-sided p-value."""
    cfg = cfg or BootstrapConfig()
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    if a.shape != b.shape:
        raise ConfigError(
            f"a paired bootstrap of {what} needs both policies on the same days "
            f"({len(a)} and {len(b)} days given)"
        )
    diff = _check_days(a - b, what)
    est, lo, hi, dist = _bootstrap(diff, cfg)
    if lo == hi == est:
        p = 1.0 if est == 0 else 0.0
    else:
        n = len(dist)
        tail = min(int((dist <= 0).sum()), int((dist >= 0).sum()))
        p = min(1.0, 2.0 * (tail + 1) / (n + 1))
    return Interval(est, lo, hi, p, len(diff), cfg.block_days)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and sample standard deviation over seeds (std NaN with one seed)."""
    v = np.asarray(list(values), dtype=np.float64)
    return float(v.mean()), float(v.std(ddof=1)) if len(v) > 1 else float("nan")


def seed_average(daily: Mapping[int, np.ndarray]) -> np.ndarray:
    """The seeds' daily returns averaged day by day: the series of the seed-mean policy,
    whose bootstrap interval is the one for the mean over seeds (day noise only; the
    spread between seeds is reported separately as their std)."""
    return np.asarray(
        np.mean(np.stack([np.asarray(v, dtype=np.float64) for v in daily.values()]), axis=0)
    )


__all__ = [
    "BootstrapConfig",
    "Interval",
    "MIN_DAYS",
    "block_sums",
    "day_bootstrap",
    "mean_std",
    "paired_bootstrap",
    "seed_average",
]

"""The published conventions, in one place: how an interval, a spread over seeds and a
comparison are written in README.md and docs/.

Why one module: a sentence typed by hand ("DIDA does not beat ...") drifts from the
numbers and overclaims. Here the words of a comparison are chosen from its interval
("no detectable difference" wherever it holds 0), a spread over seeds is always the
sample standard deviation (ddof = 1) and says so, and a single seed says "1 seed"
instead of printing a spread of 0.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from fxdelay.backtest.uncertainty import Interval, mean_std

STD_NOTE = "± is the sample standard deviation over seeds (ddof = 1)"


def interval(estimate: float, low: float, high: float, p: float = float("nan")) -> Interval:
    """An :class:`Interval` from a results file's columns."""
    return Interval(float(estimate), float(low), float(high), float(p))


def ci_text(iv: Interval, digits: int = 2, p: bool = False) -> str:
    """``+1.23 [-0.40, +2.86]``, with ``p=0.14`` after it when asked and known."""
    text = iv.text(digits)
    if p and not math.isnan(iv.p_value):
        text += f" p={p_text(iv.p_value)}"
    return text


def p_text(p: float) -> str:
    """Two significant digits, three decimals below 0.01 (0.002, 0.047, 0.33)."""
    return f"{p:.3f}" if p < 0.1 else f"{p:.2f}"


def verdict(iv: Interval, digits: int = 2, unit: str = "") -> str:
    """The words of a comparison, chosen by its interval: "more than noise" only where
    the interval excludes 0, else "no detectable difference" ("identical in every pair"
    where the two never differ, e.g. two fill models at a bar boundary)."""
    span = f"[{iv.low:+.{digits}f}, {iv.high:+.{digits}f}]{unit}"
    if iv.low == iv.high == iv.estimate == 0:
        return "identical in every pair (the two never differ)"
    if iv.excludes_zero:
        return f"{iv.estimate:+.{digits}f}{unit} {span}, more than noise"
    return f"no detectable difference ({iv.estimate:+.{digits}f}{unit}, interval {span})"


def seeds_text(values: Sequence[float], digits: int = 2, sign: bool = True) -> str:
    """Mean ± sample std over seeds; one seed prints its value and "1 seed"."""
    v = [float(x) for x in values]
    fmt = f"{{:{'+' if sign else ''}.{digits}f}}"
    if len(v) == 1:
        return f"{fmt.format(v[0])} (1 seed)"
    m, s = mean_std(v)
    return f"{fmt.format(m)} ± {s:.{digits}f}"


def paired_t_interval(diffs: Sequence[float], confidence: float = 0.95) -> Interval:
    """A paired difference over seeds (``alg_A - alg_B`` per seed) with its t interval:
    the comparison over seeds where each seed is one paired observation."""
    from scipy import stats

    d = np.asarray(diffs, dtype=np.float64)
    m = float(d.mean())
    if len(d) < 2:
        return Interval(m, float("nan"), float("nan"))
    se = float(d.std(ddof=1) / math.sqrt(len(d)))
    if se == 0:
        return Interval(m, m, m, 0.0 if m else 1.0)
    half = float(stats.t.ppf(0.5 + confidence / 2, len(d) - 1)) * se
    p = float(2 * stats.t.sf(abs(m) / se, len(d) - 1))
    return Interval(m, m - half, m + half, p)

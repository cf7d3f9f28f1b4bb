"""What a year's backtests say once their noise is counted: intervals, paired tests,
seed spread, and the decomposition of DIDA's margin.

The policies of a year are keyed ``<kind>_seed<k>`` (``expert``: no delay; ``naive``:
the expert acting on the bar close under the delay; ``dida``: DIDA under the delay;
``imitator0``: an imitator trained by the same DIDA procedure at 0 s, i.e. pure
imitation of the expert, replayed naively under the delay) plus the seed-free
references (``flat``, ``long``, ``short``).

The decomposition replaces the old "share won back", (DIDA - naive) / (expert - naive),
which divided a margin of several points by a delay cost of a third of a point:

- (a) ``delay_cost`` = expert at 0 s - naive expert at the delay: what latency costs;
- (b) ``imitation_effect`` = imitator0 at the delay - naive expert: what DIDA's
  procedure gains *without knowing about the delay* (a different, usually cheaper,
  policy: the imitator smooths the expert and trades less);
- (c) ``adaptation_effect`` = DIDA at the delay - imitator0 at the delay: what
  learning under the delay adds, i.e. latency actually won back.

(b) + (c) is DIDA - naive exactly. A learner that optimises the delayed fills directly
(``dfqi``: delayed FQI, :mod:`fxdelay.learning.delayed_fqi`) adds

- (d) ``dfqi_minus_naive`` = delayed FQI - naive expert: latency won back by learning
  under the delay instead of imitating;
- ``dida_minus_dfqi`` = DIDA - delayed FQI.

Each term gets a paired day-block interval and p-value per seed and for the
seed-mean, and its mean +- std over seeds. A term absent from the policies (no
``dfqi`` or no ``imitator0``) is simply not computed.

Wording (:meth:`YearComparison.sentences`): an interval that includes zero is "no
detectable difference (interval [...])", never "does not"; for the terms that measure
latency won back, the sentence also says whether the interval still includes the full
delay cost (a), and "does not win back the full delay cost" is said only when the
interval's upper end lies below it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from fxdelay.backtest.uncertainty import (
    BootstrapConfig,
    Interval,
    day_bootstrap,
    mean_std,
    paired_bootstrap,
    seed_average,
)

KINDS = ("expert", "naive", "dida", "imitator0", "dfqi")

# name -> (minuend kind, subtrahend kind, label)
TERMS: dict[str, tuple[str, str, str]] = {
    "dida_minus_naive": ("dida", "naive", "DIDA - naive expert"),
    "dida_minus_expert": ("dida", "expert", "DIDA - expert without delay"),
    "delay_cost": ("expert", "naive", "(a) delay cost: expert 0 s - naive expert"),
    "imitation_effect": ("imitator0", "naive", "(b) imitation effect: imitator@0 s - naive"),
    "adaptation_effect": ("dida", "imitator0", "(c) delay adaptation: DIDA - imitator@0 s"),
    "dfqi_minus_naive": ("dfqi", "naive", "(d) learning under the delay: delayed FQI - naive"),
    "dida_minus_dfqi": ("dida", "dfqi", "DIDA - delayed FQI"),
}
# the terms that measure latency won back: their sentences set the interval beside (a)
RECOVERY = ("dida_minus_naive", "adaptation_effect", "dfqi_minus_naive")


@dataclass
class YearComparison:
    """Intervals for every policy and every comparison of one backtested year."""

    bootstrap: BootstrapConfig
    seeds: tuple[int, ...]
    returns: dict[str, Interval]  # policy key (incl. "<kind>_mean") -> total return
    terms: dict[str, dict[str, Interval]]  # term -> {"seed<k>" | "mean": Interval}
    seed_spread: dict[str, tuple[float, float]] = field(default_factory=dict)  # mean, std

    @property
    def kinds(self) -> list[str]:
        return [k for k in KINDS if f"{k}_seed{self.seeds[0]}" in self.returns]

    def significant(self, term: str, alpha: float = 0.05) -> bool:
        return self.terms[term]["mean"].p_value < alpha

    def per_seed_table(self) -> pd.DataFrame:
        """One row per seed (and a mean row, a mean +- std row): every policy's return
        and every term, as ``estimate [low, high]`` strings with p-values for terms."""
        rows = []
        for tag in [f"seed{s}" for s in self.seeds] + ["mean"]:
            row = {"seed": tag.removeprefix("seed")}
            for kind in self.kinds:
                row[kind] = self.returns[f"{kind}_{tag}"].text()
            for name, by in self.terms.items():
                row[name] = by[tag].text()
                row[f"{name} p"] = f"{by[tag].p_value:.3f}"
            rows.append(row)
        if len(self.seeds) > 1:
            row = {"seed": "mean ± std"}
            for key in [*self.kinds, *self.terms]:
                m, s = self.seed_spread[key]
                row[key] = f"{m:+.2f} ± {s:.2f}"
            rows.append(row)
        return pd.DataFrame(rows).fillna("")

    def sentences(self, alpha: float = 0.05) -> list[str]:
        """Plain words: which differences are more than noise, at level ``alpha``."""
        b = self.bootstrap
        out = [
            f"Intervals are {b.confidence:.0%} day-block bootstrap intervals (blocks of "
            f"{b.block_days} trading days, {b.n_resamples} resamples, seed {b.seed}); p-values are "
            "two-sided paired bootstrap p-values on the same days. 'Mean' is the seed-averaged "
            "policy (day noise); ± is the standard deviation over seeds."
        ]
        cost = self.terms.get("delay_cost", {}).get("mean")
        for name, by in self.terms.items():
            out.append(term_sentence(name, by, self.seeds, cost, alpha))
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "bootstrap": {
                "block_days": self.bootstrap.block_days,
                "n_resamples": self.bootstrap.n_resamples,
                "confidence": self.bootstrap.confidence,
                "seed": self.bootstrap.seed,
                "method": self.bootstrap.method,
                "resampled_unit": "non-overlapping blocks of consecutive trading days",
            },
            "seeds": list(self.seeds),
            "returns": {k: v.as_dict() for k, v in self.returns.items()},
            "terms": {t: {k: v.as_dict() for k, v in by.items()} for t, by in self.terms.items()},
            "seed_mean_std": {k: {"mean": m, "std": s} for k, (m, s) in self.seed_spread.items()},
        }


def term_sentence(
    name: str,
    by: Mapping[str, Interval],
    seeds: Sequence[int],
    cost: Interval | None = None,
    alpha: float = 0.05,
) -> str:
    """One term in plain words. An interval with zero inside is "no detectable
    difference (interval [...])"; a term measuring latency won back is set beside the
    delay cost ``cost`` (term (a)): whether its interval still includes all of it, and
    "does not win back the full delay cost" only when it lies below it."""
    label = TERMS[name][2]
    m = by["mean"]
    n_sig = sum(by[f"seed{s}"].p_value < alpha for s in seeds)
    interval = f"[{m.low:+.2f}, {m.high:+.2f}]"
    if m.excludes_zero and m.p_value < alpha:
        verdict = f"{m.estimate:+.2f} {interval} points, more than noise (p = {m.p_value:.3f})"
    else:
        verdict = (
            f"{m.estimate:+.2f} points, no detectable difference (interval {interval}, "
            f"p = {m.p_value:.3f})"
        )
    text = f"{label}: {verdict} for the seed-averaged policies"
    if name in RECOVERY and cost is not None:
        full = f"the full delay cost ({cost.estimate:+.2f})"
        if m.high < cost.estimate:
            text += f"; it does not win back {full}: the interval lies below it"
        elif m.low <= cost.estimate <= m.high:
            text += f"; the interval still includes {full}"
        else:
            text += f"; the interval lies above {full}"
    return text + f"; more than noise for {n_sig} of {len(seeds)} seeds on its own."


def compare_year(
    daily: Mapping[str, np.ndarray | pd.Series],
    seeds: Sequence[int],
    config: BootstrapConfig | None = None,
) -> YearComparison:
    """Intervals for the daily returns of a year's policies (``daily[key]``, % per day)."""
    cfg = config or BootstrapConfig()
    seeds = tuple(seeds)
    arr = {k: np.asarray(v, dtype=np.float64) for k, v in daily.items()}
    kinds = [k for k in KINDS if all(f"{k}_seed{s}" in arr for s in seeds)]
    for kind in kinds:
        arr[f"{kind}_mean"] = seed_average({s: arr[f"{kind}_seed{s}"] for s in seeds})
    returns = {k: day_bootstrap(v, cfg, what=k) for k, v in arr.items()}
    terms: dict[str, dict[str, Interval]] = {}
    spread: dict[str, tuple[float, float]] = {}
    for kind in kinds:
        spread[kind] = mean_std([returns[f"{kind}_seed{s}"].estimate for s in seeds])
    for name, (plus, minus, _label) in TERMS.items():
        if plus not in kinds or minus not in kinds:
            continue
        by = {
            tag: paired_bootstrap(arr[f"{plus}_{tag}"], arr[f"{minus}_{tag}"], cfg, what=name)
            for tag in [f"seed{s}" for s in seeds] + ["mean"]
        }
        terms[name] = by
        spread[name] = mean_std([by[f"seed{s}"].estimate for s in seeds])
    return YearComparison(cfg, seeds, returns, terms, spread)


def sweep_intervals(
    rows: Sequence[dict[str, Any]], config: BootstrapConfig | None = None
) -> pd.DataFrame:
    """The latency sweep with intervals: one row per (delay, seed) and a seed-mean row
    per delay. Each input row carries ``delay_s``, ``seed`` and daily returns under
    ``naive_daily`` and ``dida_daily`` (optionally ``imitator0_daily``)."""
    cfg = config or BootstrapConfig()
    out = []
    df = pd.DataFrame(rows)
    for delay, g in df.groupby("delay_s", sort=True):
        series = {
            f"{kind}_seed{r['seed']}": r[f"{kind}_daily"]
            for _, r in g.iterrows()
            for kind in ("naive", "dida", "imitator0")
            if f"{kind}_daily" in r and r[f"{kind}_daily"] is not None
        }
        seeds = [int(s) for s in g["seed"]]
        comp = compare_year(series, seeds, cfg)
        extra = {int(r["seed"]): r for _, r in g.iterrows()}
        for tag in [f"seed{s}" for s in seeds] + ["mean"]:
            row = {"delay_s": float(delay), "seed": tag.removeprefix("seed")}
            for kind in comp.kinds:
                iv = comp.returns[f"{kind}_{tag}"]
                row[f"{kind}_return_pct"] = iv.estimate
                row[f"{kind}_ci_low"] = iv.low
                row[f"{kind}_ci_high"] = iv.high
            for name in ("dida_minus_naive", "adaptation_effect"):
                if name in comp.terms:
                    iv = comp.terms[name][tag]
                    row[name] = iv.estimate
                    row[f"{name}_ci_low"] = iv.low
                    row[f"{name}_ci_high"] = iv.high
                    row[f"{name}_p"] = iv.p_value
            if tag != "mean":
                r = extra[int(tag.removeprefix("seed"))]
                for k in ("dida_iterations", "dida_selected"):
                    if k in r:
                        row[k] = r[k]
            out.append(row)
    return pd.DataFrame(out)


__all__ = [
    "KINDS",
    "RECOVERY",
    "TERMS",
    "YearComparison",
    "compare_year",
    "sweep_intervals",
    "term_sentence",
]

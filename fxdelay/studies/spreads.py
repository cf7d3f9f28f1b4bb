"""Spread sensitivity: the expert, the naive expert and DIDA at each constant spread
(in pips), each with its interval, and where the edge disappears.

``retrain`` (the default): each spread is a configuration of its own, because FQI
learns a different policy when trading costs more, so the experts and DIDA are trained
(or reused from the cache) per spread, with the same seeds; the decomposition's 0-s
imitator is skipped. ``replay``: the year's policies keep their actions and are
replayed at each spread, what the trained policies would earn if the real cost were
higher, in seconds instead of a training run per spread. The year's own results are
reused at its own spread either way.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from fxdelay.backtest.compare import YearComparison, compare_year
from fxdelay.backtest.engine import run_backtest
from fxdelay.common.errors import ConfigError
from fxdelay.common.progress import Progress
from fxdelay.market.market import build_market
from fxdelay.pipeline import Pipeline, RunConfig, Stage
from fxdelay.studies.section import DataFile, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest
    from fxdelay.studies.year import YearResults

MODES = ("retrain", "replay")

BODY = """
<p>{{ mode_text }} Spreads are in the pair's own pips. The measured Dukascopy EUR-USD median
spread for 2019-02-04/05, 07-17 UTC, is 0.30 pip. {{ verdict }}</p>
{{ table(pivot) }}
"""


@dataclass(frozen=True)
class SpreadTable:
    """One row per (spread, policy or term, seed): estimate, interval, p-value."""

    table: pd.DataFrame

    @property
    def replayed(self) -> bool:
        return "mode" in self.table and bool((self.table["mode"] == "replayed").any())

    @property
    def verdict(self) -> str:
        return spread_verdict(self.table)

    @property
    def section(self) -> Section:
        mode_text = (
            "The main run's policies (trained at the configuration's spread) keep their "
            "actions and are replayed at each spread: what they would earn if trading cost "
            "more (`--spread-mode replay`; `retrain` trains experts and DIDA per spread)."
            if self.replayed
            else "Each spread retrains the experts and DIDA (costs change what FQI learns), "
            "same seeds."
        )
        return Section(
            "Spread sensitivity",
            BODY,
            {"mode_text": mode_text, "verdict": self.verdict, "pivot": spread_pivot(self.table)},
            files=(DataFile("spreads.csv", self.table),),
            payload={
                "spreads": self.table.to_dict(orient="records"),
                "spreads_verdict": self.verdict,
            },
        )


def spread_sensitivity(
    cache: Pipeline,
    year: int,
    spreads_pips: Sequence[float],
    *,
    base: YearResults | None = None,
    retrain: bool = True,
) -> SpreadTable:
    """The table at ``spreads_pips`` (see the module docstring); ``base`` is the year
    evaluated at the configuration's own spread (required to replay)."""
    from fxdelay.studies.year import evaluate_year

    config = cache.config
    spreads = [float(x) for x in spreads_pips]
    bad = [x for x in spreads if not np.isfinite(x) or x < 0]
    if bad:
        raise ConfigError(f"spreads must be non-negative numbers of pips, got {bad[0]:g}")
    if not spreads:
        raise ConfigError("the spread table needs at least one spread")
    mode = "retrained" if retrain else "replayed"
    rows = []
    grid = sorted(set(spreads))
    bar = Progress(len(grid), f"spread table ({mode})", cache.say)
    for pips in grid:
        price = config.market.pair.price(pips)
        if base is not None and base.config.market.spread == price:
            comp = base.comparison
        elif not retrain:
            if base is None:
                raise ConfigError(
                    "replaying policies at other spreads needs the base year's results"
                )
            comp = _replay_at_spread(base, price, cache.data_dir)
        else:
            cache.say(f"spread table: {pips:g} pip")
            comp = evaluate_year(cache.with_config(spread_config(config, pips)), year).comparison
        for kind in ("expert", "naive", "dida"):
            for tag in [f"seed{s}" for s in config.seeds] + ["mean"]:
                iv = comp.returns[f"{kind}_{tag}"]
                rows.append(_row(pips, mode, kind, tag, iv.estimate, iv.low, iv.high, np.nan))
        for term in ("dida_minus_naive", "dida_minus_expert"):
            for tag in [f"seed{s}" for s in config.seeds] + ["mean"]:
                iv = comp.terms[term][tag]
                rows.append(_row(pips, mode, term, tag, iv.estimate, iv.low, iv.high, iv.p_value))
        bar.step(f"spread table: {pips:g} pip done")
    bar.close()
    return SpreadTable(pd.DataFrame(rows))


def spread_config(config: RunConfig, pips: float) -> RunConfig:
    """The configuration a retrained spread runs: ``config`` at that constant spread (in
    the pair's pips, the symbol table's), without the decomposition's 0-s imitator."""
    market = dataclasses.replace(config.market, spread=config.market.pair.price(pips))
    return dataclasses.replace(config, market=market, decompose=False)


def spread_stages(cache: Pipeline, request: YearRequest) -> list[Stage]:
    """The stages a retrained spread table needs (none to replay)."""
    if not request.spreads or request.spread_mode != "retrain":
        return []
    out = []
    for pips in sorted(set(request.spreads)):
        if cache.config.market.pair.price(pips) == cache.config.market.spread:
            continue  # the year's own stages
        cfg = spread_config(cache.config, pips)
        out += [Stage(cfg, s) for s in cfg.seeds]
        out += [Stage(cfg, s, cfg.market.delay_s) for s in cfg.seeds]
    return out


def _row(pips, mode, policy, tag, estimate, low, high, p) -> dict:
    return {
        "spread_pips": pips,
        "mode": mode,
        "policy": policy,
        "seed": tag.removeprefix("seed"),
        "estimate": estimate,
        "ci_low": low,
        "ci_high": high,
        "p_value": float(p),
    }


def _replay_at_spread(base: YearResults, price: float, data_dir) -> YearComparison:
    """The base year's policies, actions unchanged, replayed with a constant spread."""
    cfg = base.config
    market = build_market(
        dataclasses.replace(cfg.market, spread=price), base.year, data_dir=data_dir
    )
    delay = cfg.market.delay_s
    daily = {}
    for key, res in base.results.items():
        acts = res.actions.reshape(base.market.n_days, base.market.steps)
        daily[key] = run_backtest(market, acts, delay_s=res.delay_s).daily.to_numpy()
    assert all(r.delay_s in (0.0, delay) for r in base.results.values())
    return compare_year(daily, cfg.seeds, cfg.bootstrap)


def spread_pivot(spreads: pd.DataFrame) -> pd.DataFrame:
    """The spread table as a reader wants it: spreads down, policies across."""
    t = spreads.assign(cell=spreads.apply(_cell, axis=1))
    return t.pivot_table(
        index=["spread_pips", "seed"], columns="policy", values="cell", aggfunc="first"
    )


def _cell(r: pd.Series) -> str:
    out = f"{r['estimate']:+.2f} [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]"
    if pd.notna(r.get("p_value")):
        out += f" p={r['p_value']:.3f}"
    return out


def spread_verdict(spreads: pd.DataFrame) -> str:
    """Where the edge disappears, for the seed-mean expert, naive expert and DIDA: the
    return at each spread, and the smallest spread at which the 95 % interval no longer
    lies above zero (one year of returns is noisy: that can be the smallest spread)."""
    mean = spreads[spreads["seed"].astype(str) == "mean"]
    out = []
    for policy in ("expert", "naive", "dida"):
        g = mean[mean["policy"] == policy].sort_values("spread_pips")
        if g.empty:
            continue
        path = ", ".join(f"{r.estimate:+.2f} at {r.spread_pips:g}" for r in g.itertuples())
        gone = g[g["ci_low"] <= 0]
        neg = g[g["estimate"] <= 0]
        text = f"{policy} {path} pip"
        text += (
            f" (below zero from {neg['spread_pips'].iloc[0]:g} pip"
            if not neg.empty
            else " (above zero at every spread"
        )
        text += (
            f"; interval reaches zero from {gone['spread_pips'].iloc[0]:g} pip)"
            if not gone.empty
            else "; interval above zero at every spread)"
        )
        out.append(text)
    return "Return of the seed-mean policy, % per year: " + "; ".join(out) + "."


def spreads(cache: Pipeline, yr: YearResults, request: YearRequest) -> SpreadTable | None:
    """The report's spread section, when the request names spreads."""
    if not request.spreads:
        return None
    return spread_sensitivity(
        cache, yr.year, request.spreads, base=yr, retrain=request.spread_mode == "retrain"
    )


spreads.stages = spread_stages  # type: ignore[attr-defined]


__all__ = [
    "MODES",
    "SpreadTable",
    "spread_config",
    "spread_pivot",
    "spread_sensitivity",
    "spread_verdict",
    "spreads",
]

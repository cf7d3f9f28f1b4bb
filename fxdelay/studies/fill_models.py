"""What the configured fill model changes against the line, for the same policies.

Stages always train under the line (``RunConfig.train_market``); a fill model is a
lens on the test year. The year's expert, naive expert and DIDA tables are replayed
under the chosen model: over the year (day-block intervals) and, where the store holds
ticks for some days of the year, over those days against the real ticks too (half-hour
blocks). A seeded model (a bridge) is drawn with several path seeds, to show its
spread. Which model is the line, which is seeded and which is the real ticks is the
registry's to say (:class:`~fxdelay.market.prices.PriceModelSpec`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from fxdelay.backtest.fill_costs import compare_fill_models
from fxdelay.market.prices import LINE, REAL, parse_price_model
from fxdelay.pipeline import Pipeline
from fxdelay.studies.section import DataFile, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest
    from fxdelay.studies.year import YearResults

BODY = """
<p>The same policies (trained under the linear fill) replayed with orders filled by the chosen
intra-bar model; returns in basis points of the invested amount, the difference to the line
with its 95 % paired bootstrap interval (day blocks over the year, half-hour blocks over the
tick days, where the real ticks are the reference). An interval that contains 0 is no more
than noise.</p>
{{ table(fills, '{:.2f}', index=False) }}
"""


@dataclass(frozen=True)
class FillModels:
    """One row per (period, policy, model): return, and difference to the line with
    its interval (see :func:`~fxdelay.backtest.fill_costs.compare_fill_models`)."""

    model: str
    table: pd.DataFrame

    @property
    def section(self) -> Section:
        return Section(
            f"Fill model: {self.model} against the line",
            BODY,
            {"fills": self.table},
            files=(DataFile("fill_models.csv", self.table),),
            payload={"fill_models": self.table.to_dict(orient="records")},
        )


def compare_fills(cache: Pipeline, yr: YearResults, path_seeds: int = 5) -> FillModels:
    """The configured model against the line on the year of ``yr`` (see the module
    docstring); a seeded model is drawn with ``path_seeds`` seeds."""
    from fxdelay.data import available_years, load_ticks

    year, delay = yr.year, yr.config.market.delay_s
    policies: dict[str, tuple[np.ndarray, float]] = {}
    for s in yr.config.seeds:
        for key, label in (
            (f"expert_seed{s}", f"expert (no delay) seed {s}"),
            (f"naive_seed{s}", f"naive ({delay:g}s) seed {s}"),
            (f"dida_seed{s}", f"DIDA ({delay:g}s) seed {s}"),
        ):
            p = yr.policies[key]
            policies[label] = (p.table, p.delay_s)
    name = yr.config.market.price_model
    spec, seed = parse_price_model(name)
    line = cache.market(year, price_model=LINE)
    models = {name: cache.market(year)}
    if spec.seeded:
        for s in range(seed + 1, seed + path_seeds):
            other = spec.with_seed(s)
            models[other] = cache.market(year, price_model=other)
    table = compare_fill_models(line, models, policies, yr.config.bootstrap)
    table.insert(0, "period", f"{year}")
    sym = yr.config.market.symbol
    if year not in available_years(sym, cache.data_dir, dataset="ticks"):
        return FillModels(name, table)
    ticks = load_ticks(sym, years=year, data_dir=cache.data_dir, columns=["bid"])
    days = pd.DatetimeIndex(np.unique(ticks.index.floor("D")))
    days = days[line.days.get_indexer(days) >= 0]
    if len(days) == 0:
        return FillModels(name, table)
    if not spec.real:
        models["real ticks"] = cache.market(year, price_model=REAL)
    ticks_table = compare_fill_models(line, models, policies, yr.config.bootstrap, days)
    ticks_table.insert(0, "period", f"tick days {', '.join(f'{d:%Y-%m-%d}' for d in days)}")
    return FillModels(name, pd.concat([table, ticks_table], ignore_index=True))


def fill_models(cache: Pipeline, yr: YearResults, request: YearRequest) -> FillModels | None:
    """The report's fill-model section, when the year is replayed under a model other
    than the line."""
    spec, _ = parse_price_model(yr.config.market.price_model)
    if spec.line:
        return None
    return compare_fills(cache, yr)


__all__ = ["FillModels", "compare_fills", "fill_models"]

"""The year's backtests, the study every other study of a year report builds on.

For every seed: the expert without delay, the expert acting naively under the delay,
DIDA under the delay and (with the decomposition) the imitator trained at 0 s replayed
naively under the delay; then the flat, always-long and always-short references. Each
policy is tabulated once, backtested once, and kept with its table (:class:`Policy`) so
a later study can replay the very same actions (another fill model, another spread).

A study that adds policies of its own to the year's table (so that they get intervals
and decomposition terms beside DIDA's) passes a :data:`PolicySource` in ``extra``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from fxdelay.backtest.compare import YearComparison, compare_year
from fxdelay.backtest.engine import BacktestResult, run_backtest
from fxdelay.backtest.policies import reference_actions
from fxdelay.common.errors import ConfigError
from fxdelay.learning.dida_run import DIDARun
from fxdelay.learning.expert import Expert
from fxdelay.market.market import Market
from fxdelay.pipeline import Pipeline, RunConfig, Stage
from fxdelay.studies.section import DataFile, EquityFigure, ScoresFigure, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest

REFERENCES = ("flat", "long", "short")


@dataclass(frozen=True)
class Policy:
    """One policy of the year: its report key, its display name, its action table
    ``(D, N, 3**n)`` (or ``(D, N)`` for a reference) and the delay it acts under."""

    key: str
    name: str
    table: np.ndarray = field(repr=False)
    delay_s: float


#: ``(cache, year, seed, market) -> policies``: more policies of one seed for the year.
PolicySource = Callable[[Pipeline, int, int, Market], Sequence[Policy]]


@dataclass(frozen=True)
class YearResults:
    """Every policy of a test year backtested, with the stages that made them and the
    intervals of the comparison (:class:`~fxdelay.backtest.compare.YearComparison`)."""

    year: int
    config: RunConfig
    market: Market
    policies: Mapping[str, Policy]
    results: Mapping[str, BacktestResult]
    runs: Mapping[int, DIDARun]
    experts: Mapping[int, Expert]
    comparison: YearComparison
    runs0: Mapping[int, DIDARun] = field(default_factory=dict)  # decomposition's 0-s imitators

    def stats_table(self) -> pd.DataFrame:
        return pd.DataFrame({k: r.stats for k, r in self.results.items()}).T


def check_test_year(config: RunConfig, year: int) -> None:
    """Refuse to report on the validation year: the iteration kept was chosen on it, so
    its returns would flatter the policies (one sentence, for one pair or several)."""
    if year == config.validation_year:
        raise ConfigError(
            f"{year} is the validation year; choose a test year the models did not select on"
        )


def evaluate_year(cache: Pipeline, year: int, extra: Sequence[PolicySource] = ()) -> YearResults:
    """Backtest ``year`` for every seed of the cache's configuration (see the module
    docstring); the stages are trained or reused through ``cache``."""
    from fxdelay.studies.decomposition import imitator0_table

    cfg = cache.config
    if year in cfg.train_years:
        cache.say(f"warning: {year} is a training year; its results are in-sample")
    market = cache.market(year)
    delay = cfg.market.delay_s
    policies: list[Policy] = []
    runs: dict[int, DIDARun] = {}
    runs0: dict[int, DIDARun] = {}
    experts: dict[int, Expert] = {}
    for seed in cfg.seeds:
        expert = experts[seed] = cache.expert(seed)
        run = runs[seed] = cache.dida(seed)
        table = expert.table(market)
        policies += [
            Policy(f"expert_seed{seed}", f"expert (no delay) seed {seed}", table, 0.0),
            Policy(f"naive_seed{seed}", f"expert naive ({delay:g}s) seed {seed}", table, delay),
            Policy(
                f"dida_seed{seed}",
                f"DIDA ({delay:g}s) seed {seed}",
                cache.dida_table(run, year),
                delay,
            ),
        ]
        if cfg.decompose:
            run0 = runs0[seed] = cache.dida(seed, 0.0, full=True)
            policies.append(
                Policy(
                    f"imitator0_seed{seed}",
                    f"DIDA imitator trained at 0s, naive ({delay:g}s) seed {seed}",
                    imitator0_table(cache, run0, year, delay),
                    delay,
                )
            )
        for source in extra:
            policies += source(cache, year, seed, market)
    for ref in REFERENCES:
        table = reference_actions(ref, market.n_days, market.steps)
        policies.append(Policy(ref, f"always {ref}", table, delay))
    results = {
        p.key: run_backtest(market, p.table, delay_s=p.delay_s, name=p.name) for p in policies
    }
    comparison = compare_year(
        {k: r.daily.to_numpy() for k, r in results.items()}, cfg.seeds, cfg.bootstrap
    )
    return YearResults(
        year,
        cfg,
        market,
        {p.key: p for p in policies},
        results,
        runs,
        experts,
        comparison,
        runs0,
    )


def year_stages(cache: Pipeline) -> list[Stage]:
    """The stages :func:`evaluate_year` reads: every seed's expert, its DIDA run at the
    delay and, with the decomposition, its full 0-s DIDA run."""
    cfg = cache.config
    out = [Stage(cfg, s) for s in cfg.seeds]
    out += [Stage(cfg, s, cfg.market.delay_s) for s in cfg.seeds]
    if cfg.decompose:
        out += [Stage(cfg, s, 0.0, full=True) for s in cfg.seeds]
    return out


# -- the year's own sections ---------------------------------------------------------------


@dataclass(frozen=True)
class View:
    """A section that only shows the year's results (no computation of its own)."""

    section: Section


OVERVIEW = """
<p>Session {{ m.session_start }}-{{ m.session_end }} UTC, spread {{ m.spread }} (price units{{ spread_pips }}),
{{ n_days }} trading days ({{ first }} to {{ last }}).
Experts: FQI + XGBoost trained on {{ train }}, iteration chosen on {{ cfg.validation_year }};
DIDA: {{ imitator }}, {{ cfg.dida.iterations }} iterations, chosen on {{ cfg.validation_year }}.
Every model and setting was selected on {{ cfg.validation_year }} or earlier; {{ year }} was
never used to choose anything (the FQI settings came from a search scored on
{{ cfg.validation_year }} only, see <code>fxdelay expert search</code>).
Returns are simple, in % of the invested amount, spread included.
Features and spreads are in {{ m.symbol }}'s pips ({{ m.pip }} price units, the symbol table).
Real Dukascopy EUR-USD quotes for two 2019 days have a median spread of 0.30 pip over
07-17 UTC (docs/design.md §7), so see the spread table for what the edge is worth at
realistic costs.</p>
"""


def overview(cache: Pipeline, yr: YearResults, request: YearRequest) -> View:
    """The page's heading and what the year's numbers rest on."""
    cfg, m = yr.config, yr.market
    title = (
        f"{cfg.market.symbol} {yr.year}: what a {cfg.market.delay_s:g}-second delay costs, "
        "and whether learning under it recovers any"
    )
    context = {
        "cfg": cfg,
        "m": cfg.market,
        "year": yr.year,
        "n_days": m.n_days,
        "first": m.days[0].date(),
        "last": m.days[-1].date(),
        "train": list(cfg.train_years),
        "imitator": cfg.dida.describe(),
        "spread_pips": ""
        if isinstance(cfg.market.spread, str)
        else f", {cfg.market.pair.pips(cfg.market.spread):.3g} pip",
    }
    return View(Section(title, OVERVIEW, context, manifest=manifest_fields(yr), level=1))


def equity(cache: Pipeline, yr: YearResults, request: YearRequest) -> View:
    """Every policy's equity curve, and the daily returns behind it."""
    fig = EquityFigure(
        "equity.png",
        f"{yr.config.market.symbol} {yr.year}: equity, % of invested amount",
        {k: r.daily for k, r in yr.results.items()},
    )
    daily = pd.DataFrame({k: r.daily for k, r in yr.results.items()})
    return View(
        Section(
            "Equity curves",
            "{{ img('equity.png') }}",
            files=(DataFile("daily_returns.csv", daily, index=True),),
            figures=(fig,),
        )
    )


STAT_COLUMNS = [
    "Return [%]",
    "Return (Ann.) [%]",
    "Sharpe Ratio (daily, ann.)",
    "Sortino Ratio (daily, ann.)",
    "Max. Drawdown [%]",
    "Max. Drawdown Duration",
    "Costs [%]",
    "# Trades",
    "Trades per Day",
    "Turnover per Day [x notional]",
    "Win Rate [%]",
    "Avg. Holding [min]",
    "Exposure Time [%]",
    "Long Time [%]",
    "Short Time [%]",
]


def statistics(cache: Pipeline, yr: YearResults, request: YearRequest) -> View:
    """``stats.csv`` (every statistic of every policy), the per-minute parquet files,
    and the page's table of the main statistics."""
    stats = yr.stats_table()
    stats.index.name = "policy"
    stats.insert(0, "name", [r.name for r in yr.results.values()])
    show = stats[["name", *[c for c in STAT_COLUMNS if c in stats.columns]]]
    minutes = tuple(
        DataFile(f"minutes/{k}.parquet", r.frame, format="parquet") for k, r in yr.results.items()
    )
    return View(
        Section(
            "Statistics",
            "{{ table(show, '{:.3f}') }}",
            {"show": show},
            files=(DataFile("stats.csv", stats, index=True), *minutes),
            payload={"policies": {k: r.stats.to_dict() for k, r in yr.results.items()}},
        )
    )


def validation(cache: Pipeline, yr: YearResults, request: YearRequest) -> View:
    """Each stage's validation score per iteration, the kept iteration marked."""
    cfg = yr.config
    dida_scores = {f"seed {s}": pd.DataFrame(r.scores) for s, r in yr.runs.items()}
    table = pd.concat(
        [df.assign(seed=s) for s, df in zip(yr.runs, dida_scores.values(), strict=True)]
    )
    figures = (
        ScoresFigure(
            "expert_validation.png",
            f"FQI expert: validation return per iteration ({cfg.validation_year}, no delay)",
            {f"seed {s}": pd.DataFrame(e.scores) for s, e in yr.experts.items()},
            marks={f"seed {s}": e.iteration for s, e in yr.experts.items()},
        ),
        ScoresFigure(
            "dida_validation.png",
            f"DIDA: validation return per iteration ({cfg.validation_year}, "
            f"{cfg.market.delay_s:g}s delay)",
            dida_scores,
            marks={f"seed {s}": r.selected for s, r in yr.runs.items()},
        ),
    )
    return View(
        Section(
            "Iteration chosen on the validation year",
            "{{ grid('expert_validation.png', 'dida_validation.png') }}",
            files=(DataFile("dida_validation.csv", table),),
            figures=figures,
        )
    )


def manifest_fields(yr: YearResults) -> dict:
    """What the report's manifest records about the year (besides files and versions)."""
    return {
        "config": yr.config,
        "year": yr.year,
        "data_range": [str(yr.market.days[0].date()), str(yr.market.days[-1].date())],
        "trading_days": yr.market.n_days,
        "seeds": list(yr.config.seeds),
        "expert_iterations": {str(s): e.iteration for s, e in yr.experts.items()},
        "dida_selected": {str(s): r.selected for s, r in yr.runs.items()},
        "dida_runs": {str(s): str(r.folder) for s, r in yr.runs.items()},
        "price_model": yr.market.price_model.describe(),
    }


__all__ = [
    "REFERENCES",
    "STAT_COLUMNS",
    "Policy",
    "PolicySource",
    "View",
    "YearResults",
    "equity",
    "evaluate_year",
    "manifest_fields",
    "overview",
    "statistics",
    "validation",
    "year_stages",
]

"""The cross-pair table: what the delay costs on several currency pairs, side by side.

One test year, several pairs (``fxdelay backtest --year 2019 --symbols EURUSD GBPUSD
...``). Each pair is its own configuration (the run's settings with that pair's
symbol, and the training years it has, :func:`pair_config`), so its stages are cached
under their own hashes in the same stage cache and a second run trains nothing. Each
pair's year is evaluated by the year study itself
(:func:`fxdelay.studies.year.evaluate_year`, with the year report's policy sources, so
delayed FQI stands beside DIDA): the returns, the delay cost (a) and their intervals
are the year report's own (:func:`fxdelay.backtest.compare.compare_year`, the
seed-averaged policy, a paired day-block bootstrap), not a second resampler.

Why the training years differ: the fx-majors files start in 2017, so a pair without
the run's training years (2016-2017 by default) trains on those of them it has (2017)
and validates on the same validation year. An explicit ``--train`` applies to every
pair, and a pair without those years is refused up front. Every refusal (an unknown
pair, a pair the store lacks, a missing year) happens before anything is trained or
written, in one sentence.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from fxdelay.backtest.compare import YearComparison
from fxdelay.backtest.uncertainty import Interval
from fxdelay.common.errors import ConfigError
from fxdelay.data import available_years
from fxdelay.data.layout import years_text
from fxdelay.data.symbols import symbol_spec
from fxdelay.pipeline import Pipeline, RunConfig, Stage
from fxdelay.runners import Runner
from fxdelay.studies.section import DataFile, IntervalsFigure, Section

#: the policies of the table, in order: (kind in the year's comparison, column label)
KINDS = (
    ("expert", "expert, no delay"),
    ("naive", "expert naive"),
    ("dida", "DIDA"),
    ("dfqi", "delayed FQI"),
)
COST = "delay_cost"  # term (a) of fxdelay.backtest.compare.TERMS


@dataclass(frozen=True)
class PairsRequest:
    """What the user asked of the cross-pair table.

    :param year: the test year, the same for every pair.
    :param symbols: the pairs, in the table's order (``EURUSD``, ``USD/JPY`` ...).
    :param train: training years for every pair; None: each pair trains on the run's
        training years it has (:func:`pair_config`).
    """

    year: int
    symbols: tuple[str, ...]
    train: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        symbols = tuple(_pair(s) for s in self.symbols)
        if not symbols:
            raise ConfigError("--symbols needs at least one currency pair")
        twice = sorted({s for s in symbols if symbols.count(s) > 1})
        if twice:
            raise ConfigError(f"--symbols names {', '.join(twice)} more than once")
        object.__setattr__(self, "symbols", symbols)
        if self.train is not None:
            object.__setattr__(self, "train", tuple(int(y) for y in self.train))


def _pair(symbol: str) -> str:
    """``symbol`` as the symbol table names it, or its one sentence for an unknown pair."""
    return symbol_spec(symbol).name


def pair_config(
    base: RunConfig, symbol: str, stored: Sequence[int], year: int, train: Sequence[int] | None
) -> RunConfig:
    """``base`` for ``symbol``: its market's symbol, and the training years it has
    (``train`` when given, all of which must be stored; else ``base``'s training years
    the store holds, at least one). The validation and test years must be stored."""
    have = years_text(sorted(stored))
    if not stored:
        raise ConfigError(
            f"the store holds no {symbol} bars: import them first (`fxdelay data import "
            f"FILE...`; files whose names do not carry the pair need `--symbol {symbol}`)"
        )
    for what, y in (("test", year), ("validation", base.validation_year)):
        if y not in stored:
            raise ConfigError(
                f"{symbol} has no bars for its {what} year {y} (the store holds {have})"
            )
    if train is not None:
        missing = [y for y in train if y not in stored]
        if missing:
            raise ConfigError(
                f"{symbol} has no bars for the training year(s) {years_text(missing)} "
                f"(the store holds {have})"
            )
        years = tuple(train)
    else:
        years = tuple(y for y in base.train_years if y in stored)
        if not years:
            raise ConfigError(
                f"{symbol} has none of the training years {years_text(list(base.train_years))} "
                f"(the store holds {have}); pass --train"
            )
    market = base.market.with_symbol(symbol)  # its spread kept in pips
    return dataclasses.replace(base, market=market, train_years=years)


def plan_pairs(base: Pipeline, request: PairsRequest) -> dict[str, Pipeline]:
    """One stage cache per pair (the same store and models as ``base``, its progress
    lines tagged with the pair), every pair checked first: a bad one is refused before
    anything is trained."""
    from fxdelay.studies.year import check_test_year

    check_test_year(base.config, request.year)
    out = {}
    for symbol in request.symbols:
        stored = available_years(symbol, data_dir=base.data_dir)
        cfg = pair_config(base.config, symbol, stored, request.year, request.train)
        # the pair's own cache, its lines tagged with the pair (same store, models, output)
        tag = lambda m, s=symbol: base.say(f"{s}: {m}")  # noqa: E731
        out[symbol] = Pipeline(cfg, base.data_dir, base.root, tag)
    return out


def pair_stages(caches: Mapping[str, Pipeline]) -> list[Stage]:
    """Every stage the pairs' years read (each pair's experts, DIDA runs, delayed FQI
    and, with the decomposition, its 0-s DIDA runs): one grid for a runner, since the
    pairs are independent jobs."""
    from fxdelay.studies.report import YearRequest, plan

    out: list[Stage] = []
    for cache in caches.values():
        out += plan(cache, YearRequest(0), sections=())
    return out


@dataclass(frozen=True)
class PairRow:
    """One pair's line of the table, and what it rests on."""

    symbol: str
    config: RunConfig
    trading_days: int
    first_day: str
    last_day: str
    returns: Mapping[str, Interval]  # kind -> the seed-averaged policy's return
    cost: Interval  # (a): expert at 0 s - naive expert, seed-averaged, paired
    trades_per_day: Mapping[str, float]  # kind -> mean over seeds
    comparison: Mapping[str, Any]  # the year's comparison, as stats.json holds it
    stats: pd.DataFrame = field(repr=False)  # every policy's statistics
    daily: pd.DataFrame = field(repr=False)  # every policy's daily returns

    @property
    def train_text(self) -> str:
        return years_text(list(self.config.train_years))


def _row(cache: Pipeline, year: int) -> PairRow:
    from fxdelay.studies.report import POLICIES
    from fxdelay.studies.year import evaluate_year

    yr = evaluate_year(cache, year, POLICIES)
    comp: YearComparison = yr.comparison
    stats = yr.stats_table()
    kinds = [k for k, _ in KINDS if k in comp.kinds]
    seeds = yr.config.seeds
    trades = {
        k: float(stats.loc[[f"{k}_seed{s}" for s in seeds], "Trades per Day"].mean()) for k in kinds
    }
    stats.index.name = "policy"
    return PairRow(
        yr.config.market.symbol,
        yr.config,
        yr.market.n_days,
        str(yr.market.days[0].date()),
        str(yr.market.days[-1].date()),
        {k: comp.returns[f"{k}_mean"] for k in kinds},
        comp.terms[COST]["mean"],
        trades,
        comp.to_dict(),
        stats,
        pd.DataFrame({k: r.daily for k, r in yr.results.items()}),
    )


BODY = """
<p>Test year {{ year }}, {{ delay }}-second delay, session {{ m.session_start }}-{{ m.session_end }}
UTC, {{ seeds }} seed(s) per pair. Each pair is trained on the years it has: its experts (FQI +
XGBoost) and DIDA ({{ imitator }}) train on the years in the table and keep the iteration that
scores best on the validation year; {{ year }} chose nothing. Returns are the seed-averaged
policy's, in % of the invested amount, spread included, with 95 % day-block bootstrap intervals;
(a) is the expert without delay minus the naive expert under the delay, paired on the same days
(p: two-sided paired bootstrap). Trades per day: mean over the seeds.</p>
{{ table(show, index=False) }}
{{ img('delay_cost.png') }}
<ul>{% for s in sentences %}<li>{{ s }}</li>{% endfor %}</ul>
<p><small>{{ bootstrap }}</small></p>
"""


@dataclass(frozen=True)
class PairsResult:
    """The cross-pair table (``pairs.csv``), each pair's statistics, daily returns and
    comparison, and the page that shows them."""

    year: int
    rows: tuple[PairRow, ...]

    def table(self) -> pd.DataFrame:
        """One row per pair, numbers only (``pairs.csv``)."""
        out = []
        for r in self.rows:
            row: dict[str, Any] = {
                "symbol": r.symbol,
                "train_years": " ".join(map(str, r.config.train_years)),
                "validation_year": r.config.validation_year,
                "test_year": self.year,
                "trading_days": r.trading_days,
                "seeds": len(r.config.seeds),
                "spread": r.config.market.spread,
            }
            for k, _ in KINDS:
                iv = r.returns.get(k)
                row[f"{k}_return_pct"] = iv.estimate if iv else float("nan")
                row[f"{k}_ci_low"] = iv.low if iv else float("nan")
                row[f"{k}_ci_high"] = iv.high if iv else float("nan")
            row.update(
                delay_cost=r.cost.estimate,
                delay_cost_ci_low=r.cost.low,
                delay_cost_ci_high=r.cost.high,
                delay_cost_p=r.cost.p_value,
                delay_cost_detectable=bool(r.cost.excludes_zero),
            )
            for k, _ in KINDS:
                row[f"{k}_trades_per_day"] = r.trades_per_day.get(k, float("nan"))
            out.append(row)
        return pd.DataFrame(out)

    def shown(self) -> pd.DataFrame:
        """The page's table: intervals as ``estimate [low, high]``."""
        out = []
        for r in self.rows:
            row = {
                "pair": r.symbol,
                "trained on": r.train_text,
                "validated on": str(r.config.validation_year),
            }
            for k, label in KINDS:
                row[label] = r.returns[k].text() if k in r.returns else "—"
            row["(a) delay cost"] = r.cost.text()
            row["(a) p"] = f"{r.cost.p_value:.3f}"
            row["trades/day expert"] = f"{r.trades_per_day['expert']:.1f}"
            row["trades/day DIDA"] = f"{r.trades_per_day['dida']:.1f}"
            out.append(row)
        return pd.DataFrame(out)

    def sentences(self) -> list[str]:
        """Per pair, whether (a) is told apart from zero (never "does not cost")."""
        out = []
        for r in self.rows:
            c = r.cost
            span = f"[{c.low:+.2f}, {c.high:+.2f}]"
            if c.excludes_zero:
                words = (
                    f"{c.estimate:+.2f} {span} points, detectable from zero (p = {c.p_value:.3f})"
                )
            else:
                words = (
                    f"{c.estimate:+.2f} points, no detectable difference from zero "
                    f"(interval {span}, p = {c.p_value:.3f})"
                )
            out.append(
                f"{r.symbol} (trained on {r.train_text}, validated on "
                f"{r.config.validation_year}): the delay costs the expert {words}."
            )
        n = sum(r.cost.excludes_zero for r in self.rows)
        out.append(f"The delay cost is detectable from zero on {n} of {len(self.rows)} pairs.")
        return out

    @property
    def section(self) -> Section:
        first = self.rows[0].config
        b = first.bootstrap
        figure = IntervalsFigure(
            "delay_cost.png",
            f"{self.year}: what a {first.market.delay_s:g}-second delay costs the expert, per pair",
            labels=tuple(f"{r.symbol}\n(train {r.train_text})" for r in self.rows),
            estimates=tuple(r.cost.estimate for r in self.rows),
            lows=tuple(r.cost.low for r in self.rows),
            highs=tuple(r.cost.high for r in self.rows),
            ylabel="(a) delay cost, points of return [95 % interval]",
        )
        files = [DataFile("pairs.csv", self.table())]
        files += [DataFile(f"{r.symbol}/stats.csv", r.stats, index=True) for r in self.rows]
        files += [DataFile(f"{r.symbol}/daily_returns.csv", r.daily, index=True) for r in self.rows]
        context = {
            "year": self.year,
            "delay": f"{first.market.delay_s:g}",
            "m": first.market,
            "seeds": len(first.seeds),
            "imitator": first.dida.describe(),
            "show": self.shown(),
            "sentences": self.sentences(),
            "bootstrap": (
                f"Intervals: {b.confidence:.0%} day-block bootstrap, blocks of {b.block_days} "
                f"trading days, {b.n_resamples} resamples, seed {b.seed}."
            ),
        }
        title = (
            f"{self.year}: what a {first.market.delay_s:g}-second delay costs on "
            f"{len(self.rows)} currency pairs"
        )
        return Section(
            title,
            BODY,
            context,
            files=tuple(files),
            payload={
                "pairs": {
                    r.symbol: {
                        "train_years": list(r.config.train_years),
                        "validation_year": r.config.validation_year,
                        "data_range": [r.first_day, r.last_day],
                        "trading_days": r.trading_days,
                        "trades_per_day": dict(r.trades_per_day),
                        "comparison": r.comparison,
                    }
                    for r in self.rows
                },
                "summary": self.sentences(),
            },
            figures=(figure,),
            manifest={
                "config": {r.symbol: r.config for r in self.rows},
                "year": self.year,
                "symbols": [r.symbol for r in self.rows],
                "train_years": {r.symbol: list(r.config.train_years) for r in self.rows},
                "data_range": {r.symbol: [r.first_day, r.last_day] for r in self.rows},
                "seeds": list(first.seeds),
            },
            level=1,
        )


def pairs(base: Pipeline, request: PairsRequest, runner: Runner | None = None) -> PairsResult:
    """The cross-pair table of ``request`` on ``base``'s store and models (see the
    module docstring). With a ``runner``, every pair's missing stages are first trained
    as one grid on it; either way each pair's year is then evaluated here, one pair at
    a time (its markets released before the next)."""
    caches = plan_pairs(base, request)
    if runner is not None:
        base.train(pair_stages(caches), runner)
    rows = []
    for symbol in list(caches):
        base.say(f"{symbol}: backtesting {request.year}")
        rows.append(_row(caches.pop(symbol), request.year))
    return PairsResult(request.year, tuple(rows))


__all__ = [
    "KINDS",
    "PairRow",
    "PairsRequest",
    "PairsResult",
    "pair_config",
    "pair_stages",
    "pairs",
    "plan_pairs",
]

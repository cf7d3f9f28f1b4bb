"""Options every learning/backtest subcommand shares, mapped onto :class:`RunConfig`."""

from __future__ import annotations

import argparse
import dataclasses
import shlex
import sys

from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.cli.options import add_delay_option
from fxdelay.common.errors import ConfigError
from fxdelay.data.symbols import SYMBOLS, symbol_spec
from fxdelay.learning.dida import BETAS, DIDAConfig
from fxdelay.learning.fqi import FQIConfig, XGBParams
from fxdelay.learning.imitators import imitator_help, imitator_names
from fxdelay.market.config import PAIR_DEFAULT, STATES, MarketConfig
from fxdelay.market.label_worlds import LABEL_WORLDS, label_world_names
from fxdelay.market.prices import PRICE_MODELS
from fxdelay.pipeline import RunConfig

D = RunConfig()


def add_store_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data-dir", default=None, help="market-data store (default: $FXDELAY_DATA or ./data)"
    )
    p.add_argument(
        "--reports-dir",
        default=None,
        help="models and reports (default: $FXDELAY_REPORTS or ./reports)",
    )


def add_run_options(p: argparse.ArgumentParser) -> None:
    add_store_options(p)
    g = p.add_argument_group("market")
    g.add_argument(
        "--symbol",
        default=D.market.symbol,
        help=f"currency pair of the store (default {D.market.symbol}); the symbol table knows "
        + ", ".join(f"{s.name} (pip {s.pip:g})" for s in SYMBOLS.values())
        + "; features and spreads are in the pair's own pips",
    )
    spread = g.add_mutually_exclusive_group()
    spread.add_argument(
        "--spread",
        default=PAIR_DEFAULT,
        metavar="PRICE",
        help="constant spread in price units (1e-5 = 0.1 pip of EUR-USD, 0.001 = 0.1 pip of "
        "USD-JPY), or 'data' for the store's column (default: the pair's default spread, "
        "0.1 pip of its own pip)",
    )
    spread.add_argument(
        "--spread-pips",
        type=float,
        default=None,
        metavar="PIPS",
        help="constant spread in the pair's pips (0.3 = 3e-5 on EUR-USD, 0.003 on USD-JPY)",
    )
    add_delay_option(g, "s", D.market.delay_s, "execution delay in seconds (default 10)")
    g.add_argument(
        "--session",
        default=f"{D.market.session_start}-{D.market.session_end}",
        help="trading session in UTC, HH:MM-HH:MM (default 07:00-17:00); an end before the "
        "start runs overnight (22:00-06:00), booked on the day it starts",
    )
    g.add_argument(
        "--invested", type=float, default=D.market.invested_usd, help="invested amount in USD"
    )
    g.add_argument(
        "--price-model",
        default=D.market.price_model,
        metavar="MODEL",
        help="where an order fills inside the minute bar: "
        + "; ".join(f"{k} ({v.help})" for k, v in PRICE_MODELS.items())
        + ". Stages always train under linear; another model replays the same policies on "
        "the test year and the report adds what it changes against the line, with the real "
        "ticks where the store has them (default linear)",
    )
    g.add_argument(
        "--state",
        default=D.market.state,
        choices=list(STATES),
        help=f"state of the expert and of DIDA besides the hour (default {D.market.state}): "
        "'lags' = the last 60 one-minute bid changes (the paper's), 'returns' = the bid change "
        "over the last 1, 2, 3, 5, 10, 20, 30 and 60 minutes, 'lags+returns' = both",
    )
    g = p.add_argument_group("learning")
    g.add_argument(
        "--train",
        type=int,
        nargs="+",
        default=None,
        metavar="YEAR",
        help=f"training years (default {' '.join(map(str, D.train_years))}; with --symbols, "
        "each pair's of these it has unless given)",
    )
    g.add_argument(
        "--validation", type=int, default=D.validation_year, metavar="YEAR", help="validation year"
    )
    g.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=list(D.seeds),
        help="expert/DIDA seeds (default 0 1)",
    )
    g.add_argument(
        "--window",
        type=int,
        default=D.market.window,
        help=f"one-minute price changes in the state (default {D.market.window})",
    )
    g.add_argument(
        "--fqi-iterations",
        type=int,
        default=D.fqi.iterations,
        help=f"FQI iterations; the best on the validation year is kept (default {D.fqi.iterations})",
    )
    g.add_argument(
        "--gamma",
        type=float,
        default=D.fqi.gamma,
        help=f"FQI discount factor (default {D.fqi.gamma})",
    )
    g.add_argument(
        "--depth",
        type=int,
        default=D.fqi.xgb.max_depth,
        help=f"FQI regressor tree depth (default {D.fqi.xgb.max_depth})",
    )
    g.add_argument(
        "--min-child-weight",
        type=float,
        default=D.fqi.xgb.min_child_weight,
        help=f"FQI regressor min_child_weight (default {D.fqi.xgb.min_child_weight:g})",
    )
    g.add_argument(
        "--threads", type=int, default=D.fqi.xgb.nthread, help="threads for XGBoost and Extra Trees"
    )
    g.add_argument("--dida-iterations", type=int, default=D.dida.iterations)
    g.add_argument(
        "--imitator",
        choices=imitator_names(),
        default=D.dida.imitator,
        help=f"DIDA's classifier (default {D.dida.imitator}): {imitator_help()}; README "
        "compares them",
    )
    g.add_argument(
        "--label-world",
        default=D.label_world,
        metavar="{" + ",".join(label_world_names()) + "}",
        help="the price DIDA's expert sees at the fill instant when it labels (default "
        f"{D.label_world}): "
        + "; ".join(f"'{n}': {LABEL_WORLDS[n].help}" for n in label_world_names())
        + ". DIDA's inputs stay the bar-close state in every world",
    )
    g.add_argument(
        "--beta",
        default=D.dida.beta,
        choices=list(BETAS),
        help="DIDA beta routine",
    )
    g.add_argument(
        "--sweep-iterations",
        type=int,
        default=D.sweep_iterations,
        help=f"DIDA iterations for the extra delays of --delays (default {D.sweep_iterations}, "
        "the full count; fewer for a quick look)",
    )
    g.add_argument(
        "--no-delayed-fqi",
        action="store_true",
        help="skip delayed FQI (FQI whose rewards are paid at the delayed fills, one more FQI "
        "run per seed) and the decomposition's term (d)",
    )
    g.add_argument(
        "--no-decompose",
        action="store_true",
        help="skip the decomposition's extra DIDA run per seed (an imitator trained at 0 s, "
        "replayed naively under the delay)",
    )
    g = p.add_argument_group("uncertainty")
    g.add_argument(
        "--block-days",
        type=int,
        default=D.bootstrap.block_days,
        help="trading days per bootstrap block (default 5, one trading week)",
    )
    g.add_argument(
        "--resamples",
        type=int,
        default=D.bootstrap.n_resamples,
        help=f"bootstrap resamples (default {D.bootstrap.n_resamples})",
    )
    g.add_argument(
        "--bootstrap-seed",
        type=int,
        default=D.bootstrap.seed,
        help="seed of the bootstrap's resampling (default 0)",
    )


def run_config_from_args(a: argparse.Namespace) -> RunConfig:
    try:
        start, end = a.session.split("-")
    except ValueError as exc:
        raise ConfigError(f"session {a.session!r} is not HH:MM-HH:MM") from exc
    spread: float | str = a.spread
    if a.spread_pips is not None:
        if not a.spread_pips >= 0:
            raise ConfigError(f"--spread-pips must be a non-negative number, got {a.spread_pips}")
        spread = symbol_spec(a.symbol).price(a.spread_pips)
    elif a.spread not in ("data", PAIR_DEFAULT):
        try:
            spread = float(a.spread)
        except ValueError as exc:
            raise ConfigError(f"spread {a.spread!r} is neither a number nor 'data'") from exc
    market = MarketConfig(
        symbol=a.symbol,
        invested_usd=a.invested,
        spread=spread,
        delay_s=a.delay,
        session_start=start,
        session_end=end,
        price_model=a.price_model,
        state=a.state,
        window=a.window,
    )
    fqi = FQIConfig(
        gamma=a.gamma,
        iterations=a.fqi_iterations,
        xgb=dataclasses.replace(
            XGBParams(),
            nthread=a.threads,
            max_depth=a.depth,
            min_child_weight=a.min_child_weight,
        ),
    )
    dida = DIDAConfig(iterations=a.dida_iterations, beta=a.beta, imitator=a.imitator)
    dida = dida.with_threads(a.threads)
    return RunConfig(
        market=market,
        fqi=fqi,
        dida=dida,
        train_years=tuple(D.train_years if a.train is None else a.train),
        validation_year=a.validation,
        seeds=tuple(a.seeds),
        sweep_iterations=a.sweep_iterations,
        decompose=not a.no_decompose,
        delayed_fqi=not a.no_delayed_fqi,
        label_world=a.label_world,
        bootstrap=BootstrapConfig(
            block_days=a.block_days, n_resamples=a.resamples, seed=a.bootstrap_seed
        ),
    )


def command_line() -> str:
    return "fxdelay " + " ".join(shlex.quote(x) for x in sys.argv[1:])

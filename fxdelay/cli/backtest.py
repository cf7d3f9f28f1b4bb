"""``fxdelay backtest --year 2019``: the whole job, and its report."""

from __future__ import annotations

import argparse
import time

from fxdelay.cli.common import add_run_options, command_line, run_config_from_args
from fxdelay.cli.options import add_runner_options, runner_from_args
from fxdelay.common.errors import ConfigError
from fxdelay.pipeline import Pipeline, RunConfig
from fxdelay.reports import write_year_report
from fxdelay.studies import YearRequest, year_report
from fxdelay.studies.spreads import MODES
from fxdelay.studies.year import check_test_year


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "backtest",
        help="backtest a test year: expert (no delay), naive expert and DIDA under the delay",
        description="Runs every missing stage (experts, DIDA) for the configuration, then "
        "replays --year for the expert without delay, the expert acting naively under the "
        "delay, the selected DIDA policy and the flat / long / short references, for every "
        "seed, and writes reports/<year>/ (report.html, stats, equity curves, heatmaps, "
        "per-minute parquet, manifest). A second run with the same configuration reuses the "
        "models and takes seconds.",
    )
    add_run_options(p)
    p.add_argument("--year", type=int, required=True, help="the test year (UTC calendar year)")
    p.add_argument(
        "--delays",
        type=float,
        nargs="+",
        default=None,
        metavar="SECONDS",
        help="also run a latency sweep over these delays (e.g. 0 5 10 20 30 60)",
    )
    p.add_argument(
        "--spreads",
        type=float,
        nargs="+",
        default=None,
        metavar="PIPS",
        help="also build the spread-sensitivity table at these constant spreads in pips "
        "(e.g. 0.1 0.2 0.3; the measured Dukascopy median is 0.30): experts and DIDA are "
        "trained per spread",
    )
    p.add_argument(
        "--spread-mode",
        choices=list(MODES),
        default="retrain",
        help="retrain: experts and DIDA trained per spread (default); replay: the main "
        "run's policies, actions unchanged, replayed at each spread (seconds)",
    )
    p.add_argument(
        "--symbols",
        nargs="+",
        default=None,
        metavar="PAIR",
        help="the cross-pair table instead of one pair's report: every pair named (e.g. "
        "EURUSD GBPUSD USDJPY USDCHF AUDUSD USDCAD) on the same test year, each trained on "
        "the training years it has (or --train for all), into <reports-dir>/pairs_<year>/ "
        "(replaces --symbol)",
    )
    p.add_argument(
        "--out",
        default=None,
        help="report folder (default <reports-dir>/<year>, or <reports-dir>/pairs_<year> "
        "with --symbols)",
    )
    g = p.add_argument_group(
        "runner",
        "the missing stages (seeds x delays x spreads) are trained as one grid first; with "
        "ray, on a local instance or a cluster (the reports dir must be shared by its nodes)",
    )
    add_runner_options(g, "sequential", unit="stage", cpus="as many CPUs as its threads")
    p.set_defaults(func=_backtest)


def _backtest(a: argparse.Namespace) -> int:
    started = time.perf_counter()
    cfg = run_config_from_args(a)
    if a.symbols is not None:
        return _pairs(a, cfg, started)
    check_test_year(cfg, a.year)
    if a.spreads is not None:
        bad = [x for x in a.spreads if not x >= 0]
        if bad:
            raise ConfigError(f"--spreads must be non-negative numbers of pips, got {bad[0]:g}")
    request = YearRequest(
        a.year, tuple(a.delays or ()), tuple(a.spreads or ()), spread_mode=a.spread_mode
    )
    pipe = Pipeline(cfg, a.data_dir, a.reports_dir)
    report = year_report(pipe, request, runner=runner_from_args(a))
    out = write_year_report(
        report.sections,
        a.out or pipe.root / str(a.year),
        title=f"fxdelay report {a.year}",
        command=command_line(),
        say=pipe.say,
    )
    yr = report.year
    print(
        yr.stats_table()[
            ["Return [%]", "Trades per Day", "Sharpe Ratio (daily, ann.)", "Max. Drawdown [%]"]
        ].to_string()
    )
    print("\n".join(yr.comparison.sentences()))
    spreads = report.get("spreads")
    if spreads is not None:
        print(spreads.verdict)
    print(f"report: {out / 'report.html'}  ({time.perf_counter() - started:.0f} s)")
    return 0


def _pairs(a: argparse.Namespace, cfg: RunConfig, started: float) -> int:
    """``--symbols``: the cross-pair table (:mod:`fxdelay.studies.pairs`)."""
    from fxdelay.studies.pairs import PairsRequest, pairs

    for opt, value in (("--delays", a.delays), ("--spreads", a.spreads)):
        if value is not None:
            raise ConfigError(f"{opt} is for one pair's report; leave it out with --symbols")
    request = PairsRequest(a.year, tuple(a.symbols), None if a.train is None else tuple(a.train))
    pipe = Pipeline(cfg, a.data_dir, a.reports_dir)
    result = pairs(pipe, request, runner_from_args(a))
    out = write_year_report(
        [result.section],
        a.out or pipe.root / f"pairs_{a.year}",
        title=f"fxdelay cross-pair report {a.year}",
        command=command_line(),
        say=pipe.say,
        kind="pairs-report",
    )
    print(result.shown().to_string(index=False))
    print("\n".join(result.sentences()))
    print(f"report: {out / 'report.html'}  ({time.perf_counter() - started:.0f} s)")
    return 0

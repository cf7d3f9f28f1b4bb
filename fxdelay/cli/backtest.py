"""``fxdelay backtest --year 2019``: the whole job, and its report."""

from __future__ import annotations

import argparse
import time

from fxdelay.cli.common import add_run_options, command_line, run_config_from_args
from fxdelay.common.errors import ConfigError
from fxdelay.pipeline import Pipeline, spread_sensitivity
from fxdelay.reports.run import spread_verdict, write_year_report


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
        choices=["retrain", "replay"],
        default="retrain",
        help="retrain: experts and DIDA trained per spread (default); replay: the main "
        "run's policies, actions unchanged, replayed at each spread (seconds)",
    )
    p.add_argument("--out", default=None, help="report folder (default <reports-dir>/<year>)")
    p.set_defaults(func=_backtest)


def _backtest(a: argparse.Namespace) -> int:
    started = time.perf_counter()
    cfg = run_config_from_args(a)
    if a.year == cfg.validation_year:
        raise ConfigError(
            f"{a.year} is the validation year; choose a test year the models did not select on"
        )
    if a.spreads is not None:
        bad = [x for x in a.spreads if not x >= 0]
        if bad:
            raise ConfigError(f"--spreads must be non-negative numbers of pips, got {bad[0]:g}")
    pipe = Pipeline(cfg, a.data_dir, a.reports_dir)
    yr = pipe.evaluate_year(a.year, a.delays)
    if a.spreads:
        yr.spreads = spread_sensitivity(
            cfg,
            a.year,
            a.spreads,
            data_dir=a.data_dir,
            reports_root=a.reports_dir,
            base=yr,
            retrain=a.spread_mode == "retrain",
        )
    out = write_year_report(pipe, yr, a.out or pipe.root / str(a.year), command=command_line())
    print(
        yr.stats_table()[
            ["Return [%]", "Trades per Day", "Sharpe Ratio (daily, ann.)", "Max. Drawdown [%]"]
        ].to_string()
    )
    if yr.comparison is not None:
        print("\n".join(yr.comparison.sentences()))
    if yr.spreads is not None:
        print(spread_verdict(yr.spreads))
    print(f"report: {out / 'report.html'}  ({time.perf_counter() - started:.0f} s)")
    return 0

"""``fxdelay expert``: train and evaluate the undelayed FQI experts."""

from __future__ import annotations

import argparse
from pathlib import Path

from fxdelay.cli.common import add_run_options, run_config_from_args
from fxdelay.pipeline import Pipeline


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "expert",
        help="train / evaluate the undelayed FQI + XGBoost experts",
        description="The expert is Fitted Q-Iteration with XGBoost on the undelayed market "
        "(decisions and fills at bar boundaries), one expert per seed; the iteration kept is "
        "the one with the best validation-year return.",
    )
    s = p.add_subparsers(dest="expert_command", metavar="ACTION", required=True)
    t = s.add_parser(
        "train",
        help="train (or retrain) the experts, one per seed",
        description="Train FQI on the training years, score every iteration on the "
        "validation year, keep the best; saved under <reports-dir>/models/.",
    )
    add_run_options(t)
    t.add_argument("--force", action="store_true", help="retrain even if a matching model exists")
    t.set_defaults(func=_train)
    e = s.add_parser(
        "evaluate", help="backtest the trained experts on a year, with and without the delay"
    )
    add_run_options(e)
    e.add_argument("--year", type=int, required=True)
    e.set_defaults(func=_evaluate)
    q = s.add_parser(
        "search",
        help="search FQI settings on the validation year only (checkpointed, resumable)",
        description="Stage 1: the old default, gamma 0.5/0.99 and state windows 15/30 "
        "(the iteration counts 4/8/12 read off each run), every seed. Stage 2: around "
        "stage 1's leader, tree depth 2/6, min_child_weight 500/8000 and a third of the "
        "window, first seed only. Each candidate trains on the training years and is scored "
        "on the validation year only (the test year is never read): the mean validation "
        "return of its last three iterations. Each (candidate, seed) is saved as it finishes; a rerun skips them. "
        "Writes scores.csv, summary.csv and search.png into --out.",
    )
    add_run_options(q)
    q.add_argument("--out", default=None, help="search folder (default <reports-dir>/fqi_search)")
    q.add_argument(
        "--max-iterations",
        type=int,
        default=12,
        help="FQI iterations trained per candidate (default 12)",
    )
    q.add_argument(
        "--stage2-iterations",
        type=int,
        default=6,
        help="FQI iterations of each stage-2 candidate (around stage 1's leader; first seed only)",
    )
    q.add_argument(
        "--summary-only",
        action="store_true",
        help="only summarise and plot what is already checkpointed",
    )
    q.set_defaults(func=_search)


def _train(a: argparse.Namespace) -> int:
    pipe = Pipeline(run_config_from_args(a), a.data_dir, a.reports_dir)
    for seed in pipe.config.seeds:
        ex = pipe.expert(seed, retrain=a.force)
        print(f"seed {seed}: kept FQI iteration {ex.iteration}")
    return 0


def _evaluate(a: argparse.Namespace) -> int:
    from fxdelay.studies.experts import expert_backtests

    pipe = Pipeline(run_config_from_args(a), a.data_dir, a.reports_dir)
    for r in expert_backtests(pipe, a.year).itertuples():
        print(
            f"seed {r.seed} {a.year} delay {r.delay_s:g}s: return {r.return_pct:+.2f} %, "
            f"{r.trades_per_day:.1f} trades/day, Sharpe {r.sharpe:.2f}"
        )
    return 0


def _search(a: argparse.Namespace) -> int:
    from fxdelay.learning.search import best_candidate, load_search, save_search, two_stage_search
    from fxdelay.reports.search import plot_search

    cfg = run_config_from_args(a)
    pipe = Pipeline(cfg, a.data_dir, a.reports_dir)
    out = Path(a.out) if a.out else pipe.root / "fqi_search"
    if a.summary_only:
        scores = load_search(out)
    else:
        scores = two_stage_search(
            cfg.seeds,
            out,
            max_iterations=a.max_iterations,
            stage2_iterations=a.stage2_iterations,
            market=cfg.market,
            fqi=cfg.fqi,
            train_years=cfg.train_years,
            validation_year=cfg.validation_year,
            data_dir=a.data_dir,
            progress=pipe.say,
        )
    summary = save_search(scores, out)
    plot_search(
        scores, summary, f"FQI search, scored on {cfg.validation_year} only", out / "search.png"
    )
    print(summary.to_string(index=False, float_format=lambda x: f"{x:.2f}"))
    chosen = best_candidate(summary)
    print(
        f"chosen (highest score on at least two seeds): {chosen['candidate']} "
        f"({chosen['score']:+.2f} %); figure {out / 'search.png'}"
    )
    return 0

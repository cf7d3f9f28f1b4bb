"""``fxdelay dida``: train DIDA imitators of the experts under the delay."""

from __future__ import annotations

import argparse

from fxdelay.cli.common import add_run_options, run_config_from_args
from fxdelay.pipeline import Pipeline


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dida",
        help="train DIDA (imitation of the expert under the delay)",
        description="DIDA imitates each seed's expert from the delayed agent's augmented state "
        "(bar-close features + previous actions), one model per iteration (--imitator: Extra "
        "Trees refitted each iteration as in the paper, or boosted trees continued across "
        "iterations); every iteration is scored under the delay on the validation "
        "year and the best is kept.",
    )
    s = p.add_subparsers(dest="dida_command", metavar="ACTION", required=True)
    t = s.add_parser(
        "train", help="train (or reuse) DIDA for every seed; trains missing experts first"
    )
    add_run_options(t)
    t.add_argument("--force", action="store_true", help="retrain even if a matching run exists")
    t.set_defaults(func=_train)


def _train(a: argparse.Namespace) -> int:
    pipe = Pipeline(run_config_from_args(a), a.data_dir, a.reports_dir)
    for seed in pipe.config.seeds:
        run = pipe.dida(seed, retrain=a.force)
        best = run.scores[run.selected - 1]
        print(
            f"seed {seed}: kept DIDA iteration {run.selected} "
            f"(validation {best['validation_return_pct']:+.2f} %) in {run.folder}"
        )
    return 0

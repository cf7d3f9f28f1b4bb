"""``fxdelay report``: draw figures on demand from trained models."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from fxdelay.cli.common import add_run_options, run_config_from_args
from fxdelay.pipeline import Pipeline
from fxdelay.reports import draw
from fxdelay.studies.heatmaps import POLICIES, policy_heatmap


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="draw a policy heatmap on demand")
    s = p.add_subparsers(dest="report_command", metavar="FIGURE", required=True)
    h = s.add_parser(
        "heatmap",
        help="policy heatmap (x = time of day, y = day of year, colour = action)",
        description="Draw the actions of the expert or of a DIDA iteration on a year as a heatmap.",
    )
    add_run_options(h)
    h.add_argument("--year", type=int, required=True, help="the year to draw")
    h.add_argument(
        "--policy",
        choices=list(POLICIES),
        default="dida",
        help="the expert (without delay) or DIDA (under the delay)",
    )
    h.add_argument("--seed", type=int, default=0, help="the expert's / DIDA's seed (default 0)")
    h.add_argument(
        "--iteration", type=int, default=None, help="DIDA iteration (default: the selected one)"
    )
    h.add_argument(
        "--out", default=None, help="PNG path (default <reports-dir>/heatmap_<policy>_<year>.png)"
    )
    h.set_defaults(func=_heatmap)


def _heatmap(a: argparse.Namespace) -> int:
    cfg = run_config_from_args(a)
    if a.seed not in cfg.seeds:
        cfg = dataclasses.replace(cfg, seeds=(a.seed,))
    pipe = Pipeline(cfg, a.data_dir, a.reports_dir)
    fig = policy_heatmap(pipe, a.year, a.policy, a.seed, a.iteration)
    print(draw(fig, Path(a.out) if a.out else pipe.root / fig.file))
    return 0

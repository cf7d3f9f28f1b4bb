"""Policy heatmaps as in the paper: each policy's positions over a year (x = time of
day, y = day, colour = action), rolled out here from the stored tables; the drawing is
``fxdelay.reports``'s.

For the report: every seed's expert (no delay) and DIDA's selected iteration and
iterations 1, 5 and the last (under the delay), on the test year and on the training
years. :func:`policy_heatmap` is one such picture on demand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from fxdelay.backtest.engine import rollout
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.pipeline import Pipeline
from fxdelay.studies.section import HeatmapFigure, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest
    from fxdelay.studies.year import YearResults

POLICIES = ("expert", "dida")


def heatmap_iterations(total: int, selected: int) -> list[int]:
    """The paper's panels: the selected iteration, and iterations 1, 5 and the last (30)."""
    return sorted({k for k in (1, 5, total, selected) if 1 <= k <= total})


@dataclass(frozen=True)
class Heatmaps:
    """Captioned heatmaps, in the report's order."""

    panels: tuple[tuple[str, HeatmapFigure], ...]

    @property
    def section(self) -> Section:
        return Section(
            "Policy heatmaps",
            "{{ figures(panels) }}",
            {"panels": [(caption, fig.file) for caption, fig in self.panels]},
            figures=tuple(fig for _, fig in self.panels),
        )


def year_heatmaps(cache: Pipeline, yr: YearResults) -> Heatmaps:
    """The report's panels for ``yr`` (see the module docstring)."""
    cfg = yr.config
    start = cfg.market.session_start_min
    n_pending = cfg.market.n_pending
    train = cache.market(cfg.train_years, train=True)
    panels: list[tuple[str, HeatmapFigure]] = []
    for seed, expert in yr.experts.items():
        run = yr.runs[seed]
        for label, market in ((str(yr.year), yr.market), ("train", train)):
            acts, _ = rollout(expert.table(market), 1)
            fig = HeatmapFigure(
                f"heatmaps/expert_{label}_seed{seed}.png",
                f"FQI expert, {label} (seed {seed}, no delay)",
                acts,
                market.days,
                start,
            )
            panels.append((f"Expert, {label}, seed {seed}", fig))
            year_key = "train" if label == "train" else yr.year
            for k in heatmap_iterations(run.config.dida.iterations, run.selected):
                try:
                    table = cache.dida_table(run, year_key, k)
                except ModelError:  # a year added after training: only the kept model
                    if k == run.selected:
                        raise
                    continue
                acts, _ = rollout(table, n_pending)
                tag = f"iteration {k}" + (" (selected)" if k == run.selected else "")
                fig = HeatmapFigure(
                    f"heatmaps/dida_{label}_it{k:02d}_seed{seed}.png",
                    f"DIDA {tag}, {label} (seed {seed}, {cfg.market.delay_s:g}s)",
                    acts,
                    market.days,
                    start,
                )
                panels.append((f"DIDA {tag}, {label}, seed {seed}", fig))
    return Heatmaps(tuple(panels))


def policy_heatmap(
    cache: Pipeline,
    year: int,
    policy: str = "dida",
    seed: int = 0,
    iteration: int | None = None,
    file: str | None = None,
) -> HeatmapFigure:
    """The expert's (undelayed) or a DIDA iteration's (under the delay) actions on
    ``year``; ``iteration`` defaults to the one selected on the validation year."""
    cfg = cache.config
    market = cache.market(year)
    if policy == "expert":
        acts, _ = rollout(cache.expert(seed).table(market), 1)
        title = f"FQI expert, {year} (seed {seed}, no delay)"
    elif policy == "dida":
        run = cache.dida(seed)
        acts, _ = rollout(cache.dida_table(run, year, iteration), cfg.market.n_pending)
        title = (
            f"DIDA iteration {iteration or run.selected}, {year} "
            f"(seed {seed}, {cfg.market.delay_s:g}s)"
        )
    else:
        raise ConfigError(
            f"unknown policy {policy!r} for a heatmap (choose {' or '.join(POLICIES)})"
        )
    file = file or f"heatmap_{policy}_{year}.png"
    return HeatmapFigure(file, title, acts, market.days, cfg.market.session_start_min)


def heatmaps(cache: Pipeline, yr: YearResults, request: YearRequest) -> Heatmaps:
    """The report's heatmap section."""
    return year_heatmaps(cache, yr)


__all__ = [
    "POLICIES",
    "Heatmaps",
    "heatmap_iterations",
    "heatmaps",
    "policy_heatmap",
    "year_heatmaps",
]

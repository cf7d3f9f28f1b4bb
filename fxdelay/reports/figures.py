"""The drawing of each figure a section asks for: one function per
:class:`~fxdelay.studies.section.Figure` type, registered in :data:`DRAWINGS`.

A new kind of figure is its ``Figure`` subclass (``fxdelay/studies/section.py``) and
one entry here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from fxdelay.common.errors import ConfigError
from fxdelay.reports.heatmap import plot_policy_heatmap
from fxdelay.reports.plots import (
    plot_equity,
    plot_intervals,
    plot_iteration_scores,
    plot_latency,
)
from fxdelay.studies.section import (
    EquityFigure,
    Figure,
    HeatmapFigure,
    IntervalsFigure,
    LatencyFigure,
    ScoresFigure,
)


def _scores(f: ScoresFigure, path: Path) -> None:
    extra = {"ylabel": f.ylabel} if f.ylabel else {}
    plot_iteration_scores(f.scores, f.column, f.title, path, f.marks, **extra)


DRAWINGS: dict[type, Callable[..., object]] = {
    EquityFigure: lambda f, path: plot_equity(f.daily, f.title, path),
    ScoresFigure: _scores,
    LatencyFigure: lambda f, path: plot_latency(f.sweep, f.title, path),
    IntervalsFigure: lambda f, path: plot_intervals(
        f.labels, f.estimates, f.lows, f.highs, f.title, f.ylabel, path
    ),
    HeatmapFigure: lambda f, path: plot_policy_heatmap(
        f.actions, f.days, f.session_start_min, f.title, path
    ),
}


def draw(figure: Figure, path: str | Path) -> Path:
    """Draw ``figure`` as a PNG at ``path`` (its folder created)."""
    drawing = DRAWINGS.get(type(figure))
    if drawing is None:
        raise ConfigError(
            f"no drawing is registered for {type(figure).__name__} (fxdelay.reports.figures)"
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    drawing(figure, path)
    return path


__all__ = ["DRAWINGS", "draw"]

"""A report section: what a study shows, as data, so that the studies never draw or
format a page themselves and the page never calls back into the studies.

A :class:`Section` is a heading, a small Jinja2 body (the study's words, with its
numbers in ``context``), the data files it writes beside the page, the entries it adds
to ``stats.json`` and to the manifest, and the figures it wants drawn. ``fxdelay.reports`` turns a list of
them into the report folder: it writes the files, draws each :class:`Figure` with the
drawing registered for its type, and renders the bodies inside the page template.

A body is a Jinja2 template (autoescaped). Besides ``context`` it can call:

- ``table(frame, fmt="{:.3f}", index=False)``: a DataFrame as an HTML table;
- ``img(file)``: a drawn figure of this section (by its ``file``), embedded inline;
- ``grid(*files)``: figures two to a row; ``figures(pairs)``: captioned figures
  ``[(caption, file), ...]`` two to a row.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from fxdelay.common.errors import ConfigError

FORMATS = ("csv", "parquet")


@dataclass(frozen=True)
class DataFile:
    """A table written beside the page: ``name`` is its path inside the report folder;
    ``csv`` (``index``: with the frame's index) or ``parquet`` (always with it)."""

    name: str
    frame: pd.DataFrame
    index: bool = False
    format: str = "csv"

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise ConfigError(f"data file format {self.format!r} is not one of {FORMATS}")


@dataclass(frozen=True)
class Figure:
    """A figure a section wants drawn, as data. ``file`` is its path inside the report
    folder. Each subclass has one drawing registered in ``fxdelay.reports.figures``."""

    file: str
    title: str


@dataclass(frozen=True)
class EquityFigure(Figure):
    """Cumulative daily return of every policy (``daily``: key -> % per day)."""

    daily: Mapping[str, pd.Series] = field(default_factory=dict)


@dataclass(frozen=True)
class ScoresFigure(Figure):
    """A per-iteration score (``column`` of each frame in ``scores``), the selected
    iteration of each curve marked (``marks``)."""

    scores: Mapping[str, pd.DataFrame] = field(default_factory=dict)
    column: str = "validation_return_pct"
    marks: Mapping[str, int] = field(default_factory=dict)
    ylabel: str | None = None


@dataclass(frozen=True)
class LatencyFigure(Figure):
    """Return against the execution delay, with intervals (a latency sweep's table)."""

    sweep: pd.DataFrame = field(default_factory=pd.DataFrame)


@dataclass(frozen=True)
class HeatmapFigure(Figure):
    """A policy's ``(D, N)`` positions: x = time of day, y = day, colour = action."""

    actions: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    days: pd.DatetimeIndex = field(default_factory=lambda: pd.DatetimeIndex([]))
    session_start_min: int = 0


@dataclass(frozen=True)
class IntervalsFigure(Figure):
    """One estimate per label with its interval as an error bar, and the zero line
    (e.g. the delay cost per currency pair)."""

    labels: tuple[str, ...] = ()
    estimates: tuple[float, ...] = ()
    lows: tuple[float, ...] = ()
    highs: tuple[float, ...] = ()
    ylabel: str = ""


@dataclass(frozen=True)
class Section:
    """One part of a report page (see the module docstring).

    :param title: the heading (``level`` 1 is the page's own heading, 2 a section's).
    :param body: Jinja2 source of the section's HTML, rendered with ``context``.
    :param files: tables written beside the page (CSV).
    :param payload: entries added to ``stats.json``, in order.
    :param figures: figures drawn into the report folder before the body is rendered.
    :param manifest: entries added to the report's ``manifest.json`` (the year's own
        section records the configuration and the data range there).
    """

    title: str
    body: str = ""
    context: Mapping[str, Any] = field(default_factory=dict)
    files: tuple[DataFile, ...] = ()
    payload: Mapping[str, Any] = field(default_factory=dict)
    figures: tuple[Figure, ...] = ()
    manifest: Mapping[str, Any] = field(default_factory=dict)
    level: int = 2


__all__ = [
    "DataFile",
    "EquityFigure",
    "Figure",
    "HeatmapFigure",
    "IntervalsFigure",
    "LatencyFigure",
    "ScoresFigure",
    "Section",
]

"""Policy heatmaps as in the paper: x = time of day, y = day of the year, colour = action."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

ACTION_COLOURS = ListedColormap(["#d62728", "#f2f2f2", "#2ca02c"])  # short, flat, long


def plot_policy_heatmap(
    actions: np.ndarray,
    days: pd.DatetimeIndex,
    session_start_min: int,
    title: str,
    path: str | Path | None = None,
    ax: Axes | None = None,
) -> Figure:
    """Draw a ``(D, N)`` action array; with ``path``, save it as PNG.

    Days without a session (weekends, holidays) are left blank, so the y axis is the
    true day of the year.
    """
    days = pd.DatetimeIndex(days)
    doy = days.day_of_year.to_numpy() - 1
    n_rows = 366 if len(set(days.year)) == 1 else int((days[-1] - days[0]).days) + 1
    if len(set(days.year)) > 1:
        doy = ((days - days[0]).days).to_numpy()
    grid = np.full((n_rows, actions.shape[1]), np.nan)
    grid[doy] = actions
    own = ax is None
    if ax is None:
        fig = Figure(figsize=(8, 5 if n_rows <= 366 else 8), dpi=110)
        ax = fig.subplots()
        assert isinstance(ax, Axes)
    else:
        parent = ax.get_figure(root=True)  # the Figure itself, also for an Axes in a SubFigure
        assert isinstance(parent, Figure)
        fig = parent
    h0 = session_start_min / 60.0
    h1 = h0 + actions.shape[1] / 60.0
    ax.imshow(
        grid,
        aspect="auto",
        interpolation="nearest",
        cmap=ACTION_COLOURS,
        vmin=-1,
        vmax=1,
        extent=(h0, h1, n_rows, 0),
    )
    # an overnight session runs past 24 h on the axis; label the clock time
    ax.xaxis.set_major_formatter(FuncFormatter(lambda h, _pos: f"{h % 24:g}"))
    ax.set_xlabel("time of day (UTC, hours)")
    ax.set_ylabel("day of the year" if n_rows <= 366 else f"days since {days[0].date()}")
    ax.set_title(title, fontsize=10)
    colours = [str(c) for c in np.asarray(ACTION_COLOURS.colors)]
    ax.legend(
        handles=[
            Patch(color=c, label=lab)
            for c, lab in zip(colours, ("short", "flat", "long"), strict=True)
        ],
        loc="upper right",
        fontsize=7,
        framealpha=0.8,
    )
    if own and path is not None:
        fig.tight_layout()
        fig.savefig(path)
    return fig

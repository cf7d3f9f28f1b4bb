"""The report's figures: equity curves, per-iteration validation scores, latency curve,
estimates with their intervals."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from fxdelay.common.figures import finish

_STYLE = {
    "expert": ("#1f77b4", "expert, no delay"),
    "naive": ("#ff7f0e", "expert, naive under delay"),
    "dida": ("#2ca02c", "DIDA under delay"),
    "flat": ("#7f7f7f", "flat"),
    "long": ("#9467bd", "always long"),
    "short": ("#8c564b", "always short"),
}


def _kind(key: str) -> str:
    return key.split("_seed")[0]


def plot_equity(daily: Mapping[str, pd.Series], title: str, path: Path) -> None:
    """Daily equity in % of the invested amount (``daily``: policy key -> daily return
    in %), every policy and seed on one chart."""
    fig = Figure(figsize=(10, 5), dpi=110)
    ax = fig.subplots()
    for key, returns in daily.items():
        colour, label = _STYLE.get(_kind(key), ("black", key))
        seed = key.split("_seed")[1] if "_seed" in key else None
        eq = returns.cumsum()
        ax.plot(
            eq.index,
            eq.to_numpy(),
            color=colour,
            lw=1.3,
            ls="-" if seed in (None, "0") else "--",
            label=f"{label}" + (f" (seed {seed})" if seed is not None else ""),
        )
    ax.axhline(0, color="black", lw=0.6)
    finish(
        fig,
        ax,
        None,
        "cumulative return, % of invested amount",
        title,
        path,
        legend={"fontsize": 7, "ncol": 2},
    )


def plot_iteration_scores(
    scores: Mapping[str, pd.DataFrame],
    column: str,
    title: str,
    path: Path,
    selected: Mapping[str, int] | None = None,
    ylabel: str = "validation return, % of invested amount",
) -> None:
    """Validation score per iteration, one line per seed; the kept iteration is marked."""
    fig = Figure(figsize=(8, 4), dpi=110)
    ax = fig.subplots()
    for label, df in scores.items():
        (line,) = ax.plot(df["iteration"], df[column], marker="o", ms=3, label=label)
        if selected and label in selected:
            k = selected[label]
            ax.plot(
                [k], df.loc[df["iteration"] == k, column], marker="*", ms=14, color=line.get_color()
            )
    finish(fig, ax, "iteration", ylabel, title, path)


def plot_latency(sweep: pd.DataFrame, title: str, path: Path) -> None:
    """Return versus execution delay: the seed-mean policy with its 95 % day-block
    bootstrap interval as error bars, and each seed as a thin line."""
    fig = Figure(figsize=(7, 4), dpi=110)
    ax = fig.subplots()
    seeds = sweep["seed"].astype(str)
    mean_rows = sweep[seeds == "mean"].sort_values("delay_s")
    per_seed = sweep[seeds != "mean"]
    span = float(np.ptp(sweep["delay_s"])) or 1.0
    styles = (
        ("naive", "#ff7f0e", "expert, naive"),
        ("imitator0", "#9467bd", "imitator trained at 0 s, naive"),
        ("dida", "#2ca02c", "DIDA"),
    )
    for shift, (kind, colour, label) in enumerate(styles):
        col = f"{kind}_return_pct"
        if col not in sweep:
            continue
        # side by side (a small offset in x) so the three intervals stay legible
        x = mean_rows["delay_s"].to_numpy() + (shift - 1) * 0.012 * span
        y = mean_rows[col].to_numpy()
        err = None
        if f"{kind}_ci_low" in mean_rows:
            low, high = mean_rows[f"{kind}_ci_low"], mean_rows[f"{kind}_ci_high"]
            err = [y - low.to_numpy(), high.to_numpy() - y]
        ax.errorbar(
            x,
            y,
            yerr=err,
            marker="o",
            ms=4,
            capsize=3,
            color=colour,
            label=f"{label} (mean of seeds, 95 % interval)",
        )
        for _, g in per_seed.groupby("seed"):
            g = g.sort_values("delay_s")
            ax.plot(g["delay_s"], g[col], color=colour, alpha=0.35, lw=0.8)
    if "dida_iterations" in per_seed:
        its = per_seed.groupby("delay_s")["dida_iterations"].first()
        mean = mean_rows.set_index("delay_s")["dida_return_pct"]
        for d, k in its.items():
            ax.annotate(
                f"{int(k)} it.",
                (d, mean[d]),
                textcoords="offset points",
                xytext=(4, 6),
                fontsize=7,
                color="#2ca02c",
            )
    finish(fig, ax, "execution delay (s)", "return, % of invested amount", title, path)


def plot_intervals(
    labels: Sequence[str],
    estimates: Sequence[float],
    lows: Sequence[float],
    highs: Sequence[float],
    title: str,
    ylabel: str,
    path: Path,
) -> None:
    """One point per label with its interval as an error bar; an interval that
    excludes zero is drawn filled, one that holds it hollow (no detectable difference)."""
    fig = Figure(figsize=(max(6.0, 1.2 * len(labels) + 2), 4), dpi=110)
    ax = fig.subplots()
    x = np.arange(len(labels))
    y = np.asarray(estimates, dtype=float)
    low, high = np.asarray(lows, dtype=float), np.asarray(highs, dtype=float)
    apart = (low > 0) | (high < 0)
    ax.axhline(0, color="black", lw=0.6)
    for mask, face, label in (
        (apart, "#d62728", "95 % interval excludes 0"),
        (~apart, "white", "95 % interval holds 0 (no detectable difference)"),
    ):
        if mask.any():
            ax.errorbar(
                x[mask],
                y[mask],
                yerr=[y[mask] - low[mask], high[mask] - y[mask]],
                fmt="o",
                ms=7,
                capsize=4,
                color="#d62728",
                markerfacecolor=face,
                label=label,
            )
    ax.set_xticks(x, list(labels), fontsize=8)
    ax.set_xlim(-0.6, len(labels) - 0.4)
    finish(fig, ax, None, ylabel, title, path)

"""Figures of the FQI search: every candidate's validation score, and its iterations."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from fxdelay.common.figures import finish


def plot_search(scores: pd.DataFrame, summary: pd.DataFrame, title: str, path: Path) -> Path:
    """Left: every candidate's plateau score (mean over seeds, bars span the seeds' range
    via the std), the chosen one marked. Right: validation return per FQI iteration,
    mean over seeds, one line per setting."""
    fig = Figure(figsize=(12, max(4.0, 0.22 * len(summary) + 1.5)), dpi=110)
    ax, ax2 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.1, 1]})
    s = summary.iloc[::-1]
    two = s["seeds"] >= 2
    chosen = s[two]["score"].idxmax() if two.any() else None
    colours = [
        "#2ca02c" if i == chosen else ("#1f77b4" if ok else "#aec7e8")
        for i, ok in zip(s.index, two, strict=True)
    ]
    ax.barh(
        s["candidate"],
        s["score"],
        xerr=s["score_std_over_seeds"].fillna(0.0),
        color=colours,
        alpha=0.8,
    )
    ax.scatter(
        s["best_iteration_score"],
        s["candidate"],
        marker="|",
        color="black",
        s=60,
        label="best single iteration (optimistic)",
    )
    ax.tick_params(axis="y", labelsize=7)
    ax.axvline(0, color="black", lw=0.6)
    ax.set_title(f"{title}\n(green: chosen; pale: one seed only)", fontsize=9)
    finish(
        fig,
        ax,
        "validation return, % (mean of last 3 iterations, seeds)",
        "",
        ax.get_title(),
        path,
    )
    setting = scores["name"].str.rsplit("_k", n=1).str[0]
    for name, g in scores.assign(setting=setting).groupby("setting"):
        g = g.sort_values("iterations").drop_duplicates(["seed", "iteration"], keep="last")
        m = g.groupby("iteration")["validation_return_pct"].mean()
        ax2.plot(m.index, m.to_numpy(), marker="o", ms=2, lw=1, label=name)
    ax2.axhline(0, color="black", lw=0.6)
    return finish(
        fig,
        ax2,
        "FQI iteration",
        "validation return, % (mean of seeds)",
        "per-iteration validation scores",
        path,
        legend={"fontsize": 6},
    )

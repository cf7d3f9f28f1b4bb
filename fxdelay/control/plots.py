"""Figures of the control experiments: mean ± one standard deviation over seeds (ddof = 1, PNG)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np  # noqa: E402
from numpy.typing import ArrayLike  # noqa: E402

from fxdelay.common.figures import finish  # noqa: E402

Curve = tuple[Sequence[float], Sequence[Sequence[float]]]  # (x grid, scores per seed)


def _std(values: ArrayLike, axis: int | None = None) -> np.ndarray:
    """Standard deviation over seeds, ddof = 1 (zero for a single seed)."""
    v = np.asarray(values, dtype=float)
    n = v.shape[axis] if axis is not None else v.size
    return v.std(axis=axis, ddof=1) if n > 1 else np.zeros_like(v.mean(axis=axis))


def _band(ax: plt.Axes, x: np.ndarray, ys: np.ndarray, label: str, **kw: Any) -> None:
    mean, std = ys.mean(0), _std(ys, 0)
    (line,) = ax.plot(x, mean, label=label, **kw)
    ax.fill_between(x, mean - std, mean + std, color=line.get_color(), alpha=0.2)


def plot_curves(
    curves: Mapping[str, Curve],
    refs: Mapping[str, Sequence[float]],
    path: Path,
    *,
    title: str,
    xlabel: str = "environment steps",
) -> Path:
    """Learning curves (one band per method) with horizontal reference bands (expert, naive)."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for label, (x, per_seed) in curves.items():
        n = min(len(s) for s in per_seed)
        _band(ax, np.asarray(x[:n], dtype=float), np.asarray([s[:n] for s in per_seed]), label)
    ref_colors = ("black", "tab:red", "tab:gray", "tab:purple")
    for k, (label, values) in enumerate(refs.items()):
        v = np.asarray(values, dtype=float)
        color = ref_colors[k % len(ref_colors)]
        ax.axhline(v.mean(), linestyle="--", linewidth=1, label=label, color=color)
        if len(v) > 1:
            ax.axhspan(v.mean() - _std(v), v.mean() + _std(v), color=color, alpha=0.1)
    finish(fig, ax, xlabel, "mean episode return", title, path, dpi=120)
    plt.close(fig)
    return path


def plot_vs_delay(
    delays: Sequence[float],
    series: Mapping[str, Sequence[Sequence[float]]],
    path: Path,
    *,
    title: str,
) -> Path:
    """Final return against the delay; ``series[label][i]`` holds the per-seed values at delay i."""
    fig, ax = plt.subplots(figsize=(6.5, 4))
    x = np.asarray(delays, dtype=float)
    for label, per_delay in series.items():
        mean = np.array([np.mean(v) for v in per_delay])
        std = np.array([_std(v) for v in per_delay])
        ax.errorbar(x, mean, yerr=std, marker="o", capsize=3, label=label)
    finish(fig, ax, "delay (steps)", "mean episode return", title, path, dpi=120)
    plt.close(fig)
    return path


def plot_bars(
    groups: Sequence[str],
    series: Mapping[str, Sequence[Sequence[float]]],
    path: Path,
    *,
    title: str,
) -> Path:
    """Grouped bars (mean ± std over seeds): one group per noise, one bar per method."""
    fig, ax = plt.subplots(figsize=(max(6.5, 1.1 * len(groups) + 2), 4))
    width = 0.8 / max(len(series), 1)
    x = np.arange(len(groups))
    for k, (label, per_group) in enumerate(series.items()):
        mean = [np.mean(v) for v in per_group]
        std = [_std(v) for v in per_group]
        ax.bar(x + k * width - 0.4 + width / 2, mean, width, yerr=std, capsize=2, label=label)
    ax.set_xticks(x, groups, rotation=20, fontsize=8)
    ax.set_ylabel("mean episode return")
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path

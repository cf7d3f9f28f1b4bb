"""One figure style for every fxdelay plot (reports and control experiments)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure


def finish(
    fig: Figure,
    ax: Any,
    xlabel: str | None,
    ylabel: str,
    title: str,
    path: Path,
    legend: dict[str, Any] | None = None,
    dpi: float | None = None,
) -> Path:
    """Labels, grid and legend in one style for every fxdelay figure, then save the PNG."""
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(**(legend or {"fontsize": 8}))
    return save(fig, path, dpi)


def save(fig: Figure, path: Path, dpi: float | None = None) -> Path:
    """Tight layout, the folder, then the PNG (figures of several panels style their own)."""
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path

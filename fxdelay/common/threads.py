"""Process-wide thread settings, made explicitly by whoever starts the work.

OpenMP's default spin-waiting makes a 2-thread XGBoost fit 20x slower when another
process holds the second core (docs/design.md §6); passive waiting costs nothing
otherwise. OpenMP reads ``OMP_WAIT_POLICY`` when its runtime starts, that is when the
first library using it (XGBoost, torch, scikit-learn's compiled code) is loaded, so
:func:`passive_openmp` must run before those imports: the CLI calls it first thing;
a script or notebook calls it before importing fxdelay's models, or sets
``OMP_WAIT_POLICY=passive`` in its environment. An explicit setting is kept.
"""

from __future__ import annotations

import os


def passive_openmp() -> None:
    """Ask OpenMP to sleep, not spin, while it waits (unless the environment says otherwise)."""
    os.environ.setdefault("OMP_WAIT_POLICY", "passive")


__all__ = ["passive_openmp"]

"""fxdelay: the cost of an execution delay to a learned trading policy, and DIDA to win it back."""

import os as _os

# OpenMP's default spin-waiting makes a 2-thread XGBoost fit 20x slower when another
# process holds the second core (docs/design.md §6); passive waiting costs nothing otherwise.
_os.environ.setdefault("OMP_WAIT_POLICY", "passive")

__version__ = "0.1.0"

"""The at-scale table of issue 13 from every sweep folder's summary.csv here (run after
collect.sh): per task, method, budget and folder, mean ± sample std (ddof = 1) over seeds
of the final score, the normalised final (alg - random) / (undelayed expert - random), and
the references; a single seed says "1 seed" and a baseline with a smaller budget than
DIDA's says so in its row. It is the publish command's ``control.table`` block
(``python -m fxdelay.reports.publish`` renders it into docs/control.md, which ``publish
--check`` keeps current), printed here; no copy is written beside it, so none can go stale."""

from __future__ import annotations

from pathlib import Path

from fxdelay.reports.blocks import control_table
from fxdelay.reports.publish import Results

here = Path(__file__).resolve().parent
text = control_table(Results(here.parent))
print(text)

"""Imitators side by side: every registered imitator that has finished DIDA runs for
every seed of this expert, market, delay and DIDA procedure (any imitator parameters;
nothing is trained here), on the test year under the delay, with the selected
iteration's validation return, held-out agreement with the expert, time per iteration
and disk. Shown only when more than one imitator has such runs.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from fxdelay.backtest.engine import run_backtest
from fxdelay.learning.dida_run import DIDARun
from fxdelay.pipeline import Pipeline
from fxdelay.studies.section import DataFile, ScoresFigure, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest
    from fxdelay.studies.year import YearResults

AGREEMENT = "validation_agreement_own_path"

BODY = """
<p>The same experts and market, imitated by each registered imitator with its default
parameters (this report's DIDA is <code>{{ imitator }}</code>). Agreement is the share of
{{ validation_year }} minutes where the imitator's action equals the expert's label, along the
expert's own trajectory and along the imitator's; seconds are per DIDA iteration (fit, then
the action tables of every year); disk is the run's folder.</p>
{{ table(imitators, '{:.3f}', index=False) }}
{{ grid(*drawn) }}
"""


@dataclass(frozen=True)
class ImitatorComparison:
    """Every imitator's runs by seed, and one row per imitator and seed."""

    year: int
    imitator: str  # the report's own DIDA imitator
    validation_year: int
    runs: Mapping[str, Mapping[int, DIDARun]]
    table: pd.DataFrame

    def _scores(self) -> tuple[dict[str, pd.DataFrame], dict[str, int]]:
        scores = {
            f"{name} seed {s}": pd.DataFrame(r.scores)
            for name, by_seed in self.runs.items()
            for s, r in sorted(by_seed.items())
        }
        marks = {
            f"{name} seed {s}": r.selected
            for name, by_seed in self.runs.items()
            for s, r in by_seed.items()
        }
        return scores, marks

    @property
    def section(self) -> Section:
        scores, marks = self._scores()
        figures = [
            ScoresFigure(
                "imitators_validation.png",
                f"DIDA by imitator: validation return per iteration ({self.validation_year})",
                scores,
                marks=marks,
            )
        ]
        if all(AGREEMENT in df for df in scores.values()):
            figures.append(
                ScoresFigure(
                    "imitators_agreement.png",
                    "Agreement with the expert along the imitator's own path "
                    f"({self.validation_year})",
                    {k: df.assign(**{AGREEMENT: df[AGREEMENT] * 100}) for k, df in scores.items()},
                    column=AGREEMENT,
                    marks=marks,
                    ylabel="agreement with the expert's labels, %",
                )
            )
        return Section(
            "Imitators side by side",
            BODY,
            {
                "imitator": self.imitator,
                "validation_year": self.validation_year,
                "imitators": self.table,
                "drawn": [f.file for f in figures],
            },
            files=(DataFile("imitators.csv", self.table),),
            figures=tuple(figures),
        )


def compare_imitators(cache: Pipeline, yr: YearResults) -> ImitatorComparison | None:
    """Every imitator's runs for the configured seeds, when more than one imitator has
    finished runs for every seed (else None). The report's own DIDA is the year's runs,
    already backtested: its rows reuse those results."""
    cfg = cache.config
    found: dict[str, dict[int, DIDARun]] = {}
    for seed in cfg.seeds:
        for name, run in cache.imitator_runs(seed).items():
            found.setdefault(name, {})[seed] = yr.runs[seed] if name == cfg.dida.imitator else run
    both = {n: r for n, r in found.items() if set(r) == set(cfg.seeds)}
    if len(both) < 2:
        return None
    delay, year = cfg.market.delay_s, yr.year
    rows = []
    for name, by_seed in both.items():
        for seed, run in sorted(by_seed.items()):
            if name == cfg.dida.imitator:
                res = yr.results[f"dida_seed{seed}"]
            else:
                res = run_backtest(yr.market, cache.dida_table(run, year), delay_s=delay)
            sc = pd.DataFrame(run.scores)
            sel = sc[sc["iteration"] == run.selected].iloc[0]
            rows.append(
                {
                    "imitator": name,
                    "seed": seed,
                    f"return_{year}_pct": float(res.stats["Return [%]"]),
                    f"trades_per_day_{year}": float(res.stats["Trades per Day"]),
                    "selected_iteration": run.selected,
                    "validation_return_pct": float(sel["validation_return_pct"]),
                    "validation_trades_per_day": float(sel["validation_trades_per_day"]),
                    "agreement_expert_path": float(
                        sel.get("validation_agreement_expert_path", np.nan)
                    ),
                    "agreement_own_path": float(sel.get("validation_agreement_own_path", np.nan)),
                    "fit_s_per_iteration": float(sc["fit_s"].mean()),
                    "tables_s_per_iteration": float(sc["predict_s"].mean()),
                    "disk_mb": run.disk_bytes() / 1e6,
                }
            )
    return ImitatorComparison(
        year, cfg.dida.imitator, cfg.validation_year, both, pd.DataFrame(rows)
    )


def imitators(cache: Pipeline, yr: YearResults, request: YearRequest) -> ImitatorComparison | None:
    """The report's imitator section (when more than one imitator has runs)."""
    return compare_imitators(cache, yr)


__all__ = ["ImitatorComparison", "compare_imitators", "imitators"]

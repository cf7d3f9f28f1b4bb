"""The decomposition of DIDA's margin over the naive expert: (a) what the delay costs,
(b) what imitation alone gains, (c) what learning under the delay adds.

The terms and their intervals are computed with the year's comparison
(:func:`fxdelay.backtest.compare.compare_year`, where :data:`~fxdelay.backtest.compare.TERMS`
defines them); (b) and (c) need the 0-s imitator, a DIDA run trained without delay and
replayed naively under it, which :func:`imitator0_table` widens to the delay's histories.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from fxdelay.learning.construction import label_flips, state_gap
from fxdelay.learning.dida import expand_to_histories
from fxdelay.learning.dida_run import DIDARun
from fxdelay.pipeline import Pipeline
from fxdelay.studies.section import DataFile, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest
    from fxdelay.studies.year import YearResults


def imitator0_table(cache: Pipeline, run0: DIDARun, year: int, delay_s: float) -> np.ndarray:
    """The 0-s imitator's table, widened to the pending actions of ``delay_s``: it
    conditions on the last action only, as it was trained to."""
    table = cache.dida_table(run0, year)
    return expand_to_histories(table, cache.config.market.with_delay(delay_s).n_pending)


COLUMNS = (
    ("expert", "expert, no delay"),
    ("naive", "expert naive"),
    ("imitator0", "imitator@0 s, naive"),
    ("dida", "DIDA"),
    ("dfqi", "delayed FQI"),
    ("delay_cost", "(a) delay cost"),
    ("imitation_effect", "(b) imitation effect"),
    ("adaptation_effect", "(c) delay adaptation"),
    ("dfqi_minus_naive", "(d) delayed FQI - naive"),
    ("dida_minus_naive", "DIDA - naive"),
    ("dida_minus_expert", "DIDA - expert"),
    ("dida_minus_dfqi", "DIDA - delayed FQI"),
)

BODY = """
<p>(a) is what the delay costs the expert; (b) is what an imitator trained by the same DIDA
procedure <em>without</em> delay gains over the naive expert when replayed naively under the
delay (a different, cheaper policy, no latency knowledge); (c) is what training DIDA under the
delay adds on top of that, i.e. latency won back. (b) + (c) = DIDA - naive. (d) is what a
learner that optimises the delayed fills directly wins back: delayed FQI, the same FQI on the
bar-close state with its rewards paid at the fills {{ delay }} s later (its iteration chosen on
the validation year under that delay). Columns are points of return, estimate [95 % interval].</p>
{% if c %}<p><b>{% if c.world == 'bars' %}Why (c) is near zero here by construction.{% else %}How
far DIDA's labels are from the naive actions.{% endif %}</b> DIDA's label is the expert's
action on the state at the fill instant, priced by the label world <code>{{ c.world }}</code>;
its input is the agent's state at the bar close. On {{ year }} those two states differ by
{{ '%.3f' % c.gap }} pip per feature on average, against features of {{ '%.2f' % c.size_min }} to
{{ '%.2f' % c.size_max }} pips, so DIDA's labels differ from the naive expert's actions on only
{{ c.flips }} of the (decision, position) entries ({{ c.flips_path }} along the naive expert's
path). Where the labels are the naive actions DIDA can only learn the naive policy again: a
world where the expert at the fill instant sees sub-minute motion the agent cannot
(<code>--label-world bridge</code>, or the paper's hindsight <code>line</code>), or delayed FQI
(d), is what can differ.</p>{% endif %}
<table><tr><th>seed</th>{% for label in labels %}<th>{{ label }}</th>{% endfor %}<th>DIDA iteration</th></tr>
{% for row in rows %}<tr><td>{{ row.seed }}</td>{% for c in row.cells %}<td>
{%- if c.bold %}<b>{% endif %}{{ c.text }}{% if c.p %}<br><small>p = {{ c.p }}</small>{% endif %}{% if c.bold %}</b>{% endif -%}
</td>{% endfor %}<td>{{ row.iteration }}</td></tr>
{% endfor %}</table>
<p><small>Bold: p &lt; 0.05 (paired bootstrap on the same days). 'mean' is the seed-averaged
policy with its day-bootstrap interval; 'mean ± std' is over the seeds' own numbers.</small></p>
<ul>{% for s in sentences %}<li>{{ s }}</li>{% endfor %}</ul>
"""


@dataclass(frozen=True)
class Decomposition:
    """The per-seed table of returns and terms (as ``decomposition.csv`` holds it) and
    the sentences that say which differences are more than noise."""

    table: pd.DataFrame
    sentences: tuple[str, ...]
    selected: dict[str, int]  # seed -> DIDA's selected iteration
    uncertainty: dict
    # the construction argument measured on the year (learning.construction): the state
    # gap in the run's label world and how often it flips the label, per seed
    construction: dict | None = None
    year: int = 0
    delay_s: float = 0.0

    @property
    def section(self) -> Section:
        known = dict(COLUMNS)
        # the headers this table knows, in its order; a kind or term added later by its key
        cols = [(k, label) for k, label in COLUMNS if k in self.table.columns]
        cols += [
            (k, k)
            for k in self.table.columns
            if k not in known and k != "seed" and not str(k).endswith(" p")
        ]
        rows = []
        for _, r in self.table.iterrows():
            tag = str(r["seed"])
            cells = []
            for k, _ in cols:
                p = r.get(f"{k} p", "")
                shown = p not in ("", None) and tag != "mean ± std"
                cells.append(
                    {
                        "text": str(r[k]),
                        "p": p if shown else "",
                        "bold": shown and float(p) < 0.05,
                    }
                )
            rows.append({"seed": tag, "cells": cells, "iteration": self.selected.get(tag, "")})
        return Section(
            "Summary: returns with 95 % intervals, and what DIDA's margin is made of",
            BODY,
            {
                "labels": [label for _, label in cols],
                "rows": rows,
                "sentences": self.sentences,
                "c": self.construction,
                "year": self.year,
                "delay": f"{self.delay_s:g}",
            },
            files=(DataFile("decomposition.csv", self.table),),
            payload={
                "uncertainty": self.uncertainty,
                "summary": list(self.sentences),
                "construction": self.construction,
            },
        )


def construction(cache: Pipeline, yr: YearResults) -> dict | None:
    """The state gap of the run's label world on the year and the share of DIDA's labels
    that differ from the naive expert's actions, per seed (None without a delay)."""
    delay = yr.config.market.delay_s
    if delay <= 0 or not yr.experts:
        return None
    world = yr.config.label_world
    gap = state_gap(yr.market, delay, world, seed=min(yr.experts))
    flips = [label_flips(e, yr.market, delay, world) for _, e in sorted(yr.experts.items())]
    sizes = list(gap["feature_mean_abs"].values())
    share = lambda k: " / ".join(f"{100 * f[k]:.1f} %" for f in flips)  # noqa: E731
    return {
        "world": world,
        "gap": gap["mean_abs_gap"],
        "size_min": min(sizes),
        "size_max": max(sizes),
        "flips": share("label_differs_share")
        + (" (seeds " + ", ".join(str(f["seed"]) for f in flips) + ")"),
        "flips_path": share("label_differs_share_on_naive_path"),
        "per_seed": flips,
        "gap_per_feature": gap["gap_per_feature"],
        "feature_mean_abs": gap["feature_mean_abs"],
    }


def decomposition(cache: Pipeline, yr: YearResults, request: YearRequest) -> Decomposition:
    comp = yr.comparison
    return Decomposition(
        comp.per_seed_table(),
        tuple(comp.sentences()),
        {str(s): r.selected for s, r in yr.runs.items()},
        comp.to_dict(),
        construction(cache, yr),
        yr.year,
        yr.config.market.delay_s,
    )


__all__ = ["Decomposition", "decomposition", "imitator0_table"]

"""The cost of latency: the naive expert, DIDA and (with the decomposition) the 0-s
imitator at every delay of a sweep, each with its day-block interval, per seed and for
the seed-mean policy.

DIDA is trained per delay (``--sweep-iterations`` iterations, the full count by
default; the main delay and 0 s reuse the year's own runs), so each point of the curve
comes from the same procedure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pandas as pd

from fxdelay.backtest.compare import sweep_intervals
from fxdelay.backtest.engine import run_backtest
from fxdelay.common.progress import Progress
from fxdelay.pipeline import Pipeline, RunConfig, Stage
from fxdelay.studies.decomposition import imitator0_table
from fxdelay.studies.section import DataFile, LatencyFigure, Section

if TYPE_CHECKING:
    from fxdelay.studies.report import YearRequest
    from fxdelay.studies.year import YearResults

BODY = """
<p>Every point carries its 95 % day-block bootstrap interval (bands: the seed-mean policy).
DIDA iterations per delay: {{ iterations }} (the main delay and 0 s run the full count; other
delays run <code>--sweep-iterations</code>).</p>
{{ img('latency.png') }}
{{ table(sweep, '{:.3f}', index=False) }}
"""


@dataclass(frozen=True)
class LatencySweep:
    """One row per (delay, seed) and a seed-mean row per delay (see
    :func:`~fxdelay.backtest.compare.sweep_intervals`)."""

    year: int
    symbol: str
    table: pd.DataFrame

    @property
    def section(self) -> Section:
        col = self.table.get("dida_iterations", pd.Series(dtype=int))
        its = sorted({int(k) for k in col.dropna()})
        return Section(
            "Cost of latency",
            BODY,
            {"iterations": ", ".join(map(str, its)), "sweep": self.table},
            files=(DataFile("latency.csv", self.table),),
            payload={"latency": self.table.to_dict(orient="records")},
            figures=(
                LatencyFigure(
                    "latency.png",
                    f"{self.symbol} {self.year}: return vs execution delay",
                    self.table,
                ),
            ),
        )


def latency_sweep(cache: Pipeline, yr: YearResults, delays: Sequence[float]) -> LatencySweep:
    """The sweep over ``delays`` (seconds) on the year of ``yr``, whose experts and 0-s
    imitators it replays at each delay."""
    cfg = cache.config
    market = yr.market
    rows = []
    grid = sorted({float(x) for x in delays})
    bar = Progress(len(grid) * len(yr.experts), "latency curve", cache.say)
    for d in grid:
        for seed, expert in yr.experts.items():
            naive = run_backtest(market, expert.table(market), delay_s=d)
            run = cache.dida(seed, d, full=_full(cfg, d))
            dida = run_backtest(market, cache.dida_table(run, yr.year), delay_s=d)
            row = {
                "delay_s": d,
                "seed": seed,
                "naive_daily": naive.daily.to_numpy(),
                "dida_daily": dida.daily.to_numpy(),
                "dida_iterations": run.config.dida.iterations,
                "dida_selected": run.selected,
            }
            if seed in yr.runs0:
                table = imitator0_table(cache, yr.runs0[seed], yr.year, d)
                row["imitator0_daily"] = run_backtest(market, table, delay_s=d).daily.to_numpy()
            rows.append(row)
            bar.step(
                f"latency {d:g}s seed {seed}: naive {naive.stats['Return [%]']:+.2f} %, "
                f"DIDA {dida.stats['Return [%]']:+.2f} %"
            )
    bar.close()
    return LatencySweep(yr.year, cfg.market.symbol, sweep_intervals(rows, cfg.bootstrap))


def _full(cfg: RunConfig, delay_s: float) -> bool:
    """The sweep's 0-s DIDA is the decomposition's imitator when there is one."""
    return delay_s == 0.0 and cfg.decompose


def latency_stages(cache: Pipeline, request: YearRequest) -> list[Stage]:
    """The DIDA runs the sweep needs, one per delay and seed."""
    cfg = cache.config
    return [
        Stage(cfg, s, d, full=_full(cfg, d)) for d in sorted(set(request.delays)) for s in cfg.seeds
    ]


def latency(cache: Pipeline, yr: YearResults, request: YearRequest) -> LatencySweep | None:
    """The report's latency section, when the request names delays."""
    if not request.delays:
        return None
    return latency_sweep(cache, yr, request.delays)


latency.stages = latency_stages  # type: ignore[attr-defined]


__all__ = ["LatencySweep", "latency", "latency_sweep"]

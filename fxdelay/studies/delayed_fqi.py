"""Delayed FQI beside DIDA in the year's table: a learner that optimises the delayed
fills directly instead of imitating the undelayed expert
(:mod:`fxdelay.learning.delayed_fqi`).

Each seed's delayed FQI (the expert's FQI settings, which the 2018 search of
``docs/results/learning_2019/`` kept; rewards at the fills ``delay`` seconds after
each decision, under the line, as every stage trains; iteration chosen on the
validation year under that delay) acts on the bar-close state under the delay. Its
key is ``dfqi_seed<k>``, so the year's comparison gives it intervals and the terms
(d) = delayed FQI - naive and DIDA - delayed FQI
(:data:`fxdelay.backtest.compare.TERMS`). ``--no-delayed-fqi`` leaves it out.
"""

from __future__ import annotations

from fxdelay.market.market import Market
from fxdelay.pipeline import Pipeline, Stage
from fxdelay.studies.year import Policy


def delayed_fqi_policies(cache: Pipeline, year: int, seed: int, market: Market) -> list[Policy]:
    """Seed ``seed``'s delayed FQI under the configured delay (none without a delay in
    (0, 60] s, or with ``RunConfig.delayed_fqi`` off)."""
    cfg = cache.config
    delay = cfg.market.delay_s
    if not cfg.delayed_fqi or not 0 < delay <= 60:
        return []
    learner = cache.delayed_fqi(seed, delay)
    name = f"delayed FQI ({delay:g}s) seed {seed}"
    return [Policy(f"dfqi_seed{seed}", name, learner.table(market), delay)]


def delayed_fqi_stages(cache: Pipeline, request: object) -> list[Stage]:
    """The delayed FQI runs the policies read, for a runner's grid."""
    cfg = cache.config
    delay = cfg.market.delay_s
    if not cfg.delayed_fqi or not 0 < delay <= 60:
        return []
    return [Stage(cfg, s, delay, delayed_fqi=True) for s in cfg.seeds]


delayed_fqi_policies.stages = delayed_fqi_stages  # type: ignore[attr-defined]

__all__ = ["delayed_fqi_policies", "delayed_fqi_stages"]

"""How much DIDA's labels can differ from the naive expert's actions, measured.

DIDA learns the expert's action on the *labelled* state (at the fill instant
``D_j + delay``, priced by a label world) from the agent's state at the bar close
``D_j``. Whatever DIDA can win back over the naive expert (the expert acting on the
bar-close state) lives in the decisions where the two states lead the expert to
different actions. With minute bars and the ``bars`` world the labelled state is the
agent's with each previous close replaced by the next open, a gap of about a tenth of
a pip per feature against features of 0.9-6.6 pips, so the labels are the naive
actions on all but about 1 % of the decisions: DIDA's delay adaptation is near zero by
construction there, whatever the learner. These two functions measure it on a year.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fxdelay.backtest.engine import rollout
from fxdelay.learning.expert import Expert
from fxdelay.market.market import Market


def state_gap(market: Market, delay_s: float, world: str = "bars", seed: int = 0) -> dict[str, Any]:
    """Mean |labelled state - agent state| per market feature (the hour left out, it is
    the same in both), and the mean |feature| for scale, in the features' units (pips
    for the returns and lags states), over every decision of ``market``."""
    names = market.feature_names()[:-1]
    agent = market.agent_features()[..., :-1].astype(np.float64)
    label = market.label_features(delay_s, world, seed)[..., :-1].astype(np.float64)
    gap = np.abs(label - agent).reshape(-1, len(names)).mean(axis=0)
    size = np.abs(agent).reshape(-1, len(names)).mean(axis=0)
    return {
        "world": world,
        "mean_abs_gap": float(gap.mean()),
        "gap_per_feature": dict(zip(names, gap.tolist(), strict=True)),
        "feature_mean_abs": dict(zip(names, size.tolist(), strict=True)),
    }


def label_flips(
    expert: Expert, market: Market, delay_s: float, world: str = "bars"
) -> dict[str, Any]:
    """How often DIDA's label (the expert on the labelled state) differs from the naive
    expert's action (the expert on the bar-close state): over every (decision, previous
    position) entry, and along the naive expert's own trajectory."""
    naive = expert.table(market)
    labels = expert.label_table(market, delay_s, world)
    acts, hist = rollout(naive, 1)
    on_path = np.take_along_axis(labels, hist[..., None].astype(np.int64), -1)[..., 0]
    return {
        "world": world,
        "seed": expert.seed,
        "label_differs_share": float((labels != naive).mean()),
        "label_differs_share_on_naive_path": float((on_path != acts).mean()),
    }


__all__ = ["label_flips", "state_gap"]

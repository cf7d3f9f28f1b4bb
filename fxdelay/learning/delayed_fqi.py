"""Delayed FQI: learning directly under the delay, the trading analogue of M-SAC / A-SAC.

DIDA imitates an undelayed expert; what it can win back is bounded by what the
expert at the fill instant knows that the delayed agent does not (on minute bars,
almost nothing: :mod:`fxdelay.market.label_worlds`). A learner can also use the
delay directly: it knows its orders fill ``delta`` seconds late, at the fill price
the price model gives, and can trade differently because of it (at 10 s the line
fills a sixth of the way into the next bar, the calibrated model about 0.21 of it).

**The problem.** The delayed agent decides at the bar close ``D_j`` on what it knows
there: the market features ``s_j`` (``Market.agent_features``) and the actions still
pending. With ``delta <= 60 s`` the order of ``D_{j-1}`` filled at ``D_{j-1} + delta``,
by ``D_j``, so nothing is pending: the augmented state is ``(s_j, pos)`` with
``pos = a_{j-1}``, the position held. Holding ``a_j`` from its fill at
``D_j + delta`` to the next fill at ``D_{j+1} + delta`` pays

    r_j = a_j (p^d_{j+1} - p^d_j) / p^d_j - |a_j - a_{j-1}| c^d_j,

``p^d`` the mid at the fill instants and ``c^d_j = (spread / 2) / p^d_j``: exactly the
engine's reward under the delay (``run_backtest(..., delay_s=delta)``).

**The split still holds.** The price does not depend on the agent's orders, and with
``delta <= 60 s`` the next state's position is ``a_j`` whatever ``pos`` was, so

    Q(s_j, pos, a) = E[a ret^d_j | s_j] + gamma E[V(s_{j+1}, a) | s_j] - |a - pos| E[c^d_j | s_j]
                   = Q~(s_j, a) - |a - pos| cost(s_j):

``pos`` enters only through the switching cost, as without delay (DESIGN §3), so
FQI learns ``Q~`` for the three actions on one row per minute, with the targets of
:func:`~fxdelay.learning.fqi.fqi_targets` computed from the *delayed* returns and
costs. ``cost(s_j) = E[c^d_j | s_j]`` is not known at ``D_j`` (it uses the fill
price); the decision uses the bar-close ``c_j = (spread / 2) / p_j``, which differs
from it by the relative move over ``delta`` seconds (about 1e-5 of a cost of 1e-5
of the notional: below a billionth of the notional per trade), so the greedy
decision is the one of :class:`~fxdelay.learning.fqi.QModel` with the bar-close cost,
exactly as the expert decides. The targets use the realised ``c^d``; its
expectation is what the regression estimates.

So delayed FQI is an :class:`~fxdelay.learning.expert.Expert` whose
``ExpertConfig.fill_delay_s`` is the delay: the same features, the same regressors,
the same checkpoints and the same iteration selection (the best validation return,
here *under the delay and the fill model*), trained by ``train_expert``. Under a
non-linear fill model (``calibrated``) the training and validation markets fill with
that model, so the learner learns the fills it will meet; the calibrated model's two
coefficients were fitted on the two tick days of February 2019, a fill model, not a
policy choice (no test-year return is read).
"""

from __future__ import annotations

import dataclasses

from fxdelay.common.errors import ConfigError
from fxdelay.learning.expert import ExpertConfig
from fxdelay.learning.fqi import FQIConfig


def delayed_fqi_config(
    expert: ExpertConfig,
    delay_s: float,
    price_model: str = "linear",
    fqi: FQIConfig | None = None,
) -> ExpertConfig:
    """The delayed FQI beside ``expert``: the same market, years and (unless ``fqi`` is
    given, e.g. from the 2018 search) FQI settings, rewards paid ``delay_s`` after each
    decision under ``price_model``."""
    if not 0 < delay_s <= 60:
        raise ConfigError(
            f"delayed FQI needs 0 < delay <= 60 s (the order fills by the next decision), "
            f"got {delay_s:g}"
        )
    market = dataclasses.replace(expert.market, price_model=price_model)
    return dataclasses.replace(
        expert, market=market, fqi=fqi or expert.fqi, fill_delay_s=float(delay_s)
    )


__all__ = ["delayed_fqi_config"]

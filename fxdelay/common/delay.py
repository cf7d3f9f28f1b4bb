"""The execution delay: one value, its unit in its name, and the one rule that turns it
into the number of pending actions.

The two sides count a delay differently, and each name says how:

- trading (``MarketConfig.delay_s``, CLI ``--delay-s``): **seconds**. An order decided
  at a one-minute bar close fills that many seconds later;
- control (``TaskSpec.delay``, CLI ``--delay-steps``): **environment steps**, possibly
  fractional (``fxdelay.control.wrappers.DelayWrapper``).

``n_pending`` is the number of the agent's own actions that are decided but not yet
known to have taken effect, the length of the action history in DIDA's augmented
state. It is computed here and nowhere else.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fxdelay.common.errors import ConfigError

#: Seconds between two trading decisions (one-minute bars).
BAR_S = 60.0


@dataclass(frozen=True)
class Delay:
    """An execution delay in seconds (trading) or in steps (control): give exactly one."""

    seconds: float | None = None
    steps: float | None = None

    def __post_init__(self) -> None:
        if (self.seconds is None) == (self.steps is None):
            raise ConfigError("a delay is given either in seconds or in steps, not both")
        value, unit = (self.seconds, "seconds") if self.steps is None else (self.steps, "steps")
        if value is None or not math.isfinite(value) or value < 0:
            raise ConfigError(f"delay must be a non-negative number of {unit}, got {value}")

    @property
    def n_pending(self) -> int:
        """Pending actions: on the trading side the delay in bars rounded up, at least one
        (the position held when the order fills is part of the state); on the control side
        the delay in steps rounded up (none without delay)."""
        if self.seconds is not None:
            return max(1, math.ceil(self.seconds / BAR_S - 1e-12))
        assert self.steps is not None
        return math.ceil(self.steps - 1e-9)

    def __str__(self) -> str:
        if self.seconds is not None:
            return f"{self.seconds:g}s"
        return f"{self.steps:g} steps"


__all__ = ["BAR_S", "Delay"]

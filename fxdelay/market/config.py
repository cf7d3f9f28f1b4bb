"""Market configuration: everything that fixes the accounting of a backtest."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from fxdelay.common.delay import Delay
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.data.symbols import DEFAULT_SYMBOL, SymbolSpec, symbol_spec

#: ``MarketConfig.spread``'s default: the pair's own default spread (the symbol table's
#: ``spread_pips`` in its pips), resolved to price units when the config is made
PAIR_DEFAULT = "default"
STATES = ("lags", "returns", "lags+returns")


def _minutes_of(hhmm: str) -> int:
    try:
        hh, mm = hhmm.split(":")
        minutes = int(hh) * 60 + int(mm)
    except ValueError as exc:
        raise ConfigError(f"session time {hhmm!r} is not HH:MM") from exc
    if not 0 <= minutes <= 24 * 60 or not 0 <= int(mm) < 60:
        raise ConfigError(f"session time {hhmm!r} is outside 00:00-24:00")
    return minutes


@dataclass(frozen=True)
class MarketConfig:
    """How the market is replayed.

    ``symbol`` is a pair of the symbol table (:mod:`fxdelay.data.symbols`): its pip is
    the unit of every feature and of the spread in pips. ``spread`` is the constant
    ask-bid spread in price units, or ``"data"`` to use the store's per-minute spread
    column; left at its default it is the pair's default spread (0.1 pip: 1e-5 on
    EUR-USD, 0.001 on USD-JPY, docs/design.md §6), resolved to price units here, so the
    config (and every cache key made from it) holds a price. A config moved to another
    pair keeps its spread in pips with :meth:`with_symbol`; ``dataclasses.replace``
    would keep the price. ``delay_s`` is the execution delay in seconds: an order decided at a bar
    close is filled ``delay_s`` seconds later. It is the trading side's one home of the
    delay (:attr:`delay`, :attr:`n_pending`); ``run_backtest(delay_s=...)`` and
    ``DIDARunConfig.delay_s`` replay or train on this market with another delay
    (``with_delay``). Session times are UTC, the
    session is one episode: flat at its start, forced flat at its end.

    A session whose end is earlier than its start runs overnight (``22:00-06:00``:
    the Sydney/Tokyo hours, which traders run across midnight UTC). Its decision day
    is the day it *starts*: the session of 2019-01-02 runs from 2019-01-02 22:00 to
    2019-01-03 06:00, its P&L is that day's, and a year holds the sessions that start
    in it. The time-of-day feature keeps counting past midnight (22 ... 29.98 h), so
    it grows through the session as it does for a daytime one. With a constant
    spread such hours flatter (docs/design.md §6: real spreads are several pips around the
    22:00 UTC rollover); ``spread="data"`` is the honest setting there.
    """

    symbol: str = DEFAULT_SYMBOL
    invested_usd: float = 100_000.0
    spread: float | str = PAIR_DEFAULT
    delay_s: float = 10.0
    session_start: str = "07:00"
    session_end: str = "17:00"
    window: int = 60
    price_model: str = "linear"
    min_session_coverage: float = 0.5
    # The state the expert and the delayed agent see (besides the hour of day):
    # "lags": the last ``window`` one-minute bid changes (the paper's state);
    # "returns": the bid change over each of the last ``returns_minutes`` minutes
    # (independent of ``window``), which axis-aligned trees split on directly
    # (README: what it changes);
    # "lags+returns": both.
    state: str = "returns"
    returns_minutes: tuple[int, ...] = (1, 2, 3, 5, 10, 20, 30, 60)

    def __post_init__(self) -> None:
        spec = symbol_spec(self.symbol)  # one sentence for an unknown pair
        object.__setattr__(self, "symbol", spec.name)
        if self.spread == PAIR_DEFAULT:
            object.__setattr__(self, "spread", spec.default_spread)
        if isinstance(self.spread, str):
            if self.spread != "data":
                raise ConfigError(f"spread must be a price or 'data', got {self.spread!r}")
        elif not math.isfinite(self.spread) or self.spread < 0:
            raise ConfigError(f"spread must be a non-negative price, got {self.spread}")
        if not math.isfinite(self.delay_s) or self.delay_s < 0:
            raise ConfigError(f"delay must be a non-negative number of seconds, got {self.delay_s}")
        if self.invested_usd <= 0:
            raise ConfigError(f"invested amount must be positive, got {self.invested_usd}")
        if self.window < 1:
            raise ConfigError(f"state window must be at least 1 minute, got {self.window}")
        if self.state not in STATES:
            raise ConfigError(f"unknown state {self.state!r} (choose {', '.join(STATES)})")
        object.__setattr__(self, "returns_minutes", tuple(int(m) for m in self.returns_minutes))
        if self.state != "lags" and (not self.returns_minutes or min(self.returns_minutes) < 1):
            raise ConfigError(
                f"returns_minutes must be whole minutes >= 1, got {list(self.returns_minutes)}"
            )
        if not 0 <= self.min_session_coverage <= 1:
            raise ConfigError("min_session_coverage must lie in [0, 1]")
        from fxdelay.market.prices import parse_price_model

        parse_price_model(self.price_model)  # ConfigError for an unknown model
        if self.session_start_min == 24 * 60:
            raise ConfigError(f"session start {self.session_start} is the end of the day")
        if self.session_start_min == self.session_end_min:
            raise ConfigError(
                f"session {self.session_start}-{self.session_end} is empty: start and end are "
                "the same time (use 00:00-24:00 for a whole day)"
            )

    @property
    def pair(self) -> SymbolSpec:
        """The pair's entry in the symbol table."""
        return symbol_spec(self.symbol)

    @property
    def pip(self) -> float:
        """One pip of the pair in price units: the unit of the state's price changes."""
        return self.pair.pip

    def state_definition(self) -> dict[str, Any]:
        """What a model's inputs mean, as its manifest records it: the pair and its pip
        (every price change of the state is in that pip, so a model learnt on one pair
        reads another's state 100 times off, or on another market altogether), the
        state's kind and its window and minutes."""
        return {
            "symbol": self.symbol,
            "pip": self.pip,
            "state": self.state,
            "window": self.window,
            "returns_minutes": list(self.returns_minutes),
        }

    def with_symbol(self, symbol: str) -> MarketConfig:
        """This market on another pair, its constant spread kept in pips (0.1 pip on
        EUR-USD is 0.1 pip on USD-JPY); ``"data"`` stays the store's column."""
        from dataclasses import replace

        spread: float | str = self.spread
        if not isinstance(spread, str):
            spread = symbol_spec(symbol).price(self.pair.pips(spread))
        return replace(self, symbol=symbol, spread=spread)

    @property
    def session_start_min(self) -> int:
        return _minutes_of(self.session_start)

    @property
    def session_end_min(self) -> int:
        return _minutes_of(self.session_end)

    @property
    def overnight(self) -> bool:
        """True when the session crosses midnight UTC (its end is before its start)."""
        return self.session_end_min < self.session_start_min

    @property
    def lookback(self) -> int:
        """Minutes of history the state needs before a decision."""
        need = self.window if self.state != "returns" else 0
        if self.state != "lags":
            need = max(need, max(self.returns_minutes))
        return need

    @property
    def steps_per_day(self) -> int:
        """Decisions per session: one at each minute boundary from start to end - 1 min
        (across midnight for an overnight session)."""
        return (self.session_end_min - self.session_start_min) % (24 * 60) or 24 * 60

    @property
    def delay(self) -> Delay:
        """The execution delay as a value (:class:`fxdelay.common.delay.Delay`)."""
        return Delay(seconds=self.delay_s)

    @property
    def n_pending(self) -> int:
        """Previous actions in the augmented state (:attr:`Delay.n_pending`)."""
        return self.delay.n_pending

    def with_delay(self, delay_s: float) -> MarketConfig:
        from dataclasses import replace

        return replace(self, delay_s=float(delay_s))


def refuse_other_pair(
    what: str, trained: MarketConfig | dict[str, Any], market: MarketConfig
) -> None:
    """One sentence when a model trained on one pair is given another's market: the
    state is defined per pair (:meth:`MarketConfig.state_definition`). ``trained`` is
    the model's market configuration, or the state definition (or market key) its
    manifest recorded; a recorded pip that the symbol table no longer gives is refused
    too."""
    if isinstance(trained, MarketConfig):
        trained = trained.state_definition()
    symbol = str(trained.get("symbol", market.symbol))
    if symbol != market.symbol:
        raise ModelError(
            f"{what} was trained on {symbol} and cannot act on {market.symbol}: its state is "
            f"{symbol}'s price changes in {symbol}'s pips; train one on {market.symbol}"
        )
    pip = trained.get("pip")
    if pip is not None and float(pip) != market.pip:
        raise ModelError(
            f"{what} learnt {symbol}'s state with a pip of {float(pip):g}, but the symbol "
            f"table now gives {market.pip:g}; train it again"
        )

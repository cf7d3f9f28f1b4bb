"""The symbol table: what each currency pair's prices mean, in one place.

A pair's **pip** is the unit its state, costs and spreads are counted in: 0.0001 for
EUR-USD and the other majors, 0.01 for USD-JPY (quoted to 3 decimals, so a 0.0001
pip there would make every feature 100 times too large). Its **decimals** are the
quote precision of the feeds (the fractional pip: 5 digits, 3 for JPY), which is also
Dukascopy's point. Its **default spread** is in its own pips. Its **plausible range**
is what the importer accepts: a file of USD-JPY bars (about 110) forced into EUR-USD
(about 1.1) lies far outside EUR-USD's range and is refused.

The table lives on the data floor so that the importer (range check) and the market
(features, costs, labels) both read it without an upward import. It is a registry like
the price models': a new pair is one :class:`SymbolSpec` and one
:func:`register_symbol` call; every lookup goes through :func:`symbol_spec`, which
refuses an unknown pair in one sentence.

Where the numbers come from:

- pips and decimals: the market convention every feed uses (HistData's and Dukascopy's
  files quote the majors to 5 decimals and USD-JPY to 3);
- default spread: 0.1 pip for every pair, the paper's EUR-USD setting (1e-5 price
  units, unchanged) carried over in each pair's own pip, so pairs are compared at the
  same cost in pips (the store's HistData bars are bid-only, so no pair has a measured
  spread there; ``--spread-pips`` or ``--spread data`` change it);
- plausible ranges: every quote of the pair since 1990 (the minute-bar era: HistData
  starts in 2000, Dukascopy in 2003), from the historical lows and highs rounded
  outward by about 5-10 %, for example EUR-USD 0.82 (October 2000) to 1.60 (July 2008),
  USD-JPY 75.3 (October 2011) to 162 (July 2024). They catch a pair forced into
  another of a different size (USD-JPY into EUR-USD, a price scaled by 100); pairs
  that trade at similar levels (USD-CHF and EUR-USD near 1) overlap and are told
  apart only by the files' names.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from fxdelay.common.errors import ConfigError
from fxdelay.common.registry import Registry


@dataclass(frozen=True)
class SymbolSpec:
    """One currency pair.

    :param name: the store's symbol (``EURUSD``).
    :param pip: one pip in price units.
    :param decimals: the quote precision (digits after the point of the feeds' prices).
    :param spread_pips: the default constant spread, in this pair's pips.
    :param price_range: (lowest, highest) price the importer accepts for it.
    :param help: the pair as a reader writes it, and what the range covers.
    """

    name: str
    pip: float
    decimals: int
    spread_pips: float
    price_range: tuple[float, float]
    help: str = ""

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[A-Z0-9]{3,12}", self.name):
            raise ConfigError(f"symbol name {self.name!r} must be upper-case letters and digits")
        if not (math.isfinite(self.pip) and self.pip > 0):
            raise ConfigError(f"{self.name}: a pip must be a positive price, got {self.pip}")
        if not 0 <= self.decimals <= 10:
            raise ConfigError(f"{self.name}: decimals must lie in 0-10, got {self.decimals}")
        if not (math.isfinite(self.spread_pips) and self.spread_pips >= 0):
            raise ConfigError(f"{self.name}: the default spread must be >= 0 pips")
        lo, hi = (float(x) for x in self.price_range)
        if not 0 < lo < hi:
            raise ConfigError(f"{self.name}: the plausible range needs 0 < low < high")
        object.__setattr__(self, "price_range", (lo, hi))

    @property
    def point(self) -> float:
        """The smallest quoted step, ``10 ** -decimals`` (Dukascopy's integer unit)."""
        return float(10.0**-self.decimals)

    def price(self, pips: float) -> float:
        """``pips`` of this pair in price units (rounded to 12 digits, so 0.1 pip of
        EUR-USD is exactly the 1e-5 it always was)."""
        return round(float(pips) * self.pip, 12)

    def pips(self, price: float) -> float:
        """A price difference in this pair's pips."""
        return float(price) / self.pip

    @property
    def default_spread(self) -> float:
        """The default constant spread in price units."""
        return self.price(self.spread_pips)

    def range_text(self) -> str:
        lo, hi = self.price_range
        return f"{lo:g}-{hi:g}"

    def outside(self, low: float, high: float) -> bool:
        """Whether prices from ``low`` to ``high`` leave the plausible range."""
        lo, hi = self.price_range
        return bool(low < lo or high > hi)


SYMBOLS: Registry[SymbolSpec] = Registry("symbol")


def register_symbol(spec: SymbolSpec) -> SymbolSpec:
    """Add a pair to the table (a new pair is one spec and one call here)."""
    return SYMBOLS.register(spec.name, spec)


def unregister_symbol(name: str) -> None:
    """Remove a pair registered by :func:`register_symbol` (tests, plug-ins)."""
    SYMBOLS.unregister(name)


def symbol_spec(symbol: str) -> SymbolSpec:
    """The table's entry for ``symbol`` (``eur/usd`` reads as ``EURUSD``); one sentence
    naming the known pairs for any other."""
    name = str(symbol).strip().upper().replace("/", "").replace("-", "")
    spec = SYMBOLS.get(name)
    if spec is None:
        raise ConfigError(
            f"unknown symbol {symbol!r}: the symbol table knows {', '.join(SYMBOLS)} "
            "(a new pair is one register_symbol call in fxdelay/data/symbols.py)"
        )
    return spec


def symbol_names() -> list[str]:
    return list(SYMBOLS)


for _spec in (
    SymbolSpec("EURUSD", 1e-4, 5, 0.1, (0.75, 1.70), "EUR-USD: 0.82 (2000) to 1.60 (2008)"),
    SymbolSpec("GBPUSD", 1e-4, 5, 0.1, (0.95, 2.25), "GBP-USD: 1.035 (2022) to 2.12 (2007)"),
    SymbolSpec("USDJPY", 1e-2, 3, 0.1, (70.0, 170.0), "USD-JPY: 75.3 (2011) to 162 (2024)"),
    SymbolSpec("USDCHF", 1e-4, 5, 0.1, (0.65, 1.95), "USD-CHF: 0.71 (2011) to 1.83 (2000)"),
    SymbolSpec("AUDUSD", 1e-4, 5, 0.1, (0.42, 1.18), "AUD-USD: 0.48 (2001) to 1.11 (2011)"),
    SymbolSpec("USDCAD", 1e-4, 5, 0.1, (0.85, 1.72), "USD-CAD: 0.91 (2007) to 1.62 (2002)"),
):
    register_symbol(_spec)
#: the pair the product runs on when none is named (the paper's)
DEFAULT_SYMBOL = "EURUSD"
SYMBOLS.protect(DEFAULT_SYMBOL, "the default")


# --------------------------------------------------------------------------- file names

_CURRENCIES = set(
    "EUR USD GBP JPY CHF AUD NZD CAD SEK NOK DKK PLN HUF CZK TRY ZAR MXN SGD HKD CNH XAU XAG".split()
)
_PAIR_RE = re.compile(r"(?<![A-Z])([A-Z]{6})(?![A-Z])")


def symbols_in_name(name: str) -> list[str]:
    """Every currency pair a name mentions, in order (a HistData zip's label
    ``HISTDATA_COM_ASCII_USDJPY_M12019.zip:DAT_ASCII_USDJPY_M1_2019.csv`` mentions one
    twice). Only names that spell two known ISO currencies count, so ``BID_candles``
    or a date never look like a pair."""
    out = []
    for m in _PAIR_RE.finditer(name.upper().replace("-", "_")):
        pair = m.group(1)
        if pair[:3] in _CURRENCIES and pair[3:] in _CURRENCIES and pair[:3] != pair[3:]:
            out.append(pair)
    return out


def symbol_in_name(name: str) -> str | None:
    """The first currency pair a file name mentions (``DAT_ASCII_EURUSD_M1_2019.csv``),
    if any: an import puts a file into the pair its name says, and refuses one whose
    name says another pair than the import's."""
    found = symbols_in_name(name)
    return found[0] if found else None

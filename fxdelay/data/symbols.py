"""Guessing the currency pair a file is about from its name.

An import is for one symbol; a file whose name says another pair
(``DAT_ASCII_GBPUSD_M1_2019.csv`` in an EURUSD import) is refused rather than
merged into the wrong series. Only names that spell two known ISO currencies count,
so ``BID_candles`` or a date never look like a pair.
"""

from __future__ import annotations

import re

_CURRENCIES = set(
    "EUR USD GBP JPY CHF AUD NZD CAD SEK NOK DKK PLN HUF CZK TRY ZAR MXN SGD HKD CNH XAU XAG".split()
)
_PAIR_RE = re.compile(r"(?<![A-Z])([A-Z]{6})(?![A-Z])")


def symbol_in_name(name: str) -> str | None:
    """The currency pair a file name mentions (``DAT_ASCII_EURUSD_M1_2019.csv``), if any."""
    for m in _PAIR_RE.finditer(name.upper().replace("-", "_")):
        pair = m.group(1)
        if pair[:3] in _CURRENCIES and pair[3:] in _CURRENCIES and pair[:3] != pair[3:]:
            return pair
    return None

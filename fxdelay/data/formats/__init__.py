"""The registry of file formats the store imports: one reader per format, by name.

``read_file(path, fmt)`` resolves ``fmt`` here and nowhere else. ``auto`` picks the
reader from the file: ``.bi5`` is Dukascopy's binary format; text files are
recognised by content (HistData ASCII / MetaTrader, EMM). A new source format is
one reader function plus one :class:`Format` entry in :data:`REGISTRY`.

Readers return a :class:`ParsedFile` (minute bars), a :class:`TickFile` (ticks) or
:class:`Skipped` (a file that is known but holds nothing to import, with why).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from fxdelay.common.errors import DataError
from fxdelay.data.formats import text
from fxdelay.data.formats.dukascopy import TickFile, read_bi5
from fxdelay.data.formats.text import (
    ASK_FIELDS,
    HISTDATA_TZ,
    PRICE_FIELDS,
    CsvOptions,
    ParsedFile,
    Skipped,
    detect_format,
    parse_tz,
)

Parsed = ParsedFile | TickFile | Skipped


@dataclass(frozen=True)
class Format:
    name: str
    help: str
    suffixes: tuple[str, ...]  # file names a folder search picks up for this format
    read: Callable[[Path, CsvOptions], Parsed]


def _text(name: str) -> Callable[[Path, CsvOptions], Parsed]:
    return lambda path, opts: text.read_file(path, name, opts)


TEXT_SUFFIXES = (".csv", ".txt", ".gz", ".zip", ".tsv")
REGISTRY: dict[str, Format] = {
    f.name: f
    for f in (
        Format(
            "histdata-ascii",
            "YYYYMMDD HHMMSS;open;high;low;close;volume, EST without DST",
            TEXT_SUFFIXES,
            _text("histdata-ascii"),
        ),
        Format(
            "histdata-mt",
            "YYYY.MM.DD,HH:MM,open,high,low,close,volume, EST without DST",
            TEXT_SUFFIXES,
            _text("histdata-mt"),
        ),
        Format(
            "emm", "header datetime;open;high;low;close;volume, UTC", TEXT_SUFFIXES, _text("emm")
        ),
        Format("csv", "any headered CSV: --tz and --column as needed", TEXT_SUFFIXES, _text("csv")),
        Format(
            "dukascopy",
            "Dukascopy .bi5 ticks (HHh_ticks.bi5) and minute candles, zero-based month folders",
            (".bi5",),
            lambda path, opts: read_bi5(path),
        ),
    )
}
FORMATS = ("auto", *REGISTRY)
DATA_SUFFIXES = tuple(sorted({s for f in REGISTRY.values() for s in f.suffixes}))


def read_file(path: Path, fmt: str = "auto", csv_options: CsvOptions | None = None) -> Parsed:
    """Parse one file with the reader of ``fmt`` (``auto``: by extension, then content)."""
    if fmt not in FORMATS:
        raise DataError(f"unknown format {fmt!r}; use one of {', '.join(FORMATS)}")
    opts = csv_options or CsvOptions()
    if fmt == "auto":
        if path.name.lower().endswith(".bi5"):
            return REGISTRY["dukascopy"].read(path, opts)
        return text.read_file(path, "auto", opts)
    return REGISTRY[fmt].read(path, opts)


__all__ = [
    "ASK_FIELDS",
    "DATA_SUFFIXES",
    "FORMATS",
    "HISTDATA_TZ",
    "PRICE_FIELDS",
    "REGISTRY",
    "CsvOptions",
    "Format",
    "Parsed",
    "ParsedFile",
    "Skipped",
    "TickFile",
    "detect_format",
    "parse_tz",
    "read_file",
]

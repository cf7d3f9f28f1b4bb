"""Dukascopy's own binary files (``.bi5``): hour tick files and candle files.

A ``.bi5`` file is an LZMA stream of big-endian fixed-size records, dated by where
it sits in Dukascopy's URL layout, with a **zero-based month**::

    EURUSD/2019/01/04/10h_ticks.bi5          ticks of 2019-02-04 10:00-11:00 UTC
    EURUSD/2019/01/04/BID_candles_min_1.bi5  minute bid candles of 2019-02-04
    EURUSD/2019/01/BID_candles_hour_1.bi5    hour candles of February 2019
    EURUSD/2019/BID_candles_day_1.bi5        day candles of 2019

- ticks: 20-byte records ``>IIIff`` = ms since the hour, ask, bid (in points,
  1e-5 for EUR-USD, 1e-3 for yen pairs), ask and bid volume;
- candles: 24-byte records ``>IIIIIf`` = seconds since the period's start, open,
  close, low, high (note the order), volume.

Minute candles become bars (zero-volume candles are Dukascopy's filler for minutes
without a tick and are left out; an ``ASK_candles_min_1.bi5`` beside a bid file
gives the spread). Hour and day candles are not minute bars and are skipped with a
note. The layout checks here (LZMA, whole records, dates) name the file; price
and order rules are :mod:`fxdelay.data.validate`'s, as for every format.
"""

from __future__ import annotations

import lzma
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from fxdelay.common.errors import DataError
from fxdelay.data.formats.text import ParsedFile, Skipped
from fxdelay.data.symbols import symbol_spec

TICK_DTYPE = np.dtype([("ms", ">u4"), ("ask", ">u4"), ("bid", ">u4"), ("av", ">f4"), ("bv", ">f4")])
CANDLE_DTYPE = np.dtype(
    [("s", ">u4"), ("open", ">u4"), ("close", ">u4"), ("low", ">u4"), ("high", ">u4"), ("v", ">f4")]
)
_TICK_RE = re.compile(r"^(\d{2})h_ticks\.bi5$", re.IGNORECASE)
_CANDLE_RE = re.compile(r"^(BID|ASK)_candles_(min|hour|day)_1\.bi5$", re.IGNORECASE)
_HOUR_NS = 3_600_000_000_000


@dataclass
class TickFile:
    """One hour of ticks: int64 UTC ns ``time``, ``bid``, ``ask`` (price units)."""

    source: str  # Dukascopy path from the symbol folder on, e.g. EURUSD/2019/01/04/10h_ticks.bi5
    path: Path
    symbol: str
    span: tuple[int, int]  # [start, end) ns of the hour the file covers
    time: np.ndarray
    bid: np.ndarray
    ask: np.ndarray
    format: str = "dukascopy"

    @property
    def rows(self) -> int:
        return len(self.time)


def point(symbol: str) -> float:
    """Dukascopy's price unit: the pair's quote precision in the symbol table (1e-3 for
    USD-JPY, 1e-5 for the other majors)."""
    return symbol_spec(symbol).point


def _layout(path: Path, n_date_parts: int) -> tuple[str, list[int]]:
    """(symbol, [year, month (1-based), day, ...]) from the folders above ``path``."""
    parts = path.parts[-(n_date_parts + 2) : -1]
    if len(parts) != n_date_parts + 1 or not all(p.isdigit() for p in parts[1:]):
        raise DataError(
            f"{path}: a Dukascopy file must sit in Dukascopy's folders "
            f"SYMBOL/YYYY/MM/DD/ (zero-based month) so that its records can be dated"
        )
    symbol = parts[0].upper()
    nums = [int(p) for p in parts[1:]]
    if len(nums) >= 2:
        nums[1] += 1  # zero-based month folder
    return symbol, nums


def _records(path: Path, dtype: np.dtype, what: str) -> np.ndarray | None:
    data = path.read_bytes()
    if not data:
        return None  # Dukascopy serves an empty file for an hour without ticks
    try:
        raw = lzma.decompress(data)
    except (lzma.LZMAError, EOFError) as exc:
        raise DataError(f"{path}: corrupt LZMA data ({exc}); download the file again") from exc
    if len(raw) % dtype.itemsize:
        raise DataError(
            f"{path}: {len(raw)} bytes after LZMA is not a whole number of "
            f"{dtype.itemsize}-byte {what} records ({len(raw) / dtype.itemsize:.2f}); "
            "the file is truncated or not a Dukascopy file"
        )
    return np.frombuffer(raw, dtype=dtype)


def _source(path: Path, n_date_parts: int) -> str:
    return "/".join(path.parts[-(n_date_parts + 2) :])


def read_bi5(path: Path, symbol: str | None = None) -> TickFile | ParsedFile | Skipped:
    """Parse one ``.bi5`` file (ticks or candles), dating it by its folders."""
    name = path.name
    m = _TICK_RE.match(name)
    if m:
        sym, (y, mo, d) = _layout(path, 3)
        hour = int(m.group(1))
        try:
            start = pd.Timestamp(year=y, month=mo, day=d, hour=hour, tz="UTC").value
        except ValueError as exc:
            raise DataError(f"{path}: the folders give no valid date ({exc})") from exc
        rec = _records(path, TICK_DTYPE, "tick")
        if rec is None or len(rec) == 0:
            return Skipped(path, "Dukascopy tick file without ticks (market closed that hour)")
        ms = rec["ms"].astype(np.int64)
        if ms.max() >= 3_600_000:
            k = int(np.argmax(ms >= 3_600_000))
            raise DataError(
                f"{path}: record {k + 1} is {ms[k]} ms after the hour, outside the file's hour"
            )
        pt = point(sym)
        return TickFile(
            source=_source(path, 3),
            path=path,
            symbol=sym,
            span=(start, start + _HOUR_NS),
            time=start + ms * 1_000_000,
            bid=np.round(rec["bid"].astype(np.float64) * pt, 10),
            ask=np.round(rec["ask"].astype(np.float64) * pt, 10),
        )
    m = _CANDLE_RE.match(name)
    if not m:
        raise DataError(
            f"{path}: not a Dukascopy file name (HHh_ticks.bi5 or "
            "BID_/ASK_candles_min|hour|day_1.bi5)"
        )
    side, period = m.group(1).upper(), m.group(2).lower()
    if period != "min":
        return Skipped(path, f"Dukascopy {period} candles: the store keeps one-minute bars")
    if side == "ASK":
        bid_file = path.with_name(name.replace("ASK", "BID").replace("ask", "bid"))
        if bid_file.is_file():
            return Skipped(path, "Dukascopy ask candles: read with the bid file beside them")
        return Skipped(path, "Dukascopy ask candles without bid candles: bars are bid prices")
    sym, (y, mo, d) = _layout(path, 3)
    try:
        day = pd.Timestamp(year=y, month=mo, day=d, tz="UTC").value
    except ValueError as exc:
        raise DataError(f"{path}: the folders give no valid date ({exc})") from exc
    rec = _records(path, CANDLE_DTYPE, "candle")
    if rec is None or len(rec) == 0:
        return Skipped(path, "Dukascopy candle file without candles")
    pt = point(sym)
    line = np.arange(1, len(rec) + 1, dtype=np.int64)  # record number, for messages
    cols = {
        k: np.round(rec[k].astype(np.float64) * pt, 10) for k in ("open", "high", "low", "close")
    }
    keep = rec["v"] > 0
    if not keep.any():
        return Skipped(path, "Dukascopy minute candles all of zero volume (market closed)")
    ask_file = path.with_name("ASK" + name[3:])
    if ask_file.is_file():
        ask = _records(ask_file, CANDLE_DTYPE, "candle")
        if ask is None or len(ask) != len(rec) or (ask["s"] != rec["s"]).any():
            raise DataError(f"{ask_file}: the ask candles do not match the bid candles beside them")
        cols["ask_open"] = np.round(ask["open"].astype(np.float64) * pt, 10)
        cols["ask_close"] = np.round(ask["close"].astype(np.float64) * pt, 10)
    time = day + rec["s"].astype(np.int64) * 1_000_000_000
    frame = pd.DataFrame(
        {"time": pd.DatetimeIndex(time[keep].view("datetime64[ns]")).tz_localize("UTC")}
    )
    for name_, col in cols.items():
        frame[name_] = col[keep]
    frame["line"] = line[keep]
    return ParsedFile(
        source=_source(path, 3),
        path=path,
        format="dukascopy",
        tz="UTC",
        frame=frame,
        rows_read=len(rec),
    )

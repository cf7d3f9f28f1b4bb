"""A continuous one-minute grid over a period, so that time arithmetic is index arithmetic."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from fxdelay.common.errors import DataError

_MIN_NS = 60_000_000_000


@dataclass(frozen=True)
class MinuteGrid:
    """Bid OHLC on every minute from ``start`` on; missing bars are flat at the last close.

    A missing minute (no trade) carries the previous close as open/high/low/close, so
    the price simply does not move there; ``real`` marks the bars the data had.
    """

    start_ns: int
    open: np.ndarray
    high: np.ndarray
    low: np.ndarray
    close: np.ndarray
    spread: np.ndarray | None
    real: np.ndarray

    @property
    def minute_ns(self) -> np.ndarray:
        return self.start_ns + np.arange(len(self.close), dtype=np.int64) * _MIN_NS

    def index_of(self, times: pd.DatetimeIndex | np.ndarray) -> np.ndarray:
        ns = pd.DatetimeIndex(times).as_unit("ns").asi8
        return np.asarray((ns - self.start_ns) // _MIN_NS)

    def __len__(self) -> int:
        return len(self.close)


def grid_from_bars(bars: pd.DataFrame, start: pd.Timestamp, end: pd.Timestamp) -> MinuteGrid:
    """Reindex ``bars`` (UTC minute index, bid OHLC, optional ``spread``) onto ``[start, end)``."""
    if bars.empty:
        raise DataError("no bars in the requested period")
    start = pd.Timestamp(start).tz_convert("UTC").floor("min")
    end = pd.Timestamp(end).tz_convert("UTC").ceil("min")
    full = pd.date_range(start, end, freq="min", inclusive="left")
    idx = pd.DatetimeIndex(bars.index).as_unit("ns")
    pos = ((idx.asi8 - full[0].as_unit("ns").value) // _MIN_NS).astype(np.int64)
    inside = (pos >= 0) & (pos < len(full))
    pos = pos[inside]
    n = len(full)
    real = np.zeros(n, dtype=bool)
    real[pos] = True
    cols = {}
    for name in ("open", "high", "low", "close"):
        arr = np.full(n, np.nan)
        arr[pos] = bars[name].to_numpy(dtype=np.float64)[inside]
        cols[name] = arr
    # Forward-fill the close; a missing bar is flat at it.
    close = pd.Series(cols["close"]).ffill()
    first_open = cols["open"][pos[0]] if len(pos) else np.nan
    close = close.fillna(first_open).to_numpy()
    prev_close = np.concatenate([[first_open], close[:-1]])
    for name in ("open", "high", "low"):
        cols[name] = np.where(real, cols[name], prev_close)
    cols["close"] = close
    spread = None
    if "spread" in bars.columns and bars["spread"].notna().any():
        sp = np.full(n, np.nan)
        sp[pos] = bars["spread"].to_numpy(dtype=np.float64)[inside]
        spread = pd.Series(sp).ffill().bfill().to_numpy()
    return MinuteGrid(
        start_ns=int(full[0].as_unit("ns").value),
        open=cols["open"],
        high=cols["high"],
        low=cols["low"],
        close=cols["close"],
        spread=spread,
        real=real,
    )

"""What the store holds: bar counts per UTC year and month, first/last bar, gaps.

A *gap* is a pause between two consecutive bars longer than ``gap_minutes``
(default 60) measured from bar open to bar open. The weekly closure is not a
gap: a pause that starts on Friday at or after 19:00 UTC (or on Saturday) and
ends by Sunday 23:59 UTC. A weekend whose reopening comes later than Sunday
23:59 UTC (or whose close came before Friday 19:00 UTC) is reported, with kind
``"weekend, extended"``; a pause of a day or more without a Saturday (New Year)
is ``"closed day"``; a week or more is ``"no data"``; all others are ``"intraday"``.

Nothing here reads the data: every year file carries its summary (rows per month,
first/last, pauses longer than :data:`fxdelay.data.stats.PAUSE_MIN` minutes, ticks
per day), written by the import, so four years answer in milliseconds. Only a
``gap_minutes`` below that threshold, or a file from before summaries, reads times.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from fxdelay.data.layout import normalize_symbol, partition_path, store_root, years_text
from fxdelay.data.read import available_years, read_partition
from fxdelay.data.stats import PAUSE_MIN, read_summary
from fxdelay.data.symbols import SYMBOLS

MONTHS = ("Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec")


@dataclass
class Gap:
    last_bar: pd.Timestamp  # last bar before the pause (UTC)
    next_bar: pd.Timestamp  # first bar after it (UTC)
    kind: str  # "intraday" or "weekend, extended"

    @property
    def minutes(self) -> int:
        return int((self.next_bar - self.last_bar) / pd.Timedelta(minutes=1))

    def to_dict(self) -> dict:
        return {
            "last_bar": self.last_bar.isoformat(),
            "next_bar": self.next_bar.isoformat(),
            "minutes": self.minutes,
            "kind": self.kind,
        }


@dataclass
class TickInfo:
    """Tick coverage: ticks per UTC day, first/last tick, median spread (price units)."""

    years: list[int]
    days: dict[pd.Timestamp, int]
    first: pd.Timestamp | None
    last: pd.Timestamp | None
    total: int
    median_spread: float | None
    pip: float | None = None  # the pair's (the symbol table's), to print the spread in pips

    def to_dict(self) -> dict:
        return {
            "total": self.total,
            "first": _iso(self.first),
            "last": _iso(self.last),
            "median_spread": self.median_spread,
            "days": {f"{d:%Y-%m-%d}": int(n) for d, n in self.days.items()},
        }

    def to_text(self) -> list[str]:
        if not self.total:
            return ["No ticks in the store."]
        out = [
            f"Ticks: {self.total:,} in {len(self.days)} UTC day(s), "
            f"{self.first:%Y-%m-%d %H:%M:%S} .. {self.last:%Y-%m-%d %H:%M:%S} UTC"
            + (
                ""
                if self.median_spread is None
                else f", median spread {self.median_spread / self.pip:.2f} pip"
                if self.pip
                else f", median spread {self.median_spread:g}"
            ),
        ]
        out += [f"  {d:%Y-%m-%d %a}: {n:>9,} ticks" for d, n in self.days.items()]
        return out


@dataclass
class StoreInfo:
    """Coverage of one symbol in the store. ``counts``: years x months (1-12), bars, UTC."""

    symbol: str
    data_dir: Path
    years: list[int]
    counts: pd.DataFrame
    first: pd.Timestamp | None
    last: pd.Timestamp | None
    total: int
    has_spread: bool
    gap_minutes: int
    gaps: list[Gap] = field(default_factory=list)
    sources: list[str] = field(default_factory=list)
    ticks: TickInfo | None = None

    def to_dict(self) -> dict:
        """Everything ``fxdelay data info --json`` prints: plain JSON types, times ISO 8601."""
        return {
            "symbol": self.symbol,
            "data_dir": str(self.data_dir),
            "years": [int(y) for y in self.years],
            "total": int(self.total),
            "first": _iso(self.first),
            "last": _iso(self.last),
            "has_spread": bool(self.has_spread),
            "counts": {str(y): [int(v) for v in row] for y, row in self.counts.iterrows()},
            "gap_minutes": self.gap_minutes,
            "gaps": [g.to_dict() for g in self.gaps],
            "sources": list(self.sources),
            "ticks": None if self.ticks is None else self.ticks.to_dict(),
        }

    def to_text(self) -> str:
        tick_lines = ["", *self.ticks.to_text()] if self.ticks is not None else []
        if not self.years:
            return "\n".join(
                [
                    f"The store {self.data_dir}/ holds no {self.symbol} bars; "
                    "run `fxdelay data import PATH...` or `fxdelay data download`.",
                    *tick_lines,
                ]
            )
        out = [
            f"{self.symbol} in {self.data_dir}/: {self.total:,} one-minute bars, "
            f"years {years_text(self.years)}, UTC "
            f"{self.first:%Y-%m-%d %H:%M} .. {self.last:%Y-%m-%d %H:%M}"
            + (
                "; some bars carry a spread" if self.has_spread else "; bid only (no spread column)"
            ),
            "",
            "Bars per UTC month:",
            "year  " + " ".join(f"{m:>6}" for m in MONTHS) + "    total",
        ]
        for y, row in self.counts.iterrows():
            out.append(
                f"{y:<5} "
                + " ".join(f"{int(v):>6}" for v in row.to_numpy())
                + f" {int(row.sum()):>8}"
            )
        out.append("")
        if self.gaps:
            out.append(f"Gaps longer than {self.gap_minutes} min (weekend closures excluded), UTC:")
            for g in self.gaps:
                out.append(
                    f"  {g.last_bar:%Y-%m-%d %H:%M} -> {g.next_bar:%Y-%m-%d %H:%M}  "
                    f"({_human(g.minutes)}, {g.kind})"
                )
        else:
            out.append(f"No gaps longer than {self.gap_minutes} min outside weekend closures.")
        return "\n".join(out + tick_lines)


def _iso(t: pd.Timestamp | None) -> str | None:
    return t.isoformat() if t is not None else None


def _human(minutes: int) -> str:
    h, m = divmod(minutes, 60)
    if h >= 24:
        d, h = divmod(h, 24)
        return f"{d} d {h} h {m} min"
    return f"{h} h {m} min" if h else f"{m} min"


def _is_weekend(last: pd.DatetimeIndex, nxt: pd.DatetimeIndex) -> np.ndarray:
    week = pd.Timedelta(days=7)
    # Friday 19:00 UTC of the week `last` falls in (Monday-based weeks)
    monday = last.normalize() - pd.to_timedelta(last.day_of_week, unit="D")
    fri19 = monday + pd.Timedelta(days=4, hours=19)
    sun_end = monday + pd.Timedelta(days=7)
    ok = (last >= fri19) & (nxt <= sun_end) & (nxt - last < week)
    return np.asarray(ok)


def _tick_info(sym: str, data_dir) -> TickInfo | None:
    years = available_years(sym, data_dir, dataset="ticks")
    if not years:
        return None
    sums = [read_summary(partition_path(sym, y, data_dir, "ticks"), "ticks") for y in years]
    days: dict[pd.Timestamp, int] = {}
    for s in sums:
        for d, n in s["days"]:
            days[pd.Timestamp(int(d) * 86_400_000_000_000, tz="UTC")] = int(n)
    medians = [s["median_spread"] for s in sums if s.get("median_spread") is not None]
    return TickInfo(
        years=years,
        days=dict(sorted(days.items())),
        first=pd.Timestamp(min(s["first"] for s in sums), tz="UTC"),
        last=pd.Timestamp(max(s["last"] for s in sums), tz="UTC"),
        total=sum(s["rows"] for s in sums),
        median_spread=float(np.median(medians)) if medians else None,
        pip=SYMBOLS[sym].pip if sym in SYMBOLS else None,
    )


def _pauses(sym: str, data_dir, years: list[int], sums: list[dict], gap_minutes: int) -> np.ndarray:
    """(n, 2) int64 ns: last bar before and first bar after every pause > gap_minutes."""
    if gap_minutes >= PAUSE_MIN:
        parts = [np.asarray(s["pauses"], np.int64).reshape(-1, 2) for s in sums]
        # pauses across a year boundary: the last bar of one file, the first of the next
        parts += [
            np.array([[a["last"], b["first"]]], np.int64)
            for a, b in zip(sums, sums[1:], strict=False)
        ]
        p = np.concatenate(parts) if parts else np.empty((0, 2), np.int64)
        p = p[np.argsort(p[:, 0], kind="stable")]
    else:  # finer than the summaries: read the times
        ns = np.concatenate(
            [
                read_partition(partition_path(sym, y, data_dir), columns=["time"])["time"]
                .cast(pa.int64())
                .to_numpy()
                for y in years
            ]
        )
        i = np.flatnonzero(np.diff(ns) > 0)
        p = np.stack([ns[i], ns[i + 1]], axis=1)
    return p[(p[:, 1] - p[:, 0]) > gap_minutes * 60_000_000_000]


def store_info(
    symbol: str = "EURUSD",
    data_dir: str | os.PathLike[str] | None = None,
    gap_minutes: int = 60,
) -> StoreInfo:
    """Coverage table, first/last bar, gaps and tick coverage of ``symbol`` in the store."""
    sym = normalize_symbol(symbol)
    root = store_root(data_dir)
    years = available_years(sym, data_dir)
    ticks = _tick_info(sym, data_dir)
    empty = pd.DataFrame(columns=range(1, 13), dtype=np.int64)
    if not years:
        return StoreInfo(sym, root, [], empty, None, None, 0, False, gap_minutes, ticks=ticks)
    sums = [read_summary(partition_path(sym, y, data_dir), "bars") for y in years]
    counts = pd.DataFrame(
        [s["months"] for s in sums], index=pd.Index(years, name="year"), columns=range(1, 13)
    ).astype(np.int64)
    counts.columns.name = "month"
    p = _pauses(sym, data_dir, years, sums, gap_minutes)
    last = pd.DatetimeIndex(p[:, 0].view("datetime64[ns]")).tz_localize("UTC")
    nxt = pd.DatetimeIndex(p[:, 1].view("datetime64[ns]")).tz_localize("UTC")
    weekend = _is_weekend(last, nxt)
    # a pause that contains a Saturday but is longer than the weekly closure is "extended"
    sat = last.normalize() + pd.to_timedelta((5 - last.day_of_week) % 7, unit="D")
    has_saturday = np.asarray((sat > last) & (sat < nxt)) | np.asarray(last.day_of_week == 5)
    long = np.asarray((nxt - last) >= pd.Timedelta(hours=24))
    huge = np.asarray((nxt - last) >= pd.Timedelta(days=7))

    def kind(sa: bool, lo: bool, hu: bool) -> str:
        if hu:
            return "no data"
        return "weekend, extended" if sa else ("closed day" if lo else "intraday")

    gaps = [
        Gap(a, b, kind(sa, lo, hu))
        for a, b, w, sa, lo, hu in zip(last, nxt, weekend, has_saturday, long, huge, strict=True)
        if not w
    ]
    return StoreInfo(
        symbol=sym,
        data_dir=root,
        years=years,
        counts=counts,
        first=pd.Timestamp(sums[0]["first"], tz="UTC"),
        last=pd.Timestamp(sums[-1]["last"], tz="UTC"),
        total=int(sum(s["rows"] for s in sums)),
        has_spread=any(s["has_spread"] for s in sums),
        gap_minutes=gap_minutes,
        gaps=gaps,
        sources=sorted({src for s in sums for src in s["sources"]}),
        ticks=ticks,
    )

"""Checks every imported file must pass, and the clean-up of one file's rows.

Row rules (a failing row refuses the file, or is dropped with ``drop_bad_rows``):
unparseable fields, non-finite or non-positive prices, ``low > min(open, close)``,
``high < max(open, close)``, a timestamp off the minute boundary, ask below bid
(ask open < bid open or ask close < bid close: the two instantaneous quotes of a
bar; ask high/low are not compared because brokers build them from separate tick
streams), a negative spread.

Order rules: a file sorted newest-first (most steps go backwards) is read
reversed. Then a row whose time is not later than every row before it must
exactly repeat a bar already read (dropped as an identical duplicate); a
different bar for a minute already read is a conflict, an earlier new minute is
"timestamps run backwards". Both are errors naming file and lines.

Tick rules (:func:`check_ticks`, a failing tick refuses its file): finite positive
bid and ask, ask not below bid, time never running backwards.

Clock rule (:func:`check_clock`): the forex week opens Sunday 21:00-22:00 UTC and
closes Friday 21:00-22:00 UTC, whatever the daylight-saving season. For a file
that spans at least one weekend (a pause of 24 h to 4 days that contains a
Saturday noon), the median weekly open
(first bar after such a gap) must fall on Sunday 19:00-23:59 UTC, and the median
weekly close (last bar before it) on Friday 19:00-23:59 UTC; and no more than 10
bars may fall between Saturday 00:00 and Sunday 19:00 UTC. Medians tolerate a
holiday or a late reopening; a clock off by two hours or more fails. A file that
spans no weekend is not checked.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from fxdelay.common.errors import DataError
from fxdelay.data.formats import PRICE_FIELDS, ParsedFile, TickFile

MAX_LISTED = 5


@dataclass
class FileCheck:
    """What cleaning one file did."""

    reversed: bool = False
    duplicates: int = 0  # identical repeated bars dropped
    dropped: list[tuple[int, str]] = field(
        default_factory=list
    )  # (line, reason) with drop_bad_rows


def _fmt_rows(rows: list[tuple[int, str]]) -> str:
    shown = "; ".join(f"line {n}: {r}" for n, r in rows[:MAX_LISTED])
    more = f" (and {len(rows) - MAX_LISTED} more)" if len(rows) > MAX_LISTED else ""
    return shown + more


def _row_failures(f: pd.DataFrame) -> pd.Series:
    """Reason per row ('' when the row passes)."""
    if _rows_pass(f):
        return pd.Series("", index=f.index, dtype=object)
    reason = pd.Series("", index=f.index, dtype=object)

    def mark(mask: np.ndarray | pd.Series, text: str) -> None:
        m = np.asarray(mask) & (reason.to_numpy() == "")
        if m.any():
            reason[m] = text

    prices = f[list(PRICE_FIELDS)].to_numpy()
    mark(~np.isfinite(prices).all(axis=1), "non-finite price")
    mark((prices <= 0).any(axis=1), "non-positive price")
    o, h, lo, c = (f[k].to_numpy() for k in PRICE_FIELDS)
    mark(lo > np.minimum(o, c), "low above min(open, close)")
    mark(h < np.maximum(o, c), "high below max(open, close)")
    mark(lo > h, "low above high")
    ns = pd.DatetimeIndex(f["time"]).as_unit("ns").asi8
    mark(ns % 60_000_000_000 != 0, "timestamp not on a minute boundary")
    for side in ("open", "close"):
        ask = f"ask_{side}"
        if ask in f:
            a = f[ask].to_numpy()
            mark(~np.isfinite(a) | (a <= 0), f"non-finite or non-positive {ask}")
            mark(a < f[side].to_numpy(), f"ask below bid ({ask} < {side})")
    if "spread" in f:
        s = f["spread"].to_numpy()
        mark(~np.isfinite(s), "non-finite spread")
        mark(s < 0, "negative spread")
    return reason


def _rows_pass(f: pd.DataFrame) -> bool:
    """Every row passes every row rule (the common case, checked without building
    a reason per row)."""
    o, h, lo, c = (f[k].to_numpy() for k in PRICE_FIELDS)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(o) & np.isfinite(h) & np.isfinite(lo) & np.isfinite(c)
        ok &= (o > 0) & (h > 0) & (lo > 0) & (c > 0)
        ok &= (lo <= np.minimum(o, c)) & (h >= np.maximum(o, c)) & (lo <= h)
        ns = pd.DatetimeIndex(f["time"]).as_unit("ns").asi8
        ok &= ns % 60_000_000_000 == 0
        for side in ("open", "close"):
            ask = f"ask_{side}"
            if ask in f:
                a = f[ask].to_numpy()
                ok &= np.isfinite(a) & (a > 0) & (a >= f[side].to_numpy())
        if "spread" in f:
            s = f["spread"].to_numpy()
            ok &= np.isfinite(s) & (s >= 0)
    return bool(ok.all())


def _duplicates(ns: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(repeats the first row of its minute exactly, repeats an earlier row's minute),
    both in file order; a sort instead of hashing five float columns."""
    order = np.argsort(ns, kind="stable")
    s = ns[order]
    same = np.zeros(len(s), bool)
    same[1:] = s[1:] == s[:-1]
    starts = np.flatnonzero(~same)
    ref = np.empty(len(ns), np.int64)
    ref[order] = order[starts[np.cumsum(~same) - 1]]
    time_dup = np.zeros(len(ns), bool)
    time_dup[order] = same
    a, b = values, values[ref]
    equal = ((a == b) | (np.isnan(a) & np.isnan(b))).all(axis=1)
    return time_dup & equal, time_dup


def clean_file(parsed: ParsedFile, drop_bad_rows: bool = False) -> FileCheck:
    """Validate ``parsed.frame`` in place: sort ascending, drop identical duplicates.

    Raises DataError naming file and line on the first failing rule unless
    ``drop_bad_rows``, in which case failing rows are dropped and listed.
    """
    name = str(parsed.path)
    check = FileCheck()
    f = parsed.frame
    bad = list(parsed.bad_rows)
    reasons = _row_failures(f)
    failing = reasons.to_numpy() != ""
    bad += list(zip(f["line"].to_numpy()[failing].tolist(), reasons[failing].tolist(), strict=True))
    if bad:
        bad.sort()
        if not drop_bad_rows:
            raise DataError(
                f"{name}: {len(bad)} bad row(s): {_fmt_rows(bad)}; fix the file or import with "
                "--drop-bad-rows to skip them"
            )
        check.dropped += bad
        f = f[~failing]
    if len(f) == 0:
        raise DataError(f"{name}: no valid bars in the file")

    ns = pd.DatetimeIndex(f["time"]).as_unit("ns").asi8
    steps = np.diff(ns)
    if (steps > 0).all():  # strictly ascending: no repeats, nothing out of order
        check_clock(f["time"], name)
        parsed.frame = f.reset_index(drop=True)
        return check
    if len(steps) and (steps < 0).sum() > len(steps) / 2:
        f = f.iloc[::-1]
        ns = ns[::-1]
        check.reversed = True
    f = f.reset_index(drop=True)

    key = ["time", *PRICE_FIELDS]
    extra = [c for c in ("spread", "ask_open", "ask_close") if c in f]
    exact_dup, time_dup = _duplicates(ns, f[key[1:] + extra].to_numpy(np.float64))
    conflict = time_dup & ~exact_dup
    prev_max = np.maximum.accumulate(ns)
    backwards = np.zeros(len(ns), dtype=bool)
    backwards[1:] = (ns[1:] <= prev_max[:-1]) & ~time_dup[1:]
    problems: list[tuple[int, str]] = []
    lines = f["line"].to_numpy()
    if conflict.any():
        first_line = f.drop_duplicates("time", keep="first").set_index("time")["line"]
        for i in np.flatnonzero(conflict)[: MAX_LISTED + 1]:
            t = f["time"].iloc[i]
            problems.append(
                (
                    int(lines[i]),
                    f"conflicting duplicate of the bar at line {int(first_line[t])} "
                    f"({t:%Y-%m-%d %H:%M} UTC, different prices)",
                )
            )
    if backwards.any():
        for i in np.flatnonzero(backwards)[: MAX_LISTED + 1]:
            problems.append(
                (
                    int(lines[i]),
                    f"timestamps run backwards ({f['time'].iloc[i]:%Y-%m-%d %H:%M} UTC after "
                    f"{pd.Timestamp(prev_max[i - 1], tz='UTC'):%Y-%m-%d %H:%M} UTC)",
                )
            )
    if problems:
        problems.sort()
        n_prob = int(conflict.sum() + backwards.sum())
        if not drop_bad_rows:
            raise DataError(f"{name}: {n_prob} row(s) out of order: {_fmt_rows(problems)}")
        drop = conflict | backwards
        check.dropped += [
            (int(lines[i]), "out of order or conflicting") for i in np.flatnonzero(drop)
        ]
        f = f[~drop]
        exact_dup = exact_dup[~drop]
    check.duplicates = int(exact_dup.sum())
    f = f[~exact_dup].sort_values("time", kind="stable").reset_index(drop=True)
    check_clock(f["time"], name)
    check.dropped.sort()
    parsed.frame = f
    return check


_WEEK_GAP = pd.Timedelta(hours=24)
_MAX_WEEKEND = pd.Timedelta(days=4)


def check_clock(times: pd.Series, name: str) -> None:
    """Refuse a file whose weekly structure says its timezone is wrong (see module doc)."""
    t = pd.DatetimeIndex(times)
    if len(t) < 2:
        return
    dow = t.day_of_week.to_numpy()
    minute = (t.hour * 60 + t.minute).to_numpy()
    closed = (dow == 5) | ((dow == 6) & (minute < 19 * 60))
    if closed.sum() > 10:
        first = t[closed][0]
        raise DataError(
            f"{name}: {int(closed.sum())} bars fall in the weekend closure (Saturday to Sunday "
            f"19:00 UTC), first at {first:%Y-%m-%d %H:%M} UTC ({first:%A}); the file's clock is "
            "wrong: check --tz"
        )
    step = np.diff(t.asi8)
    cand = np.flatnonzero((step >= _WEEK_GAP.value) & (step <= _MAX_WEEKEND.value))
    # weekend pauses: those that contain a Saturday noon (holidays elsewhere do not count)
    last = t[cand]
    sat_noon = (
        last.normalize()
        + pd.to_timedelta((5 - last.day_of_week) % 7, unit="D")
        + pd.Timedelta(hours=12)
    )
    sat_noon = sat_noon.where(sat_noon > last, sat_noon + pd.Timedelta(days=7))
    gaps = cand[np.asarray(sat_noon < t[cand + 1])]
    if len(gaps) == 0:
        return
    opens, closes = t[gaps + 1], t[gaps]

    def median_week_minute(x: pd.DatetimeIndex, anchor_dow: int) -> float:
        # minutes relative to 00:00 of anchor day, wrapped into [-3.5 d, 3.5 d)
        m = ((x.day_of_week.to_numpy() - anchor_dow) * 1440 + x.hour * 60 + x.minute).astype(float)
        m = (m + 3.5 * 1440) % (7 * 1440) - 3.5 * 1440
        return float(np.median(m))

    o = median_week_minute(opens, 6)  # Sunday
    c = median_week_minute(closes, 4)  # Friday
    if not (19 * 60 <= o < 24 * 60) or not (19 * 60 <= c < 24 * 60):

        def show(m: float, anchor: pd.Timestamp) -> str:
            return f"{anchor + pd.Timedelta(minutes=m):%A %H:%M}"

        raise DataError(
            f"{name}: the week in this file opens {show(o, _SUNDAY)} and closes "
            f"{show(c, _FRIDAY)} UTC (median over {len(gaps)} weekend(s)), not near "
            "Sunday/Friday 21:00-22:00 UTC; the file's clock is wrong: check --tz"
        )


_SUNDAY = pd.Timestamp("2024-01-07")  # any Sunday
_FRIDAY = pd.Timestamp("2024-01-05")


def _tick_time(ns: int) -> str:
    return f"{pd.Timestamp(int(ns), tz='UTC'):%Y-%m-%d %H:%M:%S.%f}"[:-3]


def check_ticks(ticks: TickFile) -> None:
    """Refuse a tick file with a bad price, an ask below the bid or time running backwards,
    in one sentence naming the file, the first failing record and how many fail."""
    name = str(ticks.path)
    t, bid, ask = ticks.time, ticks.bid, ticks.ask

    def refuse(mask: np.ndarray, what) -> None:
        if mask.any():
            k = int(np.argmax(mask))
            more = int(mask.sum()) - 1
            extra = f" (and {more} more)" if more else ""
            raise DataError(f"{name}: {what(k)} at record {k + 1}{extra}; the file is damaged")

    refuse(
        ~(np.isfinite(bid) & np.isfinite(ask) & (bid > 0) & (ask > 0)),
        lambda k: f"non-finite or non-positive price (bid {bid[k]}, ask {ask[k]})",
    )
    refuse(
        ask < bid,
        lambda k: (
            f"ask below bid ({_tick_time(int(t[k]))} UTC: bid {bid[k]:.5f}, ask {ask[k]:.5f})"
        ),
    )
    back = np.zeros(len(t), bool)
    back[1:] = t[1:] < t[:-1]
    refuse(
        back,
        lambda k: (
            f"time runs backwards ({_tick_time(int(t[k]))} UTC after {_tick_time(int(t[k - 1]))})"
        ),
    )

"""Reading the store: ``load_bars`` (minute bars) and ``load_ticks`` (bid/ask ticks).

Only the year files, row groups and columns a call needs are read. Readers take no
lock; they roll back a dead import's journal first (:func:`journal.recover_if_idle`)
so they never see half a commit.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from fxdelay.common.errors import DataError
from fxdelay.data.journal import recover_if_idle
from fxdelay.data.layout import (
    IMPORT_HINT,
    normalize_symbol,
    partition_path,
    store_root,
    stored_years,
    years_text,
)
from fxdelay.data.stats import damaged

COLUMNS = ("open", "high", "low", "close", "spread", "source")
TICK_COLUMNS = ("bid", "ask", "source")


def available_years(
    symbol: str = "EURUSD",
    data_dir: str | os.PathLike[str] | None = None,
    dataset: str = "bars",
) -> list[int]:
    """UTC years the store holds ``dataset`` (bars by default) for, ascending."""
    recover_if_idle(store_root(data_dir))
    return stored_years(symbol, data_dir, dataset)


def read_partition(
    path: Path, columns: Sequence[str] | None = None, filters: list | None = None
) -> pa.Table:
    try:
        return pq.read_table(
            path,
            columns=list(columns) if columns is not None else None,
            filters=filters,
            pre_buffer=True,
        )
    except (OSError, pa.ArrowException) as exc:
        raise damaged(path, exc) from exc


def _coerce_years(years: int | Iterable[int] | None) -> list[int] | None:
    if years is None:
        return None
    if isinstance(years, int | np.integer):
        return [int(years)]
    if isinstance(years, str):
        raise DataError(f"years must be an int or a list of ints, not {years!r}")
    return sorted({int(y) for y in years})


def _ts(x: object, what: str) -> pd.Timestamp:
    try:
        t = pd.Timestamp(x)
    except (ValueError, TypeError) as exc:
        raise DataError(f"{what}={x!r} is not a date or time") from exc
    return t.tz_localize("UTC") if t.tzinfo is None else t.tz_convert("UTC")


def _select(
    what: str,
    sym: str,
    have: list[int],
    years: int | Iterable[int] | None,
    start: object,
    end: object,
    root: Path,
) -> tuple[list[int], list]:
    """The stored years to read and the row filters for ``[start, end)``."""
    t0 = _ts(start, "start") if start is not None else None
    t1 = _ts(end, "end") if end is not None else None
    if t0 is not None and t1 is not None and t1 < t0:
        raise DataError(f"end {t1} is before start {t0}")
    wanted = _coerce_years(years)
    if wanted is not None and not wanted:
        raise DataError("years is empty: give a year such as 2019 or a list of years")
    if not have:
        raise DataError(f"no {sym} {what} in store {root}/ (it is empty); {IMPORT_HINT}")
    if wanted is None:
        lo = t0.year if t0 is not None else have[0]
        hi = (t1 - pd.Timedelta(1, "ns")).year if t1 is not None else have[-1]
        wanted = [y for y in have if lo <= y <= hi]
        if not wanted:
            raise DataError(
                f"no {sym} {what} between {t0 or 'the start'} and {t1 or 'the end'} in store "
                f"{root}/ (have {years_text(have)}); {IMPORT_HINT}"
            )
    missing = [y for y in wanted if y not in have]
    if missing:
        raise DataError(
            f"no {sym} {what} for {years_text(missing)} in store {root}/ "
            f"(have {years_text(have)}); {IMPORT_HINT}"
        )
    filters = []  # row groups outside [start, end) are not read
    if t0 is not None:
        filters.append(("time", ">=", t0.as_unit("ns")))
    if t1 is not None:
        filters.append(("time", "<", t1.as_unit("ns")))
    return wanted, filters


def _read_years(
    sym: str,
    years: list[int],
    data_dir: str | os.PathLike[str] | None,
    dataset: str,
    columns: list[str],
    filters: list,
) -> pa.Table:
    """The ``time`` and ``columns`` of each year file of ``dataset``, row groups pruned
    by ``filters``, as one table (one year is returned as read, without a copy)."""
    tables = [
        read_partition(
            partition_path(sym, y, data_dir, dataset),
            columns=["time", *columns],
            filters=filters or None,
        )
        for y in years
    ]
    return pa.concat_tables(tables, promote_options="permissive") if len(tables) > 1 else tables[0]


def _frame(table: pa.Table, columns: list[str], filtered: bool) -> pd.DataFrame:
    """Arrow's own conversion (a dictionary column becomes a Categorical without
    unifying chunk by chunk in Python: 4 ms for a year instead of 25). A whole year
    file's dictionary holds only labels in use; a filtered read may leave some out."""
    df = table.select(["time", *columns]).to_pandas().set_index("time")
    if "source" in columns and filtered:
        df["source"] = df["source"].cat.remove_unused_categories()
    return df


def load_bars(
    symbol: str = "EURUSD",
    years: int | Iterable[int] | None = None,
    start: object = None,
    end: object = None,
    data_dir: str | os.PathLike[str] | None = None,
    columns: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Minute bars from the store, as a DataFrame indexed by UTC bar-open ``time``.

    ``years``: UTC calendar year(s), an int or an iterable; every one must be in the
    store, else DataError naming the missing years and those the store has.
    ``start``/``end``: optional bounds, inclusive ``start``, exclusive ``end`` (naive
    values are UTC); without ``years`` they select the stored years they overlap
    (years outside the store are simply not there; DataError only when none is).
    With neither, every stored year.

    Columns by default: ``open, high, low, close`` (float64), ``spread`` (float64,
    price units, NaN where unknown; only when some bar in the range has one) and
    ``source`` (category: the file each bar came from). ``columns`` picks a subset
    of those, in that order (``spread`` then always present); ``columns=[]`` gives
    the index alone. Sorted, unique index. A damaged year file is refused in one
    sentence naming it.
    """
    sym = normalize_symbol(symbol)
    if columns is not None:
        columns = list(columns)
        bad = [c for c in columns if c not in COLUMNS]
        if bad:
            raise DataError(f"unknown column(s) {', '.join(bad)}; choose from {', '.join(COLUMNS)}")
    have = available_years(sym, data_dir)
    wanted, filters = _select("bars", sym, have, years, start, end, store_root(data_dir))
    want_cols = [c for c in COLUMNS if columns is None or c in columns]
    table = _read_years(sym, wanted, data_dir, "bars", want_cols, filters)
    if columns is None:
        spread = table["spread"]
        has_spread = (
            table.num_rows > 0
            and spread.null_count < table.num_rows
            and bool(np.isfinite(spread.to_numpy(zero_copy_only=False)).any())
        )
        if not has_spread:
            want_cols.remove("spread")
    return _frame(table, want_cols, bool(filters))


def load_ticks(
    symbol: str = "EURUSD",
    years: int | Iterable[int] | None = None,
    start: object = None,
    end: object = None,
    data_dir: str | os.PathLike[str] | None = None,
    columns: Sequence[str] | None = None,
) -> pd.DataFrame:
    """Ticks from the store: a DataFrame indexed by UTC ``time`` (ns), ``bid``, ``ask``
    (float64) and ``source`` (category). Same selection rules as :func:`load_bars`."""
    sym = normalize_symbol(symbol)
    want_cols = list(TICK_COLUMNS if columns is None else columns)
    bad = [c for c in want_cols if c not in TICK_COLUMNS]
    if bad:
        raise DataError(
            f"unknown tick column(s) {', '.join(bad)}; choose from {', '.join(TICK_COLUMNS)}"
        )
    have = available_years(sym, data_dir, dataset="ticks")
    wanted, filters = _select("ticks", sym, have, years, start, end, store_root(data_dir))
    table = _read_years(sym, wanted, data_dir, "ticks", want_cols, filters)
    return _frame(table, want_cols, bool(filters))

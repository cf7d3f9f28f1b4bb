"""Import: read and validate files, merge them into the store's datasets, commit once.

Bars and ticks are merged per UTC year. Identical rows already present are kept once
(re-importing changes nothing, byte for byte); a different bar for a minute already
present, or ticks of another source for an hour already held, is a conflict naming
both sources. Nothing is written unless every file passes, and bars and ticks of one
import are committed together (:mod:`fxdelay.data.journal`). Each year file written
carries its summary for ``data info`` (:mod:`fxdelay.data.stats`).
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from fxdelay.common.errors import DataError
from fxdelay.data import journal
from fxdelay.data.formats import (
    DATA_SUFFIXES,
    PRICE_FIELDS,
    CsvOptions,
    ParsedFile,
    Skipped,
    TickFile,
    read_file,
)
from fxdelay.data.layout import normalize_symbol, partition_path, store_root
from fxdelay.data.read import available_years, read_partition
from fxdelay.data.stats import attach
from fxdelay.data.symbols import (
    DEFAULT_SYMBOL,
    SYMBOLS,
    SymbolSpec,
    symbol_spec,
    symbols_in_name,
)
from fxdelay.data.validate import check_ticks, clean_file

BAR_SCHEMA = pa.schema(
    [
        ("time", pa.timestamp("ns", tz="UTC")),
        ("open", pa.float64()),
        ("high", pa.float64()),
        ("low", pa.float64()),
        ("close", pa.float64()),
        ("spread", pa.float64()),
        ("source", pa.dictionary(pa.int32(), pa.string())),
    ]
)
TICK_SCHEMA = pa.schema(
    [
        ("time", pa.timestamp("ns", tz="UTC")),
        ("bid", pa.float64()),
        ("ask", pa.float64()),
        ("source", pa.dictionary(pa.int32(), pa.string())),
    ]
)
ROW_GROUP = 1 << 16  # rows per Parquet row group: reading a month touches one or two


def write_partition(table: pa.Table, path: Path, dataset: str) -> None:
    """Write one year file. lz4 and no dictionary pages for the floats: a year reads in
    a few ms and writes in tens (zstd cost ~5x on both for 30 % smaller files)."""
    pq.write_table(
        attach(table, dataset),
        path,
        compression="lz4",
        use_dictionary=["source"],
        row_group_size=ROW_GROUP,
        write_statistics=["time"],
    )


# --------------------------------------------------------------------------- reports


@dataclass
class FileReport:
    path: Path
    source: str
    format: str
    tz: str
    rows: int  # data rows read (valid bars kept, after dropping)
    duplicates: int = 0  # identical repeats inside the file, dropped
    reversed: bool = False
    dropped: list[tuple[int, str]] = field(default_factory=list)
    first: pd.Timestamp | None = None
    last: pd.Timestamp | None = None


@dataclass
class ImportReport:
    """What an import did. ``added``/``total`` are bars per UTC year; ``ticks_added`` /
    ``ticks_total`` the same for ticks."""

    symbol: str
    data_dir: Path
    files: list[FileReport] = field(default_factory=list)
    skipped: list[Skipped] = field(default_factory=list)
    added: dict[int, int] = field(default_factory=dict)
    total: dict[int, int] = field(default_factory=dict)
    already_present: int = 0  # bars that were already in the store or in an earlier file
    spread_filled: int = 0
    tick_files: list[FileReport] = field(default_factory=list)
    ticks_added: dict[int, int] = field(default_factory=dict)
    ticks_total: dict[int, int] = field(default_factory=dict)
    ticks_present: int = 0

    @property
    def bars_added(self) -> int:
        return sum(self.added.values())

    @property
    def n_ticks_added(self) -> int:
        return sum(self.ticks_added.values())

    def summary(self) -> str:
        lines = []
        for f in self.files:
            extra = []
            if f.reversed:
                extra.append("read newest-first")
            if f.duplicates:
                extra.append(f"{f.duplicates} identical duplicate(s) dropped")
            if f.dropped:
                extra.append(f"{len(f.dropped)} bad row(s) dropped")
            lines.append(
                f"  {f.path}: {f.format} ({f.tz}), {f.rows} bars"
                + (
                    f", {f.first:%Y-%m-%d %H:%M} .. {f.last:%Y-%m-%d %H:%M} UTC"
                    if f.first is not None
                    else ""
                )
                + (f"; {'; '.join(extra)}" if extra else "")
            )
            for n, r in f.dropped[:5]:
                lines.append(f"      dropped line {n}: {r}")
            if len(f.dropped) > 5:
                lines.append(f"      ... and {len(f.dropped) - 5} more")
        if self.tick_files:
            n = sum(f.rows for f in self.tick_files)
            first = min(f.first for f in self.tick_files if f.first is not None)
            last = max(f.last for f in self.tick_files if f.last is not None)
            lines.append(
                f"  {len(self.tick_files)} tick file(s) ({self.tick_files[0].format}): {n:,} ticks, "
                f"{first:%Y-%m-%d %H:%M:%S} .. {last:%Y-%m-%d %H:%M:%S} UTC"
            )
        for s in self.skipped:
            lines.append(f"  skipped {s.path}: {s.reason}")
        head = (
            f"Imported {len(self.files) + len(self.tick_files)} file(s) into {self.data_dir}/ "
            f"({self.symbol}): {self.bars_added} new bar(s), {self.already_present} already present"
            + (
                f"; {self.n_ticks_added:,} new tick(s), {self.ticks_present:,} already present."
                if self.tick_files
                else "."
            )
        )
        tail = [f"  {y}: {self.total[y]:,} bars ({self.added.get(y, 0):+,})" for y in self.total]
        tail += [
            f"  {y}: {self.ticks_total[y]:,} ticks ({self.ticks_added.get(y, 0):+,})"
            for y in self.ticks_total
        ]
        return "\n".join([head, *lines, "Store now holds:" if tail else "Store unchanged.", *tail])


# --------------------------------------------------------------------------- inputs


def expand_paths(paths: Iterable[str | os.PathLike[str]]) -> tuple[list[Path], list[Skipped]]:
    """Files given, and data files (see :data:`DATA_SUFFIXES`) under folders, recursively."""
    files: list[Path] = []
    skipped: list[Skipped] = []
    for p in map(Path, paths):
        if p.is_dir():
            for q in sorted(p.rglob("*")):
                if not q.is_file() or q.name.startswith("."):
                    continue
                if q.name.lower().endswith(DATA_SUFFIXES):
                    files.append(q)
                else:
                    skipped.append(Skipped(q, "not a data file (by extension)"))
        elif p.is_file():
            files.append(p)
        else:
            raise DataError(f"{p}: no such file or folder")
    seen: set[Path] = set()
    unique = []
    for f in files:
        r = f.resolve()
        if r not in seen:
            seen.add(r)
            unique.append(f)
    return unique, skipped


def _progress(iterable, total: int, desc: str, enabled: bool):
    if not enabled:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, total=total, desc=desc, unit="file", leave=False)


class _Sources:
    """Labels of the sources taking part in one merge; rows carry an int32 code."""

    def __init__(self) -> None:
        self.labels: list[str] = []  # stored ``source`` value
        self.where: list[str] = []  # how an error message names it

    def add(self, label: str, where: str) -> int:
        self.labels.append(label)
        self.where.append(where)
        return len(self.labels) - 1


def _dictionary(codes: np.ndarray, labels: list[str]) -> pa.DictionaryArray:
    used, remap = np.unique(codes, return_inverse=True)
    return pa.DictionaryArray.from_arrays(
        pa.array(remap.astype(np.int32)), pa.array([labels[i] for i in used], pa.string())
    )


def _time_array(ns: np.ndarray) -> pa.Array:
    return pa.array(np.ascontiguousarray(ns, dtype=np.int64), pa.int64()).view(
        BAR_SCHEMA.field("time").type
    )


# --------------------------------------------------------------------------- bars


def _bars_table(df: pd.DataFrame, sources: _Sources) -> pa.Table:
    return pa.table(
        {
            "time": _time_array(df["time"].to_numpy(np.int64)),
            **{k: pa.array(df[k].to_numpy(np.float64)) for k in (*PRICE_FIELDS, "spread")},
            "source": _dictionary(df["src"].to_numpy(np.int32), sources.labels),
        },
        schema=BAR_SCHEMA,
    )


def _old_bars(path: Path, sources: _Sources) -> pd.DataFrame:
    t = read_partition(path)
    src = t["source"].combine_chunks()
    if isinstance(src.type, pa.DictionaryType):
        labels = src.dictionary.to_pylist()
        idx = src.indices.to_numpy(zero_copy_only=False)
    else:  # plain strings
        labels, idx = np.unique(src.to_numpy(zero_copy_only=False).astype(str), return_inverse=True)
        labels = list(labels)
    codes = np.array([sources.add(lab, f"the store ({lab})") for lab in labels], dtype=np.int32)
    return pd.DataFrame(
        {
            "time": t["time"].cast(pa.int64()).to_numpy(),
            "open": t["open"].to_numpy(),
            "high": t["high"].to_numpy(),
            "low": t["low"].to_numpy(),
            "close": t["close"].to_numpy(),
            "spread": t["spread"].to_numpy(zero_copy_only=False).astype(np.float64),
            "line": np.full(t.num_rows, -1, np.int64),
            "src": codes[idx] if len(codes) else np.zeros(t.num_rows, np.int32),
        }
    )


def _conflict_error(sym: str, both: pd.DataFrame, i: int, j: int, sources: _Sources) -> DataError:
    a, b = both.iloc[i], both.iloc[j]

    def where(r: pd.Series) -> str:
        w = sources.where[int(r["src"])]
        return w if r["line"] < 0 else f"{w} line {int(r['line'])}"

    def px(r: pd.Series) -> str:
        return "/".join(f"{r[k]:.5f}" for k in PRICE_FIELDS)

    t = pd.Timestamp(int(a["time"]), tz="UTC")
    return DataError(
        f"conflicting {sym} bars for {t:%Y-%m-%d %H:%M} UTC: {where(a)} has o/h/l/c "
        f"{px(a)} but {where(b)} has {px(b)}; remove one of the sources"
    )


def _canonical(parsed: ParsedFile, code: int) -> pd.DataFrame:
    f = parsed.frame
    out = {"time": pd.DatetimeIndex(f["time"]).as_unit("ns").asi8}
    for k in PRICE_FIELDS:
        out[k] = f[k].to_numpy(np.float64)
    if "spread" in f:
        out["spread"] = f["spread"].to_numpy(np.float64)
    elif "ask_close" in f:
        out["spread"] = (f["ask_close"] - f["close"]).to_numpy(np.float64)
    else:
        out["spread"] = np.full(len(f), np.nan)
    out["line"] = f["line"].to_numpy(np.int64)
    out["src"] = np.full(len(f), code, np.int32)
    return pd.DataFrame(out, copy=False)


def _merge(
    sym: str, old: pd.DataFrame | None, new: pd.DataFrame, sources: _Sources
) -> tuple[pd.DataFrame, int, int]:
    """Union of store rows and new rows; (merged, bars already present, spreads filled)."""
    both = new if old is None else pd.concat([old, new], ignore_index=True)
    t = both["time"].to_numpy()
    if len(t) > 1 and not (t[1:] > t[:-1]).all():  # store rows first per minute
        both = both.iloc[np.argsort(t, kind="stable")].reset_index(drop=True)
        t = both["time"].to_numpy()
    dup = np.zeros(len(t), bool)
    dup[1:] = t[1:] == t[:-1]
    n_dup = int(dup.sum())
    n_fill = 0
    if n_dup:
        first_idx = np.flatnonzero(~dup)
        ref = first_idx[np.cumsum(~dup) - 1]  # each row's first row of the same minute
        px = both[list(PRICE_FIELDS)].to_numpy()
        differs = dup & (px != px[ref]).any(axis=1)
        if differs.any():
            i = int(np.flatnonzero(differs)[0])
            raise _conflict_error(sym, both, int(ref[i]), i, sources)
        spread = both["spread"].to_numpy()
        # a bar without a spread takes one from an identical bar that has it
        cand = dup & np.isfinite(spread) & ~np.isfinite(spread[ref])
        if cand.any():
            fill = pd.Series(spread[cand]).groupby(ref[cand]).first()
            spread = spread.copy()
            spread[fill.index.to_numpy()] = fill.to_numpy()
            n_fill = len(fill)
            both["spread"] = spread
        both = both[~dup]
    return both.reset_index(drop=True), n_dup, n_fill


# --------------------------------------------------------------------------- ticks


def _tick_label_time(ns: int) -> str:
    return f"{pd.Timestamp(int(ns), tz='UTC'):%Y-%m-%d %H:%M} UTC"


def _merge_ticks(
    sym: str, old: pa.Table | None, new: list[TickFile]
) -> tuple[pa.Table | None, int, int]:
    """Union of stored ticks and new tick files; (merged or None if unchanged, added,
    already present). A file whose source the store holds must repeat it exactly;
    another source's ticks inside an hour already held are a conflict."""
    labels: list[str] = []
    parts_t, parts_b, parts_a, parts_c = [], [], [], []
    held: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    old_t = np.empty(0, np.int64)
    old_c = np.empty(0, np.int32)
    if old is not None and old.num_rows:
        src = old["source"].combine_chunks()
        old_labels = src.dictionary.to_pylist()
        old_c = src.indices.to_numpy(zero_copy_only=False).astype(np.int32)
        old_t = old["time"].cast(pa.int64()).to_numpy()
        ob, oa = old["bid"].to_numpy(), old["ask"].to_numpy()
        labels += old_labels
        parts_t.append(old_t)
        parts_b.append(ob)
        parts_a.append(oa)
        parts_c.append(old_c)
        order = np.argsort(old_c, kind="stable")
        bounds = np.searchsorted(old_c[order], np.arange(len(old_labels) + 1))
        for i, lab in enumerate(old_labels):
            rows = order[bounds[i] : bounds[i + 1]]
            held[lab] = (old_t[rows], ob[rows], oa[rows])
    added = present = 0
    for f in new:
        if f.source in held:
            t, b, a = held[f.source]
            if (
                len(t) == f.rows
                and (t == f.time).all()
                and (b == f.bid).all()
                and (a == f.ask).all()
            ):
                present += f.rows
                continue
            raise DataError(
                f"{f.path}: the store already holds different ticks from {f.source}; "
                "remove one of the two versions"
            )
        lo, hi = np.searchsorted(old_t, f.span[0]), np.searchsorted(old_t, f.span[1])
        if hi > lo:
            other = labels[int(old_c[lo])]
            raise DataError(
                f"{f.path}: the store already holds ticks for {_tick_label_time(f.span[0])} "
                f"from {other}; remove one of the sources"
            )
        code = len(labels)
        labels.append(f.source)
        held[f.source] = (f.time, f.bid, f.ask)
        parts_t.append(f.time)
        parts_b.append(f.bid)
        parts_a.append(f.ask)
        parts_c.append(np.full(f.rows, code, np.int32))
        added += f.rows
        # later files of this import are checked against this one's hour too
        old_t = np.concatenate([old_t, f.time])
        old_c = np.concatenate([old_c, parts_c[-1]])
        o = np.argsort(old_t, kind="stable")
        old_t, old_c = old_t[o], old_c[o]
    if not added:
        return None, 0, present
    t = np.concatenate(parts_t)
    order = np.argsort(t, kind="stable")
    table = pa.table(
        {
            "time": _time_array(t[order]),
            "bid": pa.array(np.concatenate(parts_b)[order]),
            "ask": pa.array(np.concatenate(parts_a)[order]),
            "source": _dictionary(np.concatenate(parts_c)[order], labels),
        },
        schema=TICK_SCHEMA,
    )
    return table, added, present


# --------------------------------------------------------------------------- import


def _none_readable(skipped: list[Skipped]) -> DataError:
    first = skipped[0]
    more = f", and {len(skipped) - 1} more" if len(skipped) > 1 else ""
    return DataError(
        f"none of the {len(skipped)} file(s) given holds data to import ({first.path}: "
        f"{first.reason}{more}); give bar or tick files, or --format for a headered CSV"
    )


@dataclass
class _Group:
    """One symbol's share of an import: its files' bars and ticks, read and checked."""

    report: ImportReport
    sources: _Sources = field(default_factory=_Sources)
    frames: list[pd.DataFrame] = field(default_factory=list)
    ticks: list[TickFile] = field(default_factory=list)


def _named(path: Path, parsed: ParsedFile | TickFile) -> str | None:
    """The pair a file's names say (the file's, a zip's member's, a Dukascopy folder's),
    or None; a file whose names say two pairs is refused, since it cannot be told
    which of them its bars are."""
    said = {p for n in (path.name, parsed.source) for p in symbols_in_name(n)}
    if isinstance(parsed, TickFile):
        said.add(normalize_symbol(parsed.symbol))
    if len(said) > 1:
        a, b = sorted(said)
        raise DataError(
            f"{path}: its names say both {a} and {b} ({parsed.source}); a file holds one "
            "pair, so rename it or split it"
        )
    return next(iter(said), None)


def _pair(symbol: str, path: Path | None = None) -> SymbolSpec:
    """The symbol table's entry for an import's pair; for a pair a file's name says
    (``path``), an unknown one is a DataError naming the file."""
    if path is None or symbol in SYMBOLS:
        return symbol_spec(symbol)
    raise DataError(
        f"{path}: its name says {symbol}, a pair the symbol table does not know (it knows "
        f"{', '.join(SYMBOLS)}); register it in fxdelay/data/symbols.py or pass --symbol"
    )


def _check_range(path: Path, spec: SymbolSpec, low: float, high: float) -> None:
    """Refuse a file whose prices leave its pair's plausible range: USD-JPY bars (about
    110) forced into EUR-USD (about 1.1) are the wrong pair, not data."""
    if spec.outside(low, high):
        raise DataError(
            f"{path}: its prices run from {low:.6g} to {high:.6g}, outside {spec.name}'s "
            f"plausible range {spec.range_text()} (the symbol table), so it is not "
            f"{spec.name}; import it as the pair its prices belong to (--symbol)"
        )


def import_files(
    paths: Iterable[str | os.PathLike[str]],
    symbol: str = DEFAULT_SYMBOL,
    data_dir: str | os.PathLike[str] | None = None,
    drop_bad_rows: bool = False,
    format: str = "auto",
    csv_options: CsvOptions | None = None,
    progress: bool = False,
) -> ImportReport:
    """Validate files and merge their bars and ticks into the store, all or nothing.

    ``paths``: files or folders (searched recursively for the registry's suffixes,
    :data:`fxdelay.data.formats.DATA_SUFFIXES`). ``format``: ``auto`` (Dukascopy
    ``.bi5`` by extension; HistData ASCII/MT, EMM by content) or a name of
    :data:`fxdelay.data.formats.REGISTRY`; ``csv_options`` give the clock and column
    mapping of headered CSVs (and override the clock of the fixed formats).
    Every file goes into ``symbol`` (a pair of :mod:`fxdelay.data.symbols`); a file
    whose name says another pair is refused, as is one whose prices leave the pair's
    plausible range. :func:`import_by_name` takes each file's pair from its name.
    Identical bars already present are skipped; a different bar for a minute already
    present (in the store or an earlier file) raises DataError naming both sources.
    With ``drop_bad_rows`` failing bar rows are dropped and listed in the report
    instead of refusing the file (a bad tick always refuses its file). Nothing is
    written unless every file passes; a year whose file would not change is not
    rewritten. Files given of which none holds data is an error, as is no file.
    """
    sym = _pair(normalize_symbol(symbol)).name

    def pair_of(path: Path, named: str | None) -> str:
        if named is not None and named != sym:
            raise DataError(
                f"{path}: the file says {named} but the import is for {sym}; "
                f"pass --symbol {named} (or rename the file)"
            )
        return sym

    reports = _import(paths, pair_of, data_dir, drop_bad_rows, format, csv_options, progress)
    return reports.get(sym) or ImportReport(symbol=sym, data_dir=store_root(data_dir))


def import_by_name(
    paths: Iterable[str | os.PathLike[str]],
    data_dir: str | os.PathLike[str] | None = None,
    drop_bad_rows: bool = False,
    format: str = "auto",
    csv_options: CsvOptions | None = None,
    progress: bool = False,
    default: str = DEFAULT_SYMBOL,
) -> list[ImportReport]:
    """:func:`import_files` with each file's pair taken from its name
    (``HISTDATA_COM_ASCII_USDJPY_M12019.zip`` and ``DAT_ASCII_GBPUSD_M1_2017.csv`` say
    theirs; a file whose name says none goes into ``default``), every symbol merged and
    committed together, all or nothing. One report per symbol, in the table's order."""
    base = _pair(normalize_symbol(default)).name

    def pair_of(path: Path, named: str | None) -> str:
        return base if named is None else _pair(named, path).name

    reports = _import(paths, pair_of, data_dir, drop_bad_rows, format, csv_options, progress)
    order = {s: i for i, s in enumerate(SYMBOLS)}
    return [reports[s] for s in sorted(reports, key=lambda s: order.get(s, len(order)))]


def _import(
    paths: Iterable[str | os.PathLike[str]],
    pair_of: Callable[[Path, str | None], str],
    data_dir: str | os.PathLike[str] | None,
    drop_bad_rows: bool,
    format: str,
    csv_options: CsvOptions | None,
    progress: bool,
) -> dict[str, ImportReport]:
    """Read and check every file, put each in the symbol ``pair_of(path, named)`` says,
    then stage every symbol's year files and commit them in one journal entry."""
    root = store_root(data_dir)
    files, skipped = expand_paths(paths)
    groups: dict[str, _Group] = {}

    def group(sym: str) -> _Group:
        if sym not in groups:
            groups[sym] = _Group(ImportReport(symbol=sym, data_dir=root))
        return groups[sym]

    for path in _progress(files, len(files), "reading", progress):
        try:
            parsed = read_file(path, format, csv_options)
        except (OSError, UnicodeError) as exc:
            raise DataError(f"{path}: cannot read ({exc})") from exc
        if isinstance(parsed, Skipped):
            skipped.append(parsed)
            continue
        sym = pair_of(path, _named(path, parsed))
        spec, g = _pair(sym, path), group(sym)
        if isinstance(parsed, TickFile):
            check_ticks(parsed)
            _check_range(path, spec, float(parsed.bid.min()), float(parsed.ask.max()))
            g.ticks.append(parsed)
            g.report.tick_files.append(
                FileReport(
                    path=path,
                    source=parsed.source,
                    format=parsed.format,
                    tz="UTC",
                    rows=parsed.rows,
                    first=pd.Timestamp(int(parsed.time[0]), tz="UTC"),
                    last=pd.Timestamp(int(parsed.time[-1]), tz="UTC"),
                )
            )
            continue
        check = clean_file(parsed, drop_bad_rows=drop_bad_rows)
        f = _canonical(parsed, g.sources.add(parsed.source, str(path)))
        if len(f):
            _check_range(path, spec, float(f["low"].min()), float(f["high"].max()))
        g.frames.append(f)
        g.report.files.append(
            FileReport(
                path=path,
                source=parsed.source,
                format=parsed.format,
                tz=parsed.tz,
                rows=len(f),
                duplicates=check.duplicates,
                reversed=check.reversed,
                dropped=check.dropped,
                first=pd.Timestamp(int(f["time"].iloc[0]), tz="UTC"),
                last=pd.Timestamp(int(f["time"].iloc[-1]), tz="UTC"),
            )
        )
    if not groups:
        if not skipped:
            raise DataError("nothing to import: no data files given")
        raise _none_readable(skipped)
    first = next(iter(groups.values())).report
    first.skipped = skipped  # the files no pair took are listed once

    with journal.locked(root):
        journal.recover(root)
        staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=root))
        try:
            staged: dict[Path, Path] = {}
            for sym, g in groups.items():
                folder = staging / sym
                folder.mkdir()
                if g.frames:
                    _stage_bars(
                        sym, g.frames, g.sources, data_dir, folder, g.report, staged, progress
                    )
                if g.ticks:
                    _stage_ticks(sym, g.ticks, data_dir, folder, g.report, staged)
            if staged:
                journal.commit(root, staged)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    for sym, g in groups.items():
        report = g.report
        for dataset, total in (("bars", report.total), ("ticks", report.ticks_total)):
            if dataset == "ticks" and not g.ticks:
                continue
            for y in available_years(sym, data_dir, dataset):
                total.setdefault(y, _count(partition_path(sym, y, data_dir, dataset)))
        report.total = dict(sorted(report.total.items()))
        report.ticks_total = dict(sorted(report.ticks_total.items()))
    return {sym: g.report for sym, g in groups.items()}


def _years_of(ns: np.ndarray) -> np.ndarray:
    return ns.view("datetime64[ns]").astype("datetime64[Y]").astype(np.int64) + 1970


def _stage_bars(sym, frames, sources, data_dir, staging, report, staged, progress) -> None:
    new = frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)
    year_of = _years_of(new["time"].to_numpy())
    years = sorted(np.unique(year_of).tolist())
    for year in _progress(years, len(years), "merging", progress):
        part = new[year_of == year] if len(years) > 1 else new
        final = partition_path(sym, year, data_dir)
        old = _old_bars(final, sources) if final.exists() else None
        merged, n_dup, n_fill = _merge(sym, old, part, sources)
        report.already_present += n_dup
        report.spread_filled += n_fill
        n_old = 0 if old is None else len(old)
        report.added[year] = len(merged) - n_old
        report.total[year] = len(merged)
        if len(merged) == n_old and n_fill == 0:
            continue  # nothing new: leave the file untouched
        tmp = staging / f"bars-{year}.parquet"
        write_partition(_bars_table(merged, sources), tmp, "bars")
        staged[tmp] = final


def _stage_ticks(sym, ticks, data_dir, staging, report, staged) -> None:
    by_year: dict[int, list[TickFile]] = {}
    for f in ticks:
        by_year.setdefault(int(_years_of(np.array([f.span[0]]))[0]), []).append(f)
    for year, files in sorted(by_year.items()):
        final = partition_path(sym, year, data_dir, "ticks")
        old = read_partition(final) if final.exists() else None
        merged, added, present = _merge_ticks(sym, old, sorted(files, key=lambda f: f.span[0]))
        report.ticks_added[year] = added
        report.ticks_present += present
        report.ticks_total[year] = (0 if old is None else old.num_rows) + added
        if merged is None:
            continue
        tmp = staging / f"ticks-{year}.parquet"
        write_partition(merged, tmp, "ticks")
        staged[tmp] = final


def _count(path: Path) -> int:
    try:
        return pq.ParquetFile(path).metadata.num_rows
    except (OSError, pa.ArrowException) as exc:
        from fxdelay.data.stats import damaged

        raise damaged(path, exc) from exc

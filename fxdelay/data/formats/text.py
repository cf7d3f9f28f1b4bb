"""Readers of minute-bar text files: HistData ASCII / MetaTrader, EMM prepared, headered CSV.

Every reader turns one file into a :class:`ParsedFile`: a DataFrame with a UTC
``time`` (bar open), bid ``open/high/low/close`` (float64), optional ``spread``
(price units) and ask columns, and the physical ``line`` each row came from, so
validation errors can name file and line. Parsing is vectorised: pyarrow's CSV
reader reads every field as a string, pyarrow compute parses numbers (correctly
rounded, so ``1.138`` and ``1.138000`` give the same float64) and timestamps.
"""

from __future__ import annotations

import csv
import io
import re
import zipfile
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv

from fxdelay.common.errors import DataError

TEXT_FORMATS = ("auto", "histdata-ascii", "histdata-mt", "emm", "csv")
PRICE_FIELDS = ("open", "high", "low", "close")
ASK_FIELDS = ("ask_open", "ask_high", "ask_low", "ask_close")
MAPPABLE = ("time", "date", *PRICE_FIELDS, *ASK_FIELDS, "spread")

# HistData's clock: EST without daylight saving.
HISTDATA_TZ = "UTC-05:00"

_NUMBER_RE = r"^[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?$|^(?i:[+-]?(nan|inf|infinity))$"

# Tried in order on headered CSVs without --time-format; a format is taken when it
# parses every row and no other candidate does too.
TIME_FORMATS = (
    "%Y-%m-%d %H:%M:%S",
    "%Y-%m-%d %H:%M",
    "%Y-%m-%dT%H:%M:%S",
    "%Y-%m-%dT%H:%M:%SZ",
    "%Y.%m.%d %H:%M:%S",
    "%Y.%m.%d %H:%M",
    "%Y/%m/%d %H:%M:%S",
    "%Y/%m/%d %H:%M",
    "%m/%d/%Y %H:%M:%S",
    "%m/%d/%Y %H:%M",
    "%d/%m/%Y %H:%M:%S",
    "%d/%m/%Y %H:%M",
    "%d.%m.%Y %H:%M:%S",
    "%d.%m.%Y %H:%M",
    "%Y%m%d %H%M%S",
    "%Y%m%d %H:%M:%S",
)


@dataclass(frozen=True)
class _Fixed:
    """A headerless or fixed-header format with a known clock."""

    sep: str
    names: tuple[str, ...]
    header: int  # header lines to skip
    time_cols: tuple[str, ...]
    time_format: str
    tz: str


_FIXED = {
    "histdata-ascii": _Fixed(
        ";",
        ("dt", "open", "high", "low", "close", "volume"),
        0,
        ("dt",),
        "%Y%m%d %H%M%S",
        HISTDATA_TZ,
    ),
    "histdata-mt": _Fixed(
        ",",
        ("d", "t", "open", "high", "low", "close", "volume"),
        0,
        ("d", "t"),
        "%Y.%m.%d %H:%M",
        HISTDATA_TZ,
    ),
    "emm": _Fixed(
        ";",
        ("datetime", "open", "high", "low", "close", "volume"),
        1,
        ("datetime",),
        "%Y-%m-%d %H:%M:%S",
        "UTC",
    ),
}


@dataclass
class CsvOptions:
    """How to read a headered CSV (``--format csv``).

    ``columns`` maps canonical fields (``time``, ``date``, ``open`` ... ``close``,
    ``ask_open`` ... ``ask_close``, ``spread``) to header names; fields not given are
    looked up case-insensitively by their own name (``datetime``/``timestamp`` for
    ``time``). When both ``date`` and ``time`` are mapped they are joined with a space
    before parsing. ``spread_scale`` multiplies the spread column into price units
    (``0.00001`` for MetaTrader points on EUR-USD).
    """

    tz: str | None = None
    columns: dict[str, str] = field(default_factory=dict)
    sep: str | None = None
    time_format: str | None = None
    spread_scale: float = 1.0


@dataclass
class ParsedFile:
    source: str  # label stored in the ``source`` column (file name, ``zip:member``)
    path: Path
    format: str
    tz: str
    frame: pd.DataFrame  # time, open, high, low, close, [spread], [ask_*], line
    rows_read: int = 0
    blank_lines: int = 0
    bad_rows: list[tuple[int, str]] = field(default_factory=list)  # (line, reason), unparseable


@dataclass
class Skipped:
    path: Path
    reason: str


# --------------------------------------------------------------------------- timezones

_OFFSET_RE = re.compile(r"^(?:UTC|GMT)?\s*([+-])(\d{1,2})(?::?(\d{2}))?$", re.IGNORECASE)


def parse_tz(tz: str) -> timedelta | str:
    """``UTC``, ``UTC-05:00``, ``+02:00``, ``-5``, ``EST`` (fixed -5) or an IANA zone name.

    Returns a fixed offset (local = UTC + offset) or the IANA name.
    """
    text = tz.strip()
    if text.upper() in ("UTC", "GMT", "Z", "+00:00", "UTC+00:00"):
        return timedelta(0)
    if text.upper() == "EST":
        return timedelta(hours=-5)
    m = _OFFSET_RE.match(text)
    if m:
        sign = -1 if m.group(1) == "-" else 1
        hours, minutes = int(m.group(2)), int(m.group(3) or 0)
        if hours > 14 or minutes >= 60:
            raise DataError(f"timezone offset {tz!r} is out of range")
        return sign * timedelta(hours=hours, minutes=minutes)
    try:
        pd.Timestamp("2020-01-01").tz_localize(text)
    except Exception as exc:
        raise DataError(
            f"unknown timezone {tz!r}: give UTC, a fixed offset like UTC-05:00 or +02:00, "
            "or an IANA name like Europe/Berlin"
        ) from exc
    return text


def _to_utc(local: pa.Array, tz: str, label: str) -> np.ndarray:
    """Naive local timestamps (s) -> int64 ns since epoch UTC; nulls become NaT."""
    zone = parse_tz(tz)
    nat = np.iinfo(np.int64).min
    ints = pc.cast(pc.cast(local, pa.timestamp("ns")), pa.int64())
    ns = pc.fill_null(ints, nat).to_numpy(zero_copy_only=False).astype(np.int64)
    if isinstance(zone, timedelta):
        off = int(zone.total_seconds()) * 1_000_000_000
        return np.where(ns == nat, nat, ns - off)
    idx = pd.DatetimeIndex(ns.view("datetime64[ns]"))
    try:
        loc = idx.tz_localize(zone, ambiguous="raise", nonexistent="raise")
    except Exception as exc:
        raise DataError(
            f"{label}: local times are ambiguous or nonexistent in {zone} ({exc}); "
            "import with a fixed offset (--tz UTC+hh:mm) instead"
        ) from exc
    return loc.tz_convert("UTC").as_unit("ns").asi8


# --------------------------------------------------------------------------- opening files


def _open_bytes(path: Path) -> tuple[str, bytes]:
    """(source label, CSV bytes). A HistData zip yields its single CSV member."""
    name = path.name
    if name.lower().endswith(".zip"):
        try:
            with zipfile.ZipFile(path) as zf:
                members = [m for m in zf.namelist() if m.lower().endswith(".csv")]
                if len(members) != 1:
                    raise DataError(
                        f"{path}: expected exactly one .csv inside the zip, found {len(members)}"
                    )
                return f"{name}:{members[0]}", zf.read(members[0])
        except zipfile.BadZipFile as exc:
            raise DataError(f"{path}: not a valid zip file ({exc})") from exc
    data = path.read_bytes()
    if name.lower().endswith(".gz"):
        import gzip

        try:
            data = gzip.decompress(data)
        except OSError as exc:
            raise DataError(f"{path}: not a valid gzip file ({exc})") from exc
    return name, data


def _first_line(data: bytes) -> str:
    head = data[:4096].decode("utf-8-sig", errors="replace")
    for line in head.splitlines():
        if line.strip():
            return line.strip()
    return ""


_ASCII_RE = re.compile(r"^\d{8} \d{6};")
_MT_RE = re.compile(r"^\d{4}\.\d{2}\.\d{2},\d{2}:\d{2},")
_EMM_HEADER = "datetime;open;high;low;close;volume"


def is_gap_report(data: bytes) -> bool:
    head = data[:512].decode("latin-1")
    return "HistData.com" in head and "Status Report" in head


def detect_format(first_line: str) -> str | None:
    if _ASCII_RE.match(first_line):
        return "histdata-ascii"
    if _MT_RE.match(first_line):
        return "histdata-mt"
    if first_line.lower().replace(" ", "") == _EMM_HEADER:
        return "emm"
    return None


# --------------------------------------------------------------------------- reading


def _read_fixed_fast(
    label: str, path: Path, fmt: str, tz: str, spec: _Fixed, data: bytes
) -> ParsedFile | None:
    """The common case at pyarrow's speed: a fixed-format file in which every row parses.

    Prices are read as float64 directly (pyarrow rounds correctly, as the string path
    does) and times parsed in one call. Returns None at the first sign of anything
    unusual (a blank line, a malformed row, an unparseable field), and the careful
    string path then reads the file again to name every bad line.
    """
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    body = data.lstrip(b"\r\n")
    if len(body) != len(data) or b"\n\n" in data or b"\n\r\n" in data:
        return None
    names = list(spec.names)
    try:
        table = pacsv.read_csv(
            pa.BufferReader(data),
            read_options=pacsv.ReadOptions(
                column_names=names, skip_rows=spec.header, use_threads=True, block_size=1 << 22
            ),
            parse_options=pacsv.ParseOptions(delimiter=spec.sep),
            convert_options=pacsv.ConvertOptions(
                column_types={
                    **{n: pa.string() for n in spec.time_cols},
                    **{k: pa.float64() for k in PRICE_FIELDS},
                },
                include_columns=[*spec.time_cols, *PRICE_FIELDS],
                strings_can_be_null=False,
            ),
        )
    except pa.ArrowInvalid:
        return None
    if any(table[k].null_count for k in PRICE_FIELDS):
        return None
    if len(spec.time_cols) == 2:
        tstr = pc.binary_join_element_wise(table[spec.time_cols[0]], table[spec.time_cols[1]], " ")
    else:
        tstr = table[spec.time_cols[0]]
    local = pc.strptime(tstr, format=spec.time_format, unit="s", error_is_null=True)
    if local.null_count:
        return None
    time_ns = _to_utc(local.combine_chunks(), tz, f"{path}")
    n = table.num_rows
    frame = pd.DataFrame(
        {
            "time": pd.DatetimeIndex(time_ns.view("datetime64[ns]")).tz_localize("UTC"),
            **{k: table[k].to_numpy() for k in PRICE_FIELDS},
            "line": np.arange(spec.header + 1, spec.header + 1 + n, dtype=np.int64),
        },
        copy=False,
    )
    return ParsedFile(source=label, path=path, format=fmt, tz=tz, frame=frame, rows_read=n)


def _read_strings(
    data: bytes, sep: str, names: list[str], header_lines: int
) -> tuple[pa.Table, np.ndarray, list[tuple[int, str]], int]:
    """All fields as strings. Returns (table, physical line of each row, bad rows, blanks)."""
    bad: list[tuple[int, str]] = []

    def handler(row: pacsv.InvalidRow) -> str:
        text = (row.text or "").strip()
        if text:
            bad.append(
                (
                    int(row.number) if row.number is not None else -1,
                    f"expected {row.expected_columns} fields, found {row.actual_columns}: {text[:80]!r}",
                )
            )
        return "skip"

    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        table = pacsv.read_csv(
            pa.BufferReader(data),
            read_options=pacsv.ReadOptions(
                column_names=names, skip_rows=header_lines, use_threads=False, block_size=1 << 24
            ),
            parse_options=pacsv.ParseOptions(
                delimiter=sep, invalid_row_handler=handler, ignore_empty_lines=False
            ),
            convert_options=pacsv.ConvertOptions(
                column_types={n: pa.string() for n in names},
                strings_can_be_null=False,
                quoted_strings_can_be_null=False,
            ),
        )
    except pa.ArrowInvalid as exc:
        raise DataError(f"cannot read as CSV ({exc})") from exc
    total = table.num_rows + len(bad)
    all_lines = np.arange(header_lines + 1, header_lines + 1 + total, dtype=np.int64)
    bad_lines = np.array([n for n, _ in bad], dtype=np.int64)
    lines = np.setdiff1d(all_lines, bad_lines, assume_unique=True)
    if len(lines) != table.num_rows:  # should not happen; keep row order as a fallback
        lines = np.arange(1, table.num_rows + 1, dtype=np.int64)
    # blank lines come through as rows of empty strings: drop them silently
    blank = None
    for n in names:
        empty = pc.equal(pc.utf8_length(pc.utf8_trim_whitespace(table[n])), 0)
        blank = empty if blank is None else pc.and_(blank, empty)
    n_blank = 0
    if blank is not None:
        blank_np = blank.to_numpy(zero_copy_only=False)
        n_blank = int(blank_np.sum())
        if n_blank:
            table = table.filter(pa.array(~blank_np))
            lines = lines[~blank_np]
    return table, lines, bad, n_blank


def _parse_numbers(col: pa.ChunkedArray) -> tuple[np.ndarray, np.ndarray]:
    """(float64 values, ok mask)."""
    try:  # fast path: every field is a plain number
        vals = pc.cast(col, pa.float64())
        return vals.to_numpy(zero_copy_only=False).astype(np.float64), np.ones(len(col), bool)
    except pa.ArrowInvalid:
        pass
    s = pc.utf8_trim_whitespace(col)
    ok = pc.fill_null(pc.match_substring_regex(s, _NUMBER_RE), False)
    vals = pc.cast(pc.if_else(ok, s, pa.scalar(None, pa.string())), pa.float64())
    return vals.to_numpy(zero_copy_only=False).astype(np.float64), ok.to_numpy(zero_copy_only=False)


def _parse_times(col: pa.ChunkedArray, fmt: str) -> pa.Array:
    s = pc.utf8_trim_whitespace(col)
    return pc.strptime(s, format=fmt, unit="s", error_is_null=True).combine_chunks()


def _guess_time_format(col: pa.ChunkedArray, label: str) -> str:
    s = pc.utf8_trim_whitespace(col)
    good = [
        f
        for f in TIME_FORMATS
        if pc.strptime(s, format=f, unit="s", error_is_null=True).null_count == 0
    ]
    if len(good) == 1:
        return good[0]
    sample = s[0].as_py() if len(s) else ""
    if not good:
        # take the format most rows agree with; the others are reported as unparseable
        counts = [
            (len(s) - pc.strptime(s, format=f, unit="s", error_is_null=True).null_count, f)
            for f in TIME_FORMATS
        ]
        best_n, best = max(counts)
        if best_n >= 0.5 * len(s) and best_n > 0:
            return best
        raise DataError(
            f"{label}: cannot recognise the timestamp format (first value {sample!r}); "
            "pass --time-format, e.g. --time-format '%Y-%m-%d %H:%M:%S'"
        )
    raise DataError(
        f"{label}: timestamps like {sample!r} fit several formats ({', '.join(good)}); "
        "pass --time-format to choose"
    )


def _sniff_sep(header: str) -> str:
    counts = {sep: header.count(sep) for sep in ("\t", ";", ",", "|")}
    sep, n = max(counts.items(), key=lambda kv: kv[1])
    if n == 0:
        raise DataError("cannot find the column separator in the header line; pass --sep")
    return sep


def _build(
    label: str,
    path: Path,
    fmt: str,
    tz: str,
    table: pa.Table,
    lines: np.ndarray,
    bad: list[tuple[int, str]],
    blanks: int,
    time_cols: list[str],
    time_format: str,
    fields: dict[str, str],
    spread_scale: float = 1.0,
) -> ParsedFile:
    if len(time_cols) == 2:
        tstr = pc.binary_join_element_wise(table[time_cols[0]], table[time_cols[1]], " ")
    else:
        tstr = table[time_cols[0]]
    local = _parse_times(tstr, time_format)
    time_ns = _to_utc(local, tz, f"{path}")
    ok = time_ns != np.iinfo(np.int64).min
    reasons = np.where(ok, "", "unparseable timestamp").astype(object)
    out: dict[str, np.ndarray] = {}
    for name, col in fields.items():
        vals, vok = _parse_numbers(table[col])
        if name == "spread":
            vals = vals * spread_scale
        out[name] = vals
        reasons = np.where(~vok & (reasons == ""), f"unparseable {name}", reasons)
        ok &= vok
    bad_rows = list(bad)
    if not ok.all():
        idx = np.flatnonzero(~ok)
        tvals = tstr.to_numpy(zero_copy_only=False) if len(idx) else []
        for i in idx:
            bad_rows.append((int(lines[i]), f"{reasons[i]} (time field {tvals[i]!r})"))
    frame = pd.DataFrame(
        {"time": pd.DatetimeIndex(time_ns[ok].view("datetime64[ns]")).tz_localize("UTC")}
    )
    for name, vals in out.items():
        frame[name] = vals[ok]
    frame["line"] = lines[ok]
    bad_rows.sort()
    return ParsedFile(
        source=label,
        path=path,
        format=fmt,
        tz=tz,
        frame=frame,
        rows_read=int(table.num_rows + len(bad)),
        blank_lines=blanks,
        bad_rows=bad_rows,
    )


def _resolve_columns(header: list[str], opts: CsvOptions, label: str) -> dict[str, str]:
    lower = {h.strip().lower(): h for h in header}
    mapping: dict[str, str] = {}
    for key, col in opts.columns.items():
        if key not in MAPPABLE:
            raise DataError(f"unknown column mapping key {key!r}; use one of {', '.join(MAPPABLE)}")
        if col not in header:
            cands = [h for h in header if h.strip().lower() == col.strip().lower()]
            if not cands:
                raise DataError(f"{label}: no column {col!r} in the header ({', '.join(header)})")
            col = cands[0]
        mapping[key] = col
    aliases = {
        "time": ("time", "datetime", "timestamp", "date_time", "gmt time", "local time"),
        "date": ("date", "day"),
        "open": ("open", "bid_open", "open_bid", "bidopen"),
        "high": ("high", "bid_high", "high_bid", "bidhigh"),
        "low": ("low", "bid_low", "low_bid", "bidlow"),
        "close": ("close", "bid_close", "close_bid", "bidclose"),
        "ask_open": ("ask_open", "open_ask", "askopen"),
        "ask_high": ("ask_high", "high_ask", "askhigh"),
        "ask_low": ("ask_low", "low_ask", "asklow"),
        "ask_close": ("ask_close", "close_ask", "askclose"),
        "spread": ("spread",),
    }
    used = set(mapping.values())
    for key, names in aliases.items():
        if key in mapping:
            continue
        for n in names:
            if n in lower and lower[n] not in used:
                mapping[key] = lower[n]
                used.add(lower[n])
                break
    if "time" not in mapping and "date" in mapping:
        mapping["time"] = mapping.pop("date")
    missing = [k for k in ("time", *PRICE_FIELDS) if k not in mapping]
    if missing:
        raise DataError(
            f"{label}: cannot find column(s) {', '.join(missing)} in the header "
            f"({', '.join(header)}); map them with --column FIELD=HEADER"
        )
    return mapping


def read_file(
    path: Path, fmt: str = "auto", csv_options: CsvOptions | None = None
) -> ParsedFile | Skipped:
    """Parse one file (``.csv``, ``.txt``, ``.csv.gz``, HistData ``.zip``) into a ParsedFile.

    ``fmt="auto"`` recognises HistData ASCII, HistData MetaTrader and EMM prepared by
    content; a HistData gap report (``.txt``) is returned as :class:`Skipped`. Anything
    else needs ``fmt="csv"`` and ``csv_options`` (timezone, column mapping).
    """
    if fmt not in TEXT_FORMATS:
        raise DataError(f"unknown text format {fmt!r}; use one of {', '.join(TEXT_FORMATS)}")
    opts = csv_options or CsvOptions()
    label, data = _open_bytes(path)
    if is_gap_report(data):
        return Skipped(path, "HistData gap report (text), not bars")
    first = _first_line(data)
    if not first:
        raise DataError(f"{path}: the file is empty")
    detected = detect_format(first)
    if fmt == "auto":
        if detected is None:
            raise DataError(
                f"{path}: cannot recognise the format (first line {first[:70]!r}); "
                "import it with --format csv --tz ZONE and --column FIELD=HEADER as needed"
            )
        fmt = detected
    if fmt in _FIXED:
        spec = _FIXED[fmt]
        tz = opts.tz or spec.tz
        fast = _read_fixed_fast(label, path, fmt, tz, spec, data)
        if fast is not None:
            return fast
        try:
            table, lines, bad, blanks = _read_strings(data, spec.sep, list(spec.names), spec.header)
        except DataError as exc:
            raise DataError(f"{path}: {exc}") from exc
        fields = {k: k for k in PRICE_FIELDS}
        return _build(
            label,
            path,
            fmt,
            tz,
            table,
            lines,
            bad,
            blanks,
            list(spec.time_cols),
            spec.time_format,
            fields,
        )
    # generic headered CSV
    if not opts.tz:
        raise DataError(
            f"{path}: a headered CSV needs its clock: pass --tz (UTC, UTC-05:00, +02:00, ...)"
        )
    try:
        sep = opts.sep or _sniff_sep(first)
    except DataError as exc:
        raise DataError(f"{path}: {exc}") from exc
    header = next(csv.reader(io.StringIO(first), delimiter=sep))
    header = [h.strip() for h in header]
    if len(set(header)) != len(header):
        raise DataError(f"{path}: the header repeats a column name ({', '.join(header)})")
    mapping = _resolve_columns(header, opts, str(path))
    time_cols = [mapping["time"]]
    if mapping.get("date"):
        time_cols = [mapping["date"], mapping["time"]]
    try:
        table, lines, bad, blanks = _read_strings(data, sep, header, 1)
    except DataError as exc:
        raise DataError(f"{path}: {exc}") from exc
    tcol = (
        pc.binary_join_element_wise(table[time_cols[0]], table[time_cols[1]], " ")
        if len(time_cols) == 2
        else table[time_cols[0]]
    )
    time_format = opts.time_format or _guess_time_format(tcol, str(path))
    fields = {k: v for k, v in mapping.items() if k not in ("time", "date") and v}
    return _build(
        label,
        path,
        "csv",
        opts.tz,
        table,
        lines,
        bad,
        blanks,
        time_cols,
        time_format,
        fields,
        spread_scale=opts.spread_scale,
    )

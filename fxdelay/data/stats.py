"""Per-partition summaries, written by the import into each Parquet file's metadata.

``fxdelay data info`` on four years used to read 1.5 M timestamps to count bars per
month and find pauses (8.5 s). The import already holds every row of a year it
writes, so it records what ``info`` needs there, in the file's key-value metadata
under ``fxdelay.stats``: rows, first and last time, rows per month, whether a spread
is present, the sources, every pause longer than :data:`PAUSE_MIN` minutes (bars)
and ticks per UTC day (ticks). It lives inside the file it describes, so the journal
moves both at once and a summary can never describe another version of the data.
A file written before summaries existed is summarised from its data instead.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from fxdelay.common.errors import DataError

KEY = b"fxdelay.stats"
VERSION = 1
PAUSE_MIN = 10  # pauses between bars longer than this many minutes are recorded
_MIN_NS = 60_000_000_000
_DAY_NS = 86_400_000_000_000


def _months(ns: np.ndarray) -> list[int]:
    m = ns.view("datetime64[ns]").astype("datetime64[M]").astype(np.int64) % 12
    return np.bincount(m, minlength=12).astype(int).tolist()


def _sources(col: pa.ChunkedArray | pa.Array) -> list[str]:
    if isinstance(col, pa.ChunkedArray):
        col = col.combine_chunks()
    if isinstance(col.type, pa.DictionaryType):
        used = np.unique(col.indices.to_numpy(zero_copy_only=False))
        labels = col.dictionary.to_pylist()
        return sorted(labels[i] for i in used)
    return sorted(set(col.to_pylist()))


def summarize(table: pa.Table, dataset: str) -> dict:
    """The summary of one partition's rows (sorted by time)."""
    ns = table["time"].cast(pa.int64()).to_numpy()
    out: dict = {
        "version": VERSION,
        "dataset": dataset,
        "rows": int(len(ns)),
        "first": int(ns[0]) if len(ns) else None,
        "last": int(ns[-1]) if len(ns) else None,
        "months": _months(ns),
        "sources": _sources(table["source"]),
    }
    if dataset == "bars":
        sp = table["spread"].to_numpy(zero_copy_only=False)
        out["has_spread"] = bool(np.isfinite(sp).any())
        step = np.diff(ns)
        i = np.flatnonzero(step > PAUSE_MIN * _MIN_NS)
        out["pauses"] = np.stack([ns[i], ns[i + 1]], axis=1).tolist()
    else:
        day = ns // _DAY_NS
        days, counts = np.unique(day, return_counts=True)
        out["days"] = np.stack([days, counts], axis=1).astype(int).tolist()
        spread = table["ask"].to_numpy() - table["bid"].to_numpy()
        out["median_spread"] = float(np.median(spread)) if len(spread) else None
    return out


def attach(table: pa.Table, dataset: str) -> pa.Table:
    """``table`` with its summary in the schema metadata (what the writer stores)."""
    meta = dict(table.schema.metadata or {})
    meta[KEY] = json.dumps(summarize(table, dataset), separators=(",", ":")).encode()
    return table.replace_schema_metadata(meta)


def damaged(path: Path, exc: BaseException) -> DataError:
    """The one-sentence refusal for a store file that cannot be read."""
    reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    dataset = path.parent.parent.parent.name
    year = path.parent.name.split("=", 1)[-1]
    return DataError(
        f"the store file {path} is damaged ({reason[:160]}); delete it and re-import the "
        f"{dataset} of {year} with `fxdelay data import PATH...`"
    )


def read_summary(path: Path, dataset: str) -> dict:
    """The summary stored in ``path``; computed from its data for an older file."""
    try:
        meta = pq.read_schema(path).metadata or {}
    except (OSError, pa.ArrowException) as exc:
        raise damaged(path, exc) from exc
    raw = meta.get(KEY)
    if raw is not None:
        try:
            s = json.loads(raw)
            if s.get("version") == VERSION:
                return s
        except ValueError:
            pass
    cols = ["time", "source", "spread"] if dataset == "bars" else ["time", "source", "bid", "ask"]
    try:
        table = pq.read_table(path, columns=cols)
    except (OSError, pa.ArrowException) as exc:
        raise damaged(path, exc) from exc
    return summarize(table, dataset)

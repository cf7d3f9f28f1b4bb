"""Download Dukascopy's hour tick files (``.bi5``) from its public datafeed.

The feed serves one LZMA file per symbol and UTC hour::

    {base}/EURUSD/2019/01/04/10h_ticks.bi5     (2019-02-04 10:00 UTC: the month is zero-based)

with ``base = https://datafeed.dukascopy.com/datafeed``. An hour without ticks (the
weekend) is an empty file, sometimes a 404; both are kept as an empty file in the
cache, which the importer skips with a note. Files are cached under
``<data_dir>/downloads/dukascopy/`` in the same layout, so a second download
fetches nothing and the cached files import exactly like the same files copied
from elsewhere (their ``source`` label is the path from the symbol folder on).
Then everything is imported in one all-or-nothing import.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pandas as pd

from fxdelay.common.errors import DownloadError
from fxdelay.common.manifest import write_bytes_atomic
from fxdelay.common.paths import data_dir as _data_dir
from fxdelay.data.importer import ImportReport, import_files
from fxdelay.data.layout import normalize_symbol
from fxdelay.data.symbols import symbol_spec

DUKASCOPY_URL = "https://datafeed.dukascopy.com/datafeed"
USER_AGENT = "fxdelay/0.1 (research use; Dukascopy's terms apply)"


def hour_paths(symbol: str, start: object, end: object) -> list[str]:
    """Feed paths of the hour files in ``[start, end)`` (dates or times, UTC)."""
    try:
        t0 = pd.Timestamp(start)
        t1 = pd.Timestamp(end)
    except (ValueError, TypeError) as exc:
        raise DownloadError(
            f"--start {start!r} / --end {end!r} must be dates, e.g. 2019-02-04"
        ) from exc
    t0 = (t0.tz_localize("UTC") if t0.tzinfo is None else t0.tz_convert("UTC")).floor("h")
    t1 = (t1.tz_localize("UTC") if t1.tzinfo is None else t1.tz_convert("UTC")).ceil("h")
    if t1 <= t0:
        raise DownloadError(f"--end {end} is not after --start {start}")
    hours = pd.date_range(t0, t1, freq="h", inclusive="left")
    if len(hours) > 24 * 400:
        raise DownloadError(f"{len(hours)} hour files asked for; download at most a year at once")
    return [
        f"{symbol}/{h.year}/{h.month - 1:02d}/{h.day:02d}/{h.hour:02d}h_ticks.bi5" for h in hours
    ]


def _fetch(session, base: str, rel: str, dest: Path, timeout: float) -> Path:
    import requests

    out = dest / rel
    url = f"{base}/{rel}"
    host = base.split("//", 1)[-1].split("/", 1)[0]
    try:
        resp = session.get(url, timeout=timeout)
        if resp.status_code == 404:
            body = b""  # no data for that hour
        else:
            resp.raise_for_status()
            body = resp.content
    except requests.ConnectionError as exc:
        raise DownloadError(
            f"cannot reach {host} to download Dukascopy ticks (offline or blocked: "
            f"{type(exc).__name__}); import .bi5 files you have with `fxdelay data import PATH...`"
        ) from exc
    except requests.Timeout as exc:
        raise DownloadError(f"{host} did not answer within {timeout:g} s for {rel}") from exc
    except requests.RequestException as exc:
        raise DownloadError(f"downloading {url} failed ({exc})") from exc
    return write_bytes_atomic(out, body)  # a file in the cache is always whole


def download_dukascopy(
    symbol: str = "EURUSD",
    start: object = "2019-02-04",
    end: object = "2019-02-06",
    data_dir: str | os.PathLike[str] | None = None,
    base_url: str = DUKASCOPY_URL,
    timeout: float = 30.0,
    force: bool = False,
    workers: int = 4,
) -> ImportReport:
    """Fetch the hour tick files of ``[start, end)`` (cached ones are reused unless
    ``force``) and import them, all or nothing; a pair the symbol table does not know
    is refused before anything is fetched."""
    import requests

    sym = symbol_spec(normalize_symbol(symbol)).name
    dest = _data_dir(data_dir) / "downloads" / "dukascopy"
    rels = hour_paths(sym, start, end)
    todo = [r for r in rels if force or not (dest / r).is_file()]
    base = base_url.rstrip("/")
    if todo:
        with requests.Session() as s:
            s.headers["User-Agent"] = USER_AGENT
            with ThreadPoolExecutor(max(1, workers)) as pool:
                list(pool.map(lambda r: _fetch(s, base, r, dest, timeout), todo))
    return import_files([dest / r for r in rels], symbol=sym, data_dir=data_dir)

"""Download HistData.com's free M1 bid bars (ASCII yearly zips) into the store.

HistData serves a zip through a two-step form protocol:

1. ``GET {base}/download-free-forex-historical-data/?/ascii/1-minute-bar-quotes/{pair}/{year}``
   returns a page whose form ``file_down`` carries hidden fields ``tk`` (a token),
   ``date``, ``datemonth``, ``platform``, ``timeframe`` and ``fxpair``;
2. ``POST {base}/get.php`` with those fields (and the page as ``Referer``) returns
   ``HISTDATA_COM_ASCII_{PAIR}_M1{year}.zip``.

Zips are kept in ``<data_dir>/downloads/`` (a later run reuses them) and then
imported together by :func:`fxdelay.data.import_files`, so a download is
all-or-nothing too. ``base_url`` lets tests point this at a local server.
"""

from __future__ import annotations

import html
import os
import re
from collections.abc import Iterable
from pathlib import Path

from fxdelay.common.errors import DownloadError
from fxdelay.common.manifest import write_bytes_atomic
from fxdelay.common.paths import data_dir as _data_dir
from fxdelay.data.importer import ImportReport, import_files
from fxdelay.data.layout import normalize_symbol as _symbol
from fxdelay.data.symbols import symbol_spec

HISTDATA_URL = "https://www.histdata.com"
PAGE_PATH = "/download-free-forex-historical-data/?/ascii/1-minute-bar-quotes/{pair}/{year}"
FORM_FIELDS = ("tk", "date", "datemonth", "platform", "timeframe", "fxpair")
USER_AGENT = "fxdelay/0.1 (+https://www.histdata.com terms apply; research use)"

_INPUT_RE = re.compile(r"<input\b[^>]*>", re.IGNORECASE | re.DOTALL)
_ATTR_RE = re.compile(r"""(\w+)\s*=\s*(?:"([^"]*)"|'([^']*)'|([^\s>]+))""")


def parse_years(text: str | int | Iterable[int]) -> list[int]:
    """``2019``, ``2016-2019``, ``2016,2018`` or a list -> sorted years."""
    if isinstance(text, int):
        return [text]
    if not isinstance(text, str):
        return sorted({int(y) for y in text})
    years: set[int] = set()
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                a, b = (int(x) for x in part.split("-", 1))
                if b < a:
                    raise ValueError
                years.update(range(a, b + 1))
            elif part:
                years.add(int(part))
    except ValueError as exc:
        raise DownloadError(f"bad --years {text!r}: use e.g. 2019, 2016-2019 or 2016,2018") from exc
    if not years:
        raise DownloadError(f"bad --years {text!r}: no year given")
    return sorted(years)


def form_fields(page: str) -> dict[str, str]:
    """Hidden form fields (name -> value) of a HistData download page."""
    fields: dict[str, str] = {}
    for tag in _INPUT_RE.findall(page):
        attrs = {
            m.group(1).lower(): next(g for g in m.groups()[1:] if g is not None)
            for m in _ATTR_RE.finditer(tag)
        }
        name = attrs.get("name") or attrs.get("id")
        if name in FORM_FIELDS:
            fields[name] = html.unescape(attrs.get("value", ""))
    return fields


def _session():
    import requests

    s = requests.Session()
    s.headers["User-Agent"] = USER_AGENT
    return s


def fetch_histdata_year(
    pair: str, year: int, dest: Path, base_url: str = HISTDATA_URL, timeout: float = 60.0
) -> Path:
    """Download one year's ASCII M1 zip to ``dest`` (a folder); returns the zip's path."""
    import requests

    base = base_url.rstrip("/")
    page_url = base + PAGE_PATH.format(pair=pair.lower(), year=year)
    host = base.split("//", 1)[-1].split("/", 1)[0]
    s = _session()
    try:
        page = s.get(page_url, timeout=timeout)
        page.raise_for_status()
        fields = form_fields(page.text)
        missing = [f for f in FORM_FIELDS if f not in fields]
        if missing:
            raise DownloadError(
                f"the HistData page for {pair} {year} ({page_url}) has no download form fields "
                f"{', '.join(missing)}; the year may not be available as a yearly file"
            )
        resp = s.post(
            f"{base}/get.php", data=fields, headers={"Referer": page_url}, timeout=timeout
        )
        resp.raise_for_status()
    except requests.ConnectionError as exc:
        raise DownloadError(
            f"cannot reach {host} to download {pair} {year} (offline or blocked: "
            f"{type(exc).__name__}); import files you have with `fxdelay data import PATH...`"
        ) from exc
    except requests.Timeout as exc:
        raise DownloadError(
            f"{host} did not answer within {timeout:g} s for {pair} {year}"
        ) from exc
    except requests.HTTPError as exc:
        raise DownloadError(f"{host} refused the download of {pair} {year} ({exc})") from exc
    except requests.RequestException as exc:
        raise DownloadError(f"downloading {pair} {year} from {host} failed ({exc})") from exc
    body = resp.content
    if not body.startswith(b"PK"):
        raise DownloadError(
            f"{host} answered the download of {pair} {year} with {len(body)} bytes that are not "
            "a zip (the form protocol may have changed)"
        )
    return write_bytes_atomic(dest / f"HISTDATA_COM_ASCII_{pair.upper()}_M1{year}.zip", body)


def download(
    symbol: str = "EURUSD",
    years: str | int | Iterable[int] = "2016-2019",
    data_dir: str | os.PathLike[str] | None = None,
    base_url: str = HISTDATA_URL,
    timeout: float = 60.0,
    force: bool = False,
    progress: bool = False,
) -> ImportReport:
    """Fetch HistData ASCII M1 yearly zips for ``years`` and import them (all or nothing).

    Zips already in ``<data_dir>/downloads/`` are reused unless ``force``. A pair the
    symbol table does not know is refused before anything is fetched.
    """
    sym = symbol_spec(_symbol(symbol)).name
    ys = parse_years(years)
    dest = _data_dir(data_dir) / "downloads"
    got: list[Path] = []
    it: Iterable[int] = ys
    if progress:
        from tqdm import tqdm

        it = tqdm(ys, desc="downloading", unit="year", leave=False)
    for y in it:
        cached = dest / f"HISTDATA_COM_ASCII_{sym}_M1{y}.zip"
        if cached.is_file() and not force:
            got.append(cached)
            continue
        got.append(fetch_histdata_year(sym, y, dest, base_url=base_url, timeout=timeout))
    return import_files(got, symbol=sym, data_dir=data_dir, progress=progress)

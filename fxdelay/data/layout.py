"""Where things live in the store: datasets, partitions, symbols, stored years.

Layout (under the data dir, ``./data`` or ``$FXDELAY_DATA``)::

    bars/symbol=EURUSD/year=2019/bars.parquet     one-minute bid bars
    ticks/symbol=EURUSD/year=2019/ticks.parquet   bid/ask ticks (Dukascopy)
    .journal.json, .lock, .staging-*              see :mod:`fxdelay.data.journal`

Both datasets are partitioned the same way, one file per symbol and UTC calendar
year, so a reader touches only the years it needs and an import rewrites only the
years it changes. Every partition file carries its own summary in its Parquet
key-value metadata (``fxdelay.stats``, see :mod:`fxdelay.data.stats`), which is
why ``fxdelay data info`` does not have to read the data.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

from fxdelay.common.errors import DataError
from fxdelay.common.paths import data_dir as _data_dir

DATASETS = {"bars": "bars.parquet", "ticks": "ticks.parquet"}
IMPORT_HINT = "run `fxdelay data import PATH...` (or `fxdelay data download`)"


def store_root(data_dir: str | os.PathLike[str] | None = None) -> Path:
    return _data_dir(data_dir)


def dataset_root(dataset: str, data_dir: str | os.PathLike[str] | None = None) -> Path:
    if dataset not in DATASETS:
        raise DataError(f"unknown dataset {dataset!r}; the store holds {', '.join(DATASETS)}")
    return store_root(data_dir) / dataset


def bars_root(data_dir: str | os.PathLike[str] | None = None) -> Path:
    return dataset_root("bars", data_dir)


def normalize_symbol(symbol: str) -> str:
    s = symbol.strip().upper().replace("/", "")
    if not s.isalnum():
        raise DataError(f"bad symbol {symbol!r}: use letters and digits, e.g. EURUSD")
    return s


def partition_path(
    symbol: str,
    year: int,
    data_dir: str | os.PathLike[str] | None = None,
    dataset: str = "bars",
) -> Path:
    return (
        dataset_root(dataset, data_dir)
        / f"symbol={normalize_symbol(symbol)}"
        / f"year={int(year)}"
        / DATASETS[dataset]
    )


def stored_years(
    symbol: str, data_dir: str | os.PathLike[str] | None = None, dataset: str = "bars"
) -> list[int]:
    """UTC years with a partition file of ``dataset``, ascending (no recovery)."""
    folder = dataset_root(dataset, data_dir) / f"symbol={normalize_symbol(symbol)}"
    years = []
    if folder.is_dir():
        for p in folder.glob("year=*"):
            if (p / DATASETS[dataset]).is_file():
                with contextlib.suppress(ValueError):
                    years.append(int(p.name.split("=", 1)[1]))
    return sorted(years)


def years_text(years: list[int]) -> str:
    """``[2016, 2017, 2018, 2019]`` -> ``"2016-2019"``; gaps give comma-separated runs."""
    if not years:
        return "none"
    runs: list[list[int]] = []
    for y in years:
        if runs and y == runs[-1][-1] + 1:
            runs[-1].append(y)
        else:
            runs.append([y])
    return ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in runs)

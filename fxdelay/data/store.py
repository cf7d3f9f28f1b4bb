"""The market-data store, as one import for callers that want all of it.

The store's five jobs live in their own modules:

- :mod:`fxdelay.data.layout`  where datasets, partitions and symbols live;
- :mod:`fxdelay.data.journal` the journal, the writer lock, all-or-nothing commits;
- :mod:`fxdelay.data.symbols` which pair a file name speaks of;
- :mod:`fxdelay.data.read`    ``load_bars`` / ``load_ticks``;
- :mod:`fxdelay.data.importer` validation, merging and staging of an import.
"""

from __future__ import annotations

from fxdelay.data.importer import (
    BAR_SCHEMA,
    ROW_GROUP,
    TICK_SCHEMA,
    FileReport,
    ImportReport,
    expand_paths,
    import_files,
)
from fxdelay.data.journal import commit, recover
from fxdelay.data.layout import (
    DATASETS,
    IMPORT_HINT,
    bars_root,
    dataset_root,
    normalize_symbol,
    partition_path,
    years_text,
)
from fxdelay.data.read import COLUMNS, TICK_COLUMNS, available_years, load_bars, load_ticks
from fxdelay.data.symbols import symbol_in_name

__all__ = [
    "BAR_SCHEMA",
    "COLUMNS",
    "DATASETS",
    "IMPORT_HINT",
    "ROW_GROUP",
    "TICK_COLUMNS",
    "TICK_SCHEMA",
    "FileReport",
    "ImportReport",
    "available_years",
    "bars_root",
    "commit",
    "dataset_root",
    "expand_paths",
    "import_files",
    "load_bars",
    "load_ticks",
    "normalize_symbol",
    "partition_path",
    "recover",
    "symbol_in_name",
    "years_text",
]

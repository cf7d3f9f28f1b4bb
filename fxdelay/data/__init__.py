"""Market data: import minute bars and ticks into the Parquet store, load them, describe it.

``load_bars`` reads bars (UTC index ``time``; ``open, high, low, close``, optional
``spread``, ``source``); ``load_ticks`` reads ticks (``bid, ask, source``);
``import_files`` validates and merges files into the store (``import_by_name`` puts
each in the pair its name says); ``store_info`` reports
coverage and gaps; ``available_years`` lists stored years of a dataset.
"""

from fxdelay.data.formats import CsvOptions
from fxdelay.data.importer import ImportReport, import_by_name, import_files
from fxdelay.data.info import StoreInfo, store_info
from fxdelay.data.read import available_years, load_bars, load_ticks

__all__ = [
    "CsvOptions",
    "ImportReport",
    "StoreInfo",
    "available_years",
    "import_by_name",
    "import_files",
    "load_bars",
    "load_ticks",
    "store_info",
]

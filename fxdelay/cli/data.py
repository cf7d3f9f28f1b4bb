"""``fxdelay data``: import, inspect and download the market-data store."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fxdelay.common.errors import DataError
from fxdelay.common.manifest import to_jsonable
from fxdelay.data.formats import FORMATS
from fxdelay.data.symbols import DEFAULT_SYMBOL, symbol_names

DATA_HELP = """\
The market-data store: one-minute EUR-USD (and other pairs') bid bars in UTC, kept as
Parquet under DATA_DIR/bars/symbol=SYMBOL/year=YYYY/bars.parquet.
DATA_DIR is --data-dir, else $FXDELAY_DATA, else ./data.

  import    validate files (HistData ASCII/MetaTrader .csv/.zip, EMM .csv.gz, any
            headered CSV with --format csv, Dukascopy .bi5 ticks and minute candles)
            and merge them into the store
  info      bar counts per year and month, first/last bar, gaps, tick coverage
  download  fetch HistData.com yearly zips or Dukascopy hour tick files and import them

Example: fxdelay data import raw/prepared raw/HISTDATA_COM_ASCII_EURUSD_M12019.zip
         fxdelay data import ../shared/data/fx-majors/raw     # each file into its own pair
         fxdelay data info --symbol USDJPY"""

IMPORT_HELP = """\
Validate minute-bar files and merge them into the store, all or nothing: if any file
fails, the store is left exactly as it was.

Each file goes into the pair its name says (HistData's HISTDATA_COM_ASCII_USDJPY_M1_2017.zip
and HISTDATA_COM_ASCII_USDJPY_M12018.zip, DAT_ASCII_GBPUSD_M1_2019.csv, Dukascopy's
SYMBOL/ folder), several pairs in one command; a name that says no pair goes into
EURUSD. With --symbol every file goes into that pair, and a file whose name says
another is refused. A file whose names say two pairs is refused, and so is one whose
prices leave its pair's plausible range (the symbol table's: USD-JPY bars near 110
forced into EURUSD, 0.75-1.7, are the wrong pair).

PATH may be files or folders (searched recursively for .csv, .txt, .gz, .zip, .tsv, .bi5).
Formats recognised by extension or content (--format auto, the default):
  histdata-ascii  YYYYMMDD HHMMSS;open;high;low;close;volume  (.csv, or HistData's .zip)
  histdata-mt     YYYY.MM.DD,HH:MM,open,high,low,close,volume
                  both on HistData's clock, EST without DST = fixed UTC-05:00
  emm             header datetime;open;high;low;close;volume, UTC (.csv.gz)
  dukascopy       Dukascopy's .bi5 (LZMA, big-endian records) in its folder layout
                  SYMBOL/YYYY/MM/DD/ with a zero-based month: HHh_ticks.bi5 become
                  ticks (bid, ask; DATA_DIR/ticks/), BID_candles_min_1.bi5 bars
                  (an ASK_candles_min_1.bi5 beside it gives the spread); hour and
                  day candles are skipped with a note
HistData's .txt gap reports are skipped with a note. Files given of which none holds
bars or ticks is an error (exit 2). Into a store whose bars come from another feed,
import the tick files alone (.../EURUSD/2019/01/04/*h_ticks.bi5): the feed's minute
candles would conflict with the other feed's bars, naming both.
Any other headered CSV: --format csv --tz ZONE, with columns found by name
(time/datetime or date+time, open, high, low, close, ask_open..ask_close, spread)
or mapped with --column FIELD=HEADER.

Bars already in the store are kept once (re-importing changes nothing); a different
bar for a minute already present is an error naming both sources. Each file is
checked: parseable rows, finite positive prices, low <= min(open, close),
high >= max(open, close), whole minutes, ask >= bid, time order (a newest-first file
is read reversed; exact repeats are dropped), and a plausible clock (weekly open near
Sunday 22:00 UTC, no bars on Saturday UTC). Tick files: whole LZMA stream, whole
20-byte records, ask >= bid, time never running backwards."""

IMPORT_EPILOG = """\
examples:
  fxdelay data import raw/rleydev__euro-macromechanica-backtest-data/prepared \\
      raw/shengsheng555__FFML raw/Kismuz__btgym
  # bid+ask export, newest first, UTC-05:00 (spread = ask close - bid close):
  fxdelay data import --format csv --tz UTC-05:00 --time-format '%m/%d/%Y %H:%M:%S' \\
      --column 'open=EUR/USD(Open, Bid)*' --column 'high=EUR/USD(High, Bid)*' \\
      --column 'low=EUR/USD(Low, Bid)*' --column 'close=EUR/USD(Close, Bid)*' \\
      --column 'ask_open=EUR/USD(Open, Ask)' --column 'ask_close=EUR/USD(Close, Ask)' \\
      --drop-bad-rows raw/dheis1337__MeanReversion/EURUSD.csv
  # MetaTrader 5 export, broker clock UTC+02:00, spread in points of 0.00001:
  fxdelay data import --format csv --tz UTC+02:00 --spread-scale 0.00001 \\
      raw/JafferWilson__test-Kaggle/EURUSD_M1.csv"""

INFO_HELP = """\
Show what the store holds for a symbol: bars per UTC year and month, the first and last
bar, whether a spread column exists, every pause between bars longer than
--gap-minutes that is not the weekend closure (Friday ~22:00 to Sunday ~22:00 UTC), and
the ticks per UTC day with their median spread. A complete HistData year has about
371,000-373,000 bars. Answers from the summaries the import stored in each file."""

DOWNLOAD_HELP = """\
--source histdata (default): HistData.com's free one-minute bid bars (ASCII yearly
zips; EST, converted to UTC) for --years. HistData has yearly files for past years only.
--source dukascopy: Dukascopy's hour tick files (.bi5, bid and ask) from its public
datafeed (DATAFEED/SYMBOL/YYYY/MM/DD/HHh_ticks.bi5, zero-based month) for every hour
of [--start, --end), imported as ticks.
Files are kept in DATA_DIR/downloads/ and reused, and imported all or nothing. Needs
internet access; the sources' terms apply to the data (no redistribution).

examples:
  fxdelay data download --years 2016-2019
  fxdelay data download --source dukascopy --symbol EURUSD --start 2019-02-04 --end 2019-02-06"""


def _add_common(p: argparse.ArgumentParser, by_name: bool = False) -> None:
    p.add_argument(
        "--data-dir",
        metavar="DIR",
        default=None,
        help="the store's folder (default: $FXDELAY_DATA, else ./data)",
    )
    known = ", ".join(symbol_names())
    if by_name:
        p.add_argument(
            "--symbol",
            default=None,
            help="currency pair of every file; a file whose name says another pair is "
            "refused (default: each file's pair from its name, HISTDATA_COM_ASCII_USDJPY_"
            f"M12019.zip -> USDJPY, and {DEFAULT_SYMBOL} for a name that says none; the "
            f"symbol table knows {known})",
        )
    else:
        p.add_argument(
            "--symbol",
            default=DEFAULT_SYMBOL,
            help=f"currency pair (default: {DEFAULT_SYMBOL}; the symbol table knows {known})",
        )


def register(subparsers: argparse._SubParsersAction) -> None:
    data = subparsers.add_parser(
        "data",
        help="import, inspect and download minute bars (the market-data store)",
        description=DATA_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = data.add_subparsers(dest="data_command", metavar="SUBCOMMAND")
    data.set_defaults(func=lambda args: (data.print_help(), 1)[1])

    imp = sub.add_parser(
        "import",
        help="validate files and merge them into the store (all or nothing)",
        description=IMPORT_HELP,
        epilog=IMPORT_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    imp.add_argument("paths", nargs="+", metavar="PATH", help="files or folders to import")
    _add_common(imp, by_name=True)
    imp.add_argument(
        "--format",
        default="auto",
        choices=list(FORMATS),
        help="file format (default: auto, recognised by extension and content)",
    )
    imp.add_argument(
        "--tz",
        default=None,
        metavar="ZONE",
        help="clock of the timestamps: UTC, UTC-05:00, +02:00, EST (fixed -5) or an IANA "
        "name; required with --format csv, overrides the fixed formats' clock",
    )
    imp.add_argument(
        "--column",
        action="append",
        default=[],
        metavar="FIELD=HEADER",
        help="map a header to a field: time, date, open, high, low, close, ask_open, "
        "ask_high, ask_low, ask_close, spread (repeatable)",
    )
    imp.add_argument(
        "--sep", default=None, help="column separator of a headered CSV (default: sniffed)"
    )
    imp.add_argument(
        "--time-format",
        default=None,
        metavar="STRPTIME",
        help="timestamp format, e.g. '%%m/%%d/%%Y %%H:%%M:%%S' (default: recognised when unambiguous)",
    )
    imp.add_argument(
        "--spread-scale",
        type=float,
        default=1.0,
        metavar="X",
        help="multiply the spread column by X to get price units (0.00001 for MT points on EURUSD)",
    )
    imp.add_argument(
        "--drop-bad-rows",
        action="store_true",
        help="drop and report rows that fail a check instead of refusing the file",
    )
    imp.add_argument("--quiet", action="store_true", help="no progress bar, print only the totals")
    imp.set_defaults(func=_cmd_import)

    info = sub.add_parser(
        "info",
        help="coverage per year and month, first/last bar, gaps",
        description=INFO_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_common(info)
    info.add_argument(
        "--gap-minutes",
        type=int,
        default=60,
        metavar="N",
        help="report pauses between bars longer than N minutes (default: 60)",
    )
    info.add_argument("--json", action="store_true", help="print the result as JSON")
    info.set_defaults(func=_cmd_info)

    dl = sub.add_parser(
        "download",
        help="fetch HistData.com yearly zips or Dukascopy tick files and import them",
        description=DOWNLOAD_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_common(dl)
    dl.add_argument(
        "--source",
        default="histdata",
        choices=["histdata", "dukascopy"],
        help="histdata: yearly minute-bar zips; dukascopy: hour tick files (default: histdata)",
    )
    dl.add_argument(
        "--years",
        default="2016-2019",
        help="histdata: years to fetch, 2019, 2016-2019 or 2016,2018 (default: 2016-2019)",
    )
    dl.add_argument(
        "--start", default=None, metavar="DATE", help="dukascopy: first UTC day (or hour) to fetch"
    )
    dl.add_argument(
        "--end", default=None, metavar="DATE", help="dukascopy: UTC day (or hour) to stop before"
    )
    dl.add_argument(
        "--base-url",
        default=None,
        metavar="URL",
        help="the source's site (default: https://www.histdata.com, or "
        "https://datafeed.dukascopy.com/datafeed; for tests and mirrors)",
    )
    dl.add_argument("--timeout", type=float, default=60.0, metavar="S", help="seconds per request")
    dl.add_argument("--force", action="store_true", help="download again even if the zip is cached")
    dl.add_argument("--quiet", action="store_true", help="no progress bar")
    dl.set_defaults(func=_cmd_download)


def _progress_enabled(args: argparse.Namespace) -> bool:
    return not args.quiet and sys.stderr.isatty()


def _cmd_import(args: argparse.Namespace) -> int:
    from fxdelay.data import CsvOptions, import_by_name, import_files

    columns = {}
    for item in args.column:
        if "=" not in item:
            raise DataError(f"--column {item!r} must look like FIELD=HEADER, e.g. open=Open")
        k, v = item.split("=", 1)
        columns[k.strip()] = v
    opts = CsvOptions(
        tz=args.tz,
        columns=columns,
        sep=args.sep.encode().decode("unicode_escape") if args.sep else None,
        time_format=args.time_format,
        spread_scale=args.spread_scale,
    )
    kw: dict[str, Any] = {
        "data_dir": args.data_dir,
        "drop_bad_rows": args.drop_bad_rows,
        "format": args.format,
        "csv_options": opts,
        "progress": _progress_enabled(args),
    }
    try:
        if args.symbol is None:
            reports = import_by_name(args.paths, **kw)
        else:
            reports = [import_files(args.paths, symbol=args.symbol, **kw)]
    except DataError as exc:
        raise DataError(f"{exc} (nothing was imported; the store is unchanged)") from exc
    for report in reports:
        text = report.summary()
        print(text.splitlines()[0] if args.quiet else text)
    return 0


def _cmd_info(args: argparse.Namespace) -> int:
    from fxdelay.data import store_info

    if args.gap_minutes < 1:
        raise DataError("--gap-minutes must be at least 1")
    info = store_info(args.symbol, data_dir=args.data_dir, gap_minutes=args.gap_minutes)
    if args.json:
        print(json.dumps(to_jsonable(info.to_dict()), indent=2))
    else:
        print(info.to_text())
    return 0


def _cmd_download(args: argparse.Namespace) -> int:
    from fxdelay.data.download import HISTDATA_URL, download

    if args.source == "dukascopy":
        from fxdelay.common.errors import DownloadError
        from fxdelay.data.dukascopy_download import DUKASCOPY_URL, download_dukascopy

        if args.start is None or args.end is None:
            raise DownloadError("--source dukascopy needs --start and --end, e.g. 2019-02-04")
        report = download_dukascopy(
            symbol=args.symbol,
            start=args.start,
            end=args.end,
            data_dir=args.data_dir,
            base_url=args.base_url or DUKASCOPY_URL,
            timeout=args.timeout,
            force=args.force,
        )
        print(report.summary() if not args.quiet else report.summary().splitlines()[0])
        return 0
    report = download(
        symbol=args.symbol,
        years=args.years,
        data_dir=args.data_dir,
        base_url=args.base_url or HISTDATA_URL,
        timeout=args.timeout,
        force=args.force,
        progress=_progress_enabled(args),
    )
    print(report.summary())
    return 0

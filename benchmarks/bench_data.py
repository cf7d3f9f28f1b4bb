"""Speed of the market-data store: import rows/s, load_bars time, data info time.

Run: ``python benchmarks/bench_data.py`` (needs ../shared/data/eurusd/raw and
../shared/data/eurusd/ticks). Imports into temporary stores, so ./data is not
touched. Targets (issue 12; printed, never asserted): import >= 1M rows/s for a
HistData year, load_bars one year <= 50 ms, ``fxdelay data info`` on the four years
< 1 s. Best of a few runs: on a shared machine single runs swing by 2x. Writes the
figures with the machine's facts to ``docs/results/bench/data.json``.
"""

from __future__ import annotations

import resource
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from timing import timed, timed_cpu, write_result

from fxdelay.data import import_files, load_bars, store_info

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "eurusd"
RAW = SHARED / "raw"
TICKS = SHARED / "ticks" / "dukascopy"
PREPARED = RAW / "rleydev__euro-macromechanica-backtest-data" / "prepared"
ZIP2019 = RAW / "shengsheng555__FFML" / "HISTDATA_COM_ASCII_EURUSD_M12019.zip"
SERIES = [
    PREPARED,
    RAW / "shengsheng555__FFML",
    RAW / "Kismuz__btgym",
    RAW / "DanySK__Student-Project-OOP15-Georgiev-Kentpayeva-Tono-TradingSimulator",
    RAW / "illesattila13__funWithEvolutionComputing",
    RAW / "Marc-Velay__wp_velay_baker",
]


def bench_import(label: str, paths: list[Path], repeat: int = 3) -> dict:
    def once():
        with tempfile.TemporaryDirectory() as d:
            return import_files(paths, data_dir=d)

    dt, cpu, r = timed_cpu(once, repeat=repeat)
    rows = sum(f.rows + f.duplicates + len(f.dropped) for f in r.files)
    rows += sum(f.rows for f in getattr(r, "tick_files", []))
    print(
        f"import {label:<38} {rows:>9,} rows  {dt:6.3f} s  {rows / dt:>11,.0f} rows/s"
        f"  (CPU {cpu:.3f} s, {rows / cpu:>11,.0f} rows/CPU-s)"
    )
    return {"rows": rows, "wall_s": dt, "cpu_s": cpu, "rows_per_s": rows / dt}


def main() -> int:
    if not RAW.is_dir():
        print(f"needs the real data in {RAW}", file=sys.stderr)
        return 1
    figures: dict[str, dict] = {"import": {}}
    imp = figures["import"]
    imp["histdata_2019_zip"] = bench_import("HistData year 2019 (.zip)", [ZIP2019])
    with tempfile.TemporaryDirectory() as tmp:
        with zipfile.ZipFile(ZIP2019) as zf:
            member = next(m for m in zf.namelist() if m.endswith(".csv"))
            csv = Path(zf.extract(member, tmp))
        imp["histdata_2019_csv"] = bench_import("HistData year 2019 (extracted .csv)", [csv])
    imp["emm_2018_csv_gz"] = bench_import(
        "2018 EMM quarters (4 x .csv.gz)", sorted((PREPARED / "2018").glob("*.csv.gz"))
    )
    if TICKS.is_dir() and "--no-ticks" not in sys.argv:
        ticks = sorted(TICKS.rglob("*h_ticks.bi5"))
        imp["dukascopy_ticks"] = bench_import(f"Dukascopy ticks ({len(ticks)} hour .bi5)", ticks)
    with tempfile.TemporaryDirectory() as d:
        dt, r = timed(lambda: import_files(SERIES, data_dir=d))
        rows = sum(f.rows + f.duplicates for f in r.files)
        print(
            f"import {'full series (27 files)':<38} {rows:>9,} rows  {dt:6.3f} s  "
            f"{rows / dt:>12,.0f} rows/s"
        )
        imp["full_series"] = {"rows": rows, "wall_s": dt, "rows_per_s": rows / dt}
        dt, _ = timed(lambda: import_files(SERIES, data_dir=d))
        imp["full_series_again_wall_s"] = dt
        print(f"re-import full series (no change)              {dt:6.3f} s")
        dt, df = timed(lambda: load_bars(years=2019, data_dir=d), repeat=7)
        print(
            f"load_bars one year (2019)     {len(df):>9,} bars  {dt * 1000:7.1f} ms  (target <= 50)"
        )
        figures["load_bars_one_year_ms"] = dt * 1000
        dt, df = timed(lambda: load_bars(years=range(2016, 2020), data_dir=d), repeat=5)
        print(f"load_bars four years          {len(df):>9,} bars  {dt * 1000:7.1f} ms")
        figures["load_bars_four_years_ms"] = dt * 1000
        dt, df = timed(
            lambda: load_bars(start="2019-06-01", end="2019-07-01", data_dir=d), repeat=5
        )
        print(f"load_bars one month           {len(df):>9,} bars  {dt * 1000:7.1f} ms")
        figures["load_bars_one_month_ms"] = dt * 1000
        dt, info = timed(lambda: store_info(data_dir=d), repeat=5)
        print(f"store_info four years         {info.total:>9,} bars  {dt * 1000:7.1f} ms")
        figures["store_info_four_years_ms"] = dt * 1000
        cmd = [sys.executable, "-m", "fxdelay", "data", "info", "--data-dir", d]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        dt, _ = timed(lambda: subprocess.run(cmd, capture_output=True, check=True), repeat=3)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime) / 3
        print(
            f"`fxdelay data info` four years (process)    {dt:6.3f} s  "
            f"(CPU {cpu:.3f} s per run, mean of 3; target < 1)"
        )
        figures["data_info_process"] = {"wall_s": dt, "cpu_s": cpu}
        if TICKS.is_dir() and "--no-ticks" not in sys.argv:
            from fxdelay.data import load_ticks

            import_files([TICKS], data_dir=d)
            dt, t = timed(lambda: load_ticks(data_dir=d), repeat=5)
            print(f"load_ticks two days          {len(t):>9,} ticks {dt * 1000:7.1f} ms")
            figures["load_ticks_two_days_ms"] = dt * 1000
    write_result("data", figures)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

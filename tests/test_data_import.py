"""Importers on the real files in ../shared/data/eurusd/raw, the full series, idempotence."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import EURUSD_YEAR_BARS, series_paths

from fxdelay.common.errors import DataError
from fxdelay.data import CsvOptions, import_files, load_bars
from fxdelay.data.formats import Skipped, read_file

PRICE_RANGES = {  # bid low-high per year, raw/SOURCES.md
    2016: (1.03522, 1.16160),
    2017: (1.03406, 1.20920),
    2018: (1.12154, 1.25550),
    2019: (1.08790, 1.15697),
}

DHEIS = "dheis1337__MeanReversion/EURUSD.csv"
JAFFER = "JafferWilson__test-Kaggle/EURUSD_M1.csv"
DHEIS_OPTIONS = CsvOptions(
    tz="UTC-05:00",
    time_format="%m/%d/%Y %H:%M:%S",
    columns={
        "open": "EUR/USD(Open, Bid)*",
        "high": "EUR/USD(High, Bid)*",
        "low": "EUR/USD(Low, Bid)*",
        "close": "EUR/USD(Close, Bid)*",
        "ask_open": "EUR/USD(Open, Ask)",
        "ask_close": "EUR/USD(Close, Ask)",
    },
)
JAFFER_OPTIONS = CsvOptions(tz="UTC+02:00", spread_scale=0.00001)


def digest(store: Path) -> dict[str, str]:
    return {
        str(p.relative_to(store)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(store.rglob("*"))
        if p.is_file()
    }


# ------------------------------------------------------------------ the full series


def test_series_counts_and_prices(eurusd_store: Path) -> None:
    df = load_bars(data_dir=eurusd_store)
    counts = df.groupby(df.index.year).size().to_dict()
    assert counts == EURUSD_YEAR_BARS
    for year, (lo, hi) in PRICE_RANGES.items():
        y = df[df.index.year == year]
        assert y["low"].min() == lo and y["high"].max() == hi
    assert "spread" not in df.columns  # HistData is bid only
    assert df.index.is_unique and df.index.is_monotonic_increasing
    assert (df.index.second == 0).all()


def test_reimport_changes_nothing(eurusd_store_copy: Path, eurusd_raw: Path) -> None:
    before = digest(eurusd_store_copy)
    r = import_files(series_paths(eurusd_raw), data_dir=eurusd_store_copy)
    assert r.bars_added == 0 and r.total == EURUSD_YEAR_BARS
    assert digest(eurusd_store_copy) == before  # byte for byte


def test_gap_reports_skipped_with_note(eurusd_raw: Path, tmp_path: Path) -> None:
    src = eurusd_raw / "rleydev__euro-macromechanica-backtest-data/source_data"
    # alone they hold no bars: files were given but none could be read is an error
    with pytest.raises(DataError, match="none of the 2 file.*gap report"):
        import_files([src], data_dir=tmp_path)
    assert not (tmp_path / "bars").exists()
    bars = tmp_path / "b.csv"
    bars.write_text("20190102 050000;1.1;1.1;1.1;1.1;0\n")
    r = import_files([src, bars], data_dir=tmp_path)
    assert len(r.files) == 1 and len(r.skipped) == 2
    assert all("gap report" in s.reason for s in r.skipped)
    assert "skipped" in r.summary()


def test_whole_raw_folder_needs_options_for_samples(eurusd_raw: Path, tmp_path: Path) -> None:
    # every file under raw/: the two bid/ask samples are not auto-detectable
    with pytest.raises(DataError, match="--format csv"):
        import_files([eurusd_raw], data_dir=tmp_path)
    assert not (tmp_path / "bars").exists() or not list((tmp_path / "bars").rglob("*.parquet"))


# ------------------------------------------------------------------ each importer


def test_histdata_ascii_zip(eurusd_raw: Path) -> None:
    p = read_file(eurusd_raw / "shengsheng555__FFML/HISTDATA_COM_ASCII_EURUSD_M12019.zip")
    assert p.format == "histdata-ascii" and p.tz == "UTC-05:00"
    assert p.source == "HISTDATA_COM_ASCII_EURUSD_M12019.zip:DAT_ASCII_EURUSD_M1_2019.csv"
    assert p.rows_read == 372_530
    # first bar 2019-01-01 17:02 EST = 22:02 UTC
    assert p.frame["time"].iloc[0] == pd.Timestamp("2019-01-01 22:02", tz="UTC")
    assert p.frame["open"].iloc[0] == 1.14598


def test_histdata_ascii_monthly_matches_yearly(
    eurusd_store: Path, eurusd_raw: Path, tmp_path: Path
) -> None:
    f = eurusd_raw / "Kismuz__btgym/examples/data/DAT_ASCII_EURUSD_M1_201701.csv"
    r = import_files([f], data_dir=tmp_path)
    assert r.files[0].format == "histdata-ascii" and r.bars_added == 31_500
    a = load_bars(data_dir=tmp_path)
    b = load_bars(
        start=a.index[0], end=a.index[-1] + pd.Timedelta(minutes=1), data_dir=eurusd_store
    )
    assert len(b) == 31_500
    assert np.array_equal(
        a[["open", "high", "low", "close"]].to_numpy(),
        b[["open", "high", "low", "close"]].to_numpy(),
    )


def test_histdata_metatrader(eurusd_raw: Path, tmp_path: Path) -> None:
    f = eurusd_raw / "illesattila13__funWithEvolutionComputing/eurusd1607.csv"
    r = import_files([f], data_dir=tmp_path)
    assert r.files[0].format == "histdata-mt" and r.bars_added == 29_737
    df = load_bars(data_dir=tmp_path)
    assert df.index[0] == pd.Timestamp("2016-07-01 05:00", tz="UTC")
    assert str(df["source"].iloc[0]) == "eurusd1607.csv"


def test_emm_prepared(eurusd_raw: Path) -> None:
    p = read_file(
        eurusd_raw
        / "rleydev__euro-macromechanica-backtest-data/prepared/2016/EURUSD_M1_2016_Q1.csv.gz"
    )
    assert p.format == "emm" and p.tz == "UTC"
    assert p.frame["time"].iloc[0] == pd.Timestamp("2016-01-03 22:00", tz="UTC")
    assert p.frame["close"].iloc[0] == 1.08713


def test_overlap_monthly_and_yearly_keeps_one_copy(eurusd_raw: Path, tmp_path: Path) -> None:
    # the MT month 2017-09 lies inside the EMM 2017 Q3 file; two encodings of the same bars
    emm = (
        eurusd_raw
        / "rleydev__euro-macromechanica-backtest-data/prepared/2017/EURUSD_M1_2017_Q3.csv.gz"
    )
    mt = eurusd_raw / "Marc-Velay__wp_velay_baker/media/gatherer/DAT_MT_EURUSD_M1_201709.csv"
    r = import_files([mt, emm], data_dir=tmp_path)
    assert r.total == {2017: 93_423} and r.already_present == 29_734
    r2 = import_files([mt], data_dir=tmp_path)
    assert r2.bars_added == 0


def test_dheis_bid_ask_sample(eurusd_raw: Path, tmp_path: Path) -> None:
    with pytest.raises(DataError, match="ask below bid"):
        import_files(
            [eurusd_raw / DHEIS], data_dir=tmp_path, format="csv", csv_options=DHEIS_OPTIONS
        )
    r = import_files(
        [eurusd_raw / DHEIS],
        data_dir=tmp_path,
        format="csv",
        csv_options=DHEIS_OPTIONS,
        drop_bad_rows=True,
    )
    f = r.files[0]
    assert f.reversed and 0 < len(f.dropped) < 100
    assert f.rows + len(f.dropped) == 14_835
    df = load_bars(data_dir=tmp_path)
    assert df.index[0] == pd.Timestamp("2016-08-23 19:57", tz="UTC")  # 14:57 at UTC-5
    assert df["spread"].notna().all() and (df["spread"] >= 0).all()
    assert 0 < df["spread"].median() < 0.0002


def test_dheis_agrees_with_histdata_clock(
    eurusd_store: Path, eurusd_raw: Path, tmp_path: Path
) -> None:
    import_files(
        [eurusd_raw / DHEIS],
        data_dir=tmp_path,
        format="csv",
        csv_options=DHEIS_OPTIONS,
        drop_bad_rows=True,
    )
    a = load_bars(data_dir=tmp_path)
    b = load_bars(years=2016, data_dir=eurusd_store)
    common = a.index.intersection(b.index)
    assert len(common) > 0.9 * len(a)
    assert (a.loc[common, "close"] - b.loc[common, "close"]).abs().median() < 0.00002


def test_jaffer_mt5_sample(eurusd_raw: Path, tmp_path: Path) -> None:
    r = import_files(
        [eurusd_raw / JAFFER], data_dir=tmp_path, format="csv", csv_options=JAFFER_OPTIONS
    )
    assert r.bars_added == 30_203
    df = load_bars(data_dir=tmp_path)
    assert df.index[0] == pd.Timestamp("2018-05-31 22:00", tz="UTC")
    assert df["spread"].iloc[0] == pytest.approx(47e-5)
    assert df["spread"].median() == pytest.approx(1e-5)
    # on the wrong clock the weekly structure gives it away
    with pytest.raises(DataError, match="clock is wrong"):
        import_files(
            [eurusd_raw / JAFFER],
            data_dir=tmp_path / "x",
            format="csv",
            csv_options=CsvOptions(tz="UTC"),
        )


def test_spread_sample_merges_into_consistent_store(eurusd_raw: Path, tmp_path: Path) -> None:
    # the samples come from other feeds; merging one with HistData is a conflict naming both
    hd = eurusd_raw / "shengsheng555__FFML/HISTDATA_COM_ASCII_EURUSD_M12018.zip"
    import_files([eurusd_raw / JAFFER], data_dir=tmp_path, format="csv", csv_options=JAFFER_OPTIONS)
    with pytest.raises(DataError, match="conflicting") as exc:
        import_files([hd], data_dir=tmp_path)
    assert "the store (EURUSD_M1.csv)" in str(
        exc.value
    ) and "HISTDATA_COM_ASCII_EURUSD_M12018.zip" in str(exc.value)


def test_read_file_skips_gap_report(eurusd_raw: Path) -> None:
    txt = next(
        (eurusd_raw / "rleydev__euro-macromechanica-backtest-data/source_data").rglob("*.txt")
    )
    assert isinstance(read_file(txt), Skipped)

"""Dukascopy .bi5 import on the two real tick days, its refusals, tick coverage, damage."""

from __future__ import annotations

import lzma
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import TICK_COUNT
from test_data_store import digest

from fxdelay.cli.main import main
from fxdelay.common.errors import DataError
from fxdelay.data import import_files, load_bars, load_ticks, store_info
from fxdelay.data.formats.dukascopy import TICK_DTYPE
from fxdelay.data.layout import partition_path


def test_two_tick_days_import_and_reimport_changes_nothing(
    tick_store: Path, eurusd_ticks: Path, tmp_path: Path
) -> None:
    ticks = load_ticks(data_dir=tick_store)
    assert len(ticks) == TICK_COUNT
    assert ticks.index.is_monotonic_increasing
    # zero-based month folders: 01 is February
    assert ticks.index[0].date() == pd.Timestamp("2019-02-04").date()
    assert ticks.index[-1].date() == pd.Timestamp("2019-02-05").date()
    assert (ticks["ask"] >= ticks["bid"]).all()
    session = ticks.between_time("07:00", "16:59:59")
    assert (session["ask"] - session["bid"]).median() == pytest.approx(0.3e-4, abs=0.03e-4)
    bars = load_bars(data_dir=tick_store)
    assert len(bars) == 2880 and str(bars["source"].iloc[0]).endswith("BID_candles_min_1.bi5")
    # the minute candles agree with the ticks: a bar's close is its last bid tick
    last_bid = ticks["bid"].groupby(ticks.index.floor("min")).last()
    common = bars.index.intersection(last_bid.index)
    assert (np.abs(bars.loc[common, "close"] - last_bid[common]) < 1e-9).mean() > 0.99
    copy = tmp_path / "store"
    shutil.copytree(tick_store, copy)
    before = digest(copy)
    r = import_files([eurusd_ticks], data_dir=copy)
    assert r.n_ticks_added == 0 and r.ticks_present == TICK_COUNT and r.bars_added == 0
    assert digest(copy) == before


def test_info_shows_tick_coverage(tick_store: Path, capsys: pytest.CaptureFixture[str]) -> None:
    info = store_info(data_dir=tick_store)
    assert info.ticks is not None and info.ticks.total == TICK_COUNT
    assert [d.day for d in info.ticks.days] == [4, 5]
    assert main(["data", "info", "--data-dir", str(tick_store)]) == 0
    out = capsys.readouterr().out
    assert "Ticks: 266,219 in 2 UTC day(s)" in out and "2019-02-04 Mon" in out


def _tick_file(root: Path, records: np.ndarray, hour: int = 10, raw: bytes | None = None) -> Path:
    folder = root / "EURUSD" / "2019" / "01" / "04"
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / f"{hour:02d}h_ticks.bi5"
    p.write_bytes(lzma.compress(records.astype(TICK_DTYPE).tobytes()) if raw is None else raw)
    return p


def _records(n: int = 5) -> np.ndarray:
    r = np.zeros(n, TICK_DTYPE)
    r["ms"] = np.arange(n) * 1000
    r["bid"] = 114450 + np.arange(n)
    r["ask"] = r["bid"] + 3
    r["av"] = r["bv"] = 1.0
    return r


@pytest.mark.parametrize(
    "damage, match",
    [
        ("lzma", "corrupt LZMA"),
        ("partial", "not a whole number of 20-byte tick records"),
        ("ask", "ask below bid .* at record 3"),
        ("backwards", "time runs backwards .* at record 4"),
    ],
)
def test_bad_tick_files_refused_in_one_sentence(tmp_path: Path, damage: str, match: str) -> None:
    good = _tick_file(tmp_path / "src", _records(), hour=9)
    r = _records()
    raw = None
    if damage == "lzma":
        raw = lzma.compress(r.tobytes())[:-7]
    elif damage == "partial":
        raw = lzma.compress(r.tobytes()[:-3])
    elif damage == "ask":
        r["ask"][2] = r["bid"][2] - 1
    else:
        r["ms"][3] = 500
    bad = _tick_file(tmp_path / "src", r, raw=raw)
    store = tmp_path / "store"
    with pytest.raises(DataError, match=match) as exc:
        import_files([good, bad], data_dir=store)
    msg = str(exc.value)
    assert str(bad) in msg and "\n" not in msg
    assert not (store / "ticks").exists()  # all or nothing: the good file is not in either


def test_files_given_but_none_readable_exits_nonzero(
    eurusd_ticks: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    hours = eurusd_ticks / "EURUSD" / "2019" / "01" / "BID_candles_hour_1.bi5"
    notes = tmp_path / "notes"
    notes.mkdir()
    (notes / "README.md").write_text("no data here")
    for paths in ([str(hours)], [str(notes)]):
        assert main(["data", "import", *paths, "--data-dir", str(tmp_path / "s")]) == 2
        err = capsys.readouterr().err
        assert "none of the 1 file(s) given holds data" in err and err.count("\n") == 1


def test_damaged_store_file_is_refused_naming_it(tmp_path: Path, tick_store: Path) -> None:
    store = tmp_path / "store"
    shutil.copytree(tick_store, store)
    for dataset, load in (("bars", load_bars), ("ticks", load_ticks)):
        p = partition_path("EURUSD", 2019, store, dataset)
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2])  # a truncated write
        with pytest.raises(DataError, match="damaged") as exc:
            load(data_dir=store)
        msg = str(exc.value)
        assert str(p) in msg and "re-import" in msg and "\n" not in msg
        with pytest.raises(DataError, match="re-import"):
            store_info(data_dir=store)
        p.write_bytes(data)
    assert main(["data", "info", "--data-dir", str(store)]) == 0

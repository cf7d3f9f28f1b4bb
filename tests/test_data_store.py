"""load_bars / available_years, conflicts, and all-or-nothing imports."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from fxdelay.common.errors import DataError
from fxdelay.data import available_years, import_files, journal, load_bars
from fxdelay.data import importer as store_importer
from fxdelay.data.store import partition_path, recover


def ascii_rows(start: str, n: int, base: float = 1.1) -> list[str]:
    """HistData ASCII rows (EST clock) for ``n`` minutes from ``start`` (EST)."""
    out = []
    for i, t in enumerate(pd.date_range(start, periods=n, freq="min")):
        p = base + i * 1e-5
        out.append(f"{t:%Y%m%d %H%M%S};{p:.6f};{p + 2e-5:.6f};{p - 2e-5:.6f};{p + 1e-5:.6f};0")
    return out


def write(path: Path, rows: list[str]) -> Path:
    path.write_text("\n".join(rows) + "\n")
    return path


def digest(store_dir: Path) -> dict[str, str]:
    return {
        str(p.relative_to(store_dir)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(store_dir.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


@pytest.fixture
def two_year_store(tmp_path: Path) -> Path:
    d = tmp_path / "store"
    a = write(tmp_path / "a.csv", ascii_rows("2018-12-31 16:00", 30))  # 21:00 UTC
    b = write(tmp_path / "b.csv", ascii_rows("2019-01-02 10:00", 30))
    import_files([a, b], data_dir=d)
    return d


# ------------------------------------------------------------------ load_bars


def test_layout_and_schema(two_year_store: Path) -> None:
    p = two_year_store / "bars" / "symbol=EURUSD" / "year=2019" / "bars.parquet"
    assert p.is_file() and p == partition_path("EURUSD", 2019, two_year_store)
    schema = pq.read_schema(p)
    assert schema.names == ["time", "open", "high", "low", "close", "spread", "source"]
    assert str(schema.field("time").type) == "timestamp[ns, tz=UTC]"
    assert available_years(data_dir=two_year_store) == [2018, 2019]


def test_load_bars_frame(two_year_store: Path) -> None:
    df = load_bars("EURUSD", years=[2018, 2019], data_dir=two_year_store)
    assert df.index.name == "time" and str(df.index.dtype) == "datetime64[ns, UTC]"
    assert list(df.columns) == ["open", "high", "low", "close", "source"]
    assert all(df[c].dtype == np.float64 for c in ["open", "high", "low", "close"])
    assert isinstance(df["source"].dtype, pd.CategoricalDtype)
    assert set(df["source"].cat.categories) == {"a.csv", "b.csv"}
    assert df.index.is_unique and df.index.is_monotonic_increasing and len(df) == 60
    assert len(load_bars(years=2019, data_dir=two_year_store)) == 30
    assert len(load_bars(years=range(2018, 2020), data_dir=two_year_store)) == 60
    assert len(load_bars(data_dir=two_year_store)) == 60


def test_load_bars_start_end(two_year_store: Path) -> None:
    df = load_bars(start="2019-01-02 15:10", end="2019-01-02 15:20", data_dir=two_year_store)
    assert len(df) == 10
    assert df.index[0] == pd.Timestamp("2019-01-02 15:10", tz="UTC")
    df = load_bars(
        years=2019, start=pd.Timestamp("2019-01-02 10:25", tz="US/Eastern"), data_dir=two_year_store
    )
    assert len(df) == 5


def test_load_bars_missing_year_message(two_year_store: Path, tmp_path: Path) -> None:
    with pytest.raises(DataError) as exc:
        load_bars(years=[2019, 2021], data_dir=two_year_store)
    msg = str(exc.value)
    assert (
        "no EURUSD bars for 2021" in msg
        and "(have 2018-2019)" in msg
        and "fxdelay data import" in msg
    )
    with pytest.raises(DataError, match="empty"):
        load_bars(data_dir=tmp_path / "nothing")
    with pytest.raises(DataError, match="GBPUSD"):
        load_bars("GBPUSD", data_dir=two_year_store)


def test_load_bars_env_default(two_year_store: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FXDELAY_DATA", str(two_year_store))
    assert available_years() == [2018, 2019]


def test_spread_column_only_when_present(tmp_path: Path) -> None:
    d = tmp_path / "s"
    import_files([write(tmp_path / "a.csv", ascii_rows("2019-01-02 10:00", 5))], data_dir=d)
    rows = ["time,open,high,low,close,spread"]
    rows += [f"2019-01-03 15:0{i}:00,1.1,1.2,1.0,1.1,0.0001" for i in range(3)]
    write(tmp_path / "s.csv", rows)
    from fxdelay.data import CsvOptions

    import_files([tmp_path / "s.csv"], data_dir=d, format="csv", csv_options=CsvOptions(tz="UTC"))
    df = load_bars(data_dir=d)
    assert df["spread"].isna().sum() == 5 and (df["spread"].dropna() == 0.0001).all()
    assert "spread" not in load_bars(end="2019-01-03", data_dir=d).columns


# ------------------------------------------------------------------ conflicts


def test_conflict_with_store_names_both(two_year_store: Path, tmp_path: Path) -> None:
    rows = ascii_rows("2019-01-02 10:10", 3, base=1.2)  # same minutes, other prices
    new = write(tmp_path / "new.csv", rows)
    before = digest(two_year_store)
    with pytest.raises(DataError) as exc:
        import_files([new], data_dir=two_year_store)
    msg = str(exc.value)
    assert "conflicting EURUSD bars for 2019-01-02 15:10 UTC" in msg
    assert "the store (b.csv)" in msg and f"{new} line 1" in msg
    assert digest(two_year_store) == before


def test_conflict_between_two_new_files(tmp_path: Path) -> None:
    a = write(tmp_path / "one.csv", ascii_rows("2019-01-02 10:00", 5))
    b = write(tmp_path / "two.csv", ascii_rows("2019-01-02 10:03", 5, base=1.3))
    with pytest.raises(DataError) as exc:
        import_files([a, b], data_dir=tmp_path / "d")
    msg = str(exc.value)
    assert f"{a} line 4" in msg and f"{b} line 1" in msg
    assert available_years(data_dir=tmp_path / "d") == []


# ------------------------------------------------------------------ atomicity


def test_second_file_failing_leaves_store_unchanged(two_year_store: Path, tmp_path: Path) -> None:
    good = write(tmp_path / "good.csv", ascii_rows("2019-03-04 10:00", 10))
    bad = write(
        tmp_path / "bad.csv", [*ascii_rows("2019-03-05 10:00", 3), "20190305 100300;x;1;1;1;0"]
    )
    before = digest(two_year_store)
    with pytest.raises(DataError, match="bad.csv"):
        import_files([good, bad], data_dir=two_year_store)
    assert digest(two_year_store) == before


def test_failure_during_final_moves_rolls_back(
    two_year_store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # a multi-year import (2018, 2019 changed; 2020 new) that dies on its second move
    f = write(
        tmp_path / "multi.csv",
        ascii_rows("2018-12-31 16:30", 10)
        + ascii_rows("2019-01-02 10:30", 10)
        + ascii_rows("2020-01-02 10:00", 10),
    )
    before = digest(two_year_store)
    real = journal._replace
    calls = []

    def flaky(src: Path, dst: Path) -> None:
        calls.append(dst)
        if len(calls) == 2:
            raise OSError("disk full (simulated)")
        real(src, dst)

    monkeypatch.setattr(journal, "_replace", flaky)
    with pytest.raises(OSError, match="simulated"):
        import_files([f], data_dir=two_year_store)
    assert len(calls) == 2
    assert digest(two_year_store) == before  # byte for byte, no staging or journal left
    assert not list(two_year_store.glob(".staging-*"))
    assert not partition_path("EURUSD", 2020, two_year_store).parent.exists()
    monkeypatch.setattr(journal, "_replace", real)
    r = import_files([f], data_dir=two_year_store)
    assert r.added == {2018: 10, 2019: 10, 2020: 10}


def test_journal_of_killed_import_is_rolled_back(two_year_store: Path, tmp_path: Path) -> None:
    # simulate a process killed after moving the 2019 file aside and placing a new one
    root = two_year_store  # the journal lives at the data dir, paths relative to it
    final = partition_path("EURUSD", 2019, two_year_store)
    before = digest(two_year_store)
    backup = final.with_name(".bars.parquet.dead.bak")
    final.rename(backup)
    final.write_bytes(b"half-new")
    new2020 = partition_path("EURUSD", 2020, two_year_store)
    new2020.parent.mkdir(parents=True)
    new2020.write_bytes(b"new")
    moves = [
        {
            "staged": "x",
            "final": str(final.relative_to(root)),
            "backup": str(backup.relative_to(root)),
            "placed": True,
        },
        {"staged": "y", "final": str(new2020.relative_to(root)), "backup": None, "placed": True},
    ]
    (root / ".journal.json").write_text(json.dumps({"moves": moves}))
    assert available_years(data_dir=two_year_store) == [2018, 2019]  # a reader recovers
    assert not (root / ".journal.json").exists()
    assert digest(two_year_store) == before
    assert not new2020.parent.exists()
    recover(root)  # no journal: nothing to do


def test_committed_journal_is_rolled_forward(two_year_store: Path) -> None:
    # killed after the last move but before cleaning up: keep the new files
    root = two_year_store
    final = partition_path("EURUSD", 2019, two_year_store)
    backup = final.with_name(".bars.parquet.old.bak")
    backup.write_bytes(b"old")
    moves = [
        {
            "staged": "x",
            "final": str(final.relative_to(root)),
            "backup": str(backup.relative_to(root)),
            "placed": True,
        }
    ]
    (root / ".journal.json").write_text(json.dumps({"moves": moves, "committed": True}))
    before = final.read_bytes()
    assert available_years(data_dir=two_year_store) == [2018, 2019]
    assert final.read_bytes() == before and not backup.exists()
    assert not (root / ".journal.json").exists()


def test_failure_while_staging_leaves_store_unchanged(
    two_year_store: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    f = write(
        tmp_path / "m.csv", ascii_rows("2018-12-31 16:30", 10) + ascii_rows("2019-01-02 10:30", 10)
    )
    before = digest(two_year_store)
    real = pq.write_table
    calls = []

    def failing(*args, **kwargs):
        calls.append(1)
        if len(calls) == 2:
            raise OSError("no space left (simulated)")
        return real(*args, **kwargs)

    monkeypatch.setattr(store_importer.pq, "write_table", failing)
    with pytest.raises(OSError, match="simulated"):
        import_files([f], data_dir=two_year_store)
    assert digest(two_year_store) == before
    assert not list(two_year_store.glob(".staging-*"))


def test_concurrent_import_is_refused(two_year_store: Path, tmp_path: Path) -> None:
    import fcntl

    root = two_year_store
    f = write(tmp_path / "c.csv", ascii_rows("2019-03-04 10:00", 3))
    with open(root / ".lock", "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        with pytest.raises(DataError, match="another import"):
            import_files([f], data_dir=two_year_store)


def test_load_bars_columns(two_year_store: Path) -> None:
    idx_only = load_bars(years=2019, data_dir=two_year_store, columns=[])
    assert list(idx_only.columns) == [] and len(idx_only) == 30
    df = load_bars(years=2019, data_dir=two_year_store, columns=["close", "spread"])
    assert list(df.columns) == ["close", "spread"] and df["spread"].isna().all()
    with pytest.raises(DataError, match="unknown column"):
        load_bars(data_dir=two_year_store, columns=["volume"])


def test_start_end_reach_beyond_stored_years(two_year_store: Path) -> None:
    # context days before/after the stored years are fine; a window with no stored year is not
    df = load_bars(start="2018-12-28", end="2020-01-04", data_dir=two_year_store)
    assert len(df) == 60
    with pytest.raises(DataError, match="no EURUSD bars between"):
        load_bars(start="2021-01-01", end="2021-02-01", data_dir=two_year_store)
    with pytest.raises(DataError, match="before start"):
        load_bars(start="2019-02-01", end="2019-01-01", data_dir=two_year_store)

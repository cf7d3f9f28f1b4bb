"""Shared pytest fixtures. Each section has an owner; keep sections separate."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from fxdelay.common.threads import passive_openmp

passive_openmp()  # before any test module imports XGBoost or torch (and inherited by
# the subprocesses and notebook kernels the tests start)

# =====================================================================================
# Section: real EUR-USD data and the market-data store (owner: fxdelay.data)
#
# The real HistData bars live outside the repository, in ../shared (never committed).
# Tests that need them use these fixtures; without ../shared they are skipped, except
# on CI (CI=true), where a missing ../shared is a failure.
#
#   eurusd_raw          Path of ../shared/data/eurusd/raw (session).
#   eurusd_store        Data dir of a store holding the full 2016-2019 EURUSD series,
#                       imported once per session (about 8 s). Read-only: pass it as
#                       ``data_dir=`` to fxdelay.data.load_bars / store_info, or as
#                       --data-dir / $FXDELAY_DATA to the CLI. Do not write to it.
#   eurusd_store_copy   A private copy of that store (function scope) a test may change.
#   eurusd_ticks        Path of ../shared/data/eurusd/ticks/dukascopy (two days of real
#                       Dukascopy .bi5 ticks and candles, 2019-02-04/05), or skip.
#   tick_store          Data dir of a store holding only those two days (ticks and the
#                       feed's minute candles as bars), imported once (about 1 s).
#
# ``series_paths(raw)`` lists the inputs of the series import (the EMM prepared folder,
# the FFML yearly zips and the HistData monthly files), the same as the documented
# `fxdelay data import` command.
#
# Two environment variables serve runs from another folder (mutation testing runs the
# tests from a copy of the tree under ./mutants, where ../shared is not beside it):
#   FXDELAY_SHARED       the shared folder, instead of the one beside the repository;
#   FXDELAY_TEST_STORE   a store already holding this import (the mutation script
#                        imports it once), used read-only instead of importing per session.
# =====================================================================================

SHARED = (
    Path(os.environ["FXDELAY_SHARED"])
    if os.environ.get("FXDELAY_SHARED")
    else Path(__file__).resolve().parents[1].parent / "shared"
)
EURUSD_RAW = SHARED / "data" / "eurusd" / "raw"
EURUSD_TICKS = SHARED / "data" / "eurusd" / "ticks" / "dukascopy"
TICK_COUNT = 266_219  # ticks in EURUSD_TICKS (its SOURCES.md)
# distinct bars per UTC year of the 2016-2019 series (raw/SOURCES.md)
EURUSD_YEAR_BARS = {2016: 372_679, 2017: 371_635, 2018: 372_607, 2019: 372_470}

SERIES_DIRS = (
    "rleydev__euro-macromechanica-backtest-data/prepared",
    "shengsheng555__FFML",
    "Kismuz__btgym",
    "DanySK__Student-Project-OOP15-Georgiev-Kentpayeva-Tono-TradingSimulator",
    "illesattila13__funWithEvolutionComputing",
    "Marc-Velay__wp_velay_baker",
)


def require_shared(path: Path | None = None) -> Path:
    """The raw EUR-USD folder (or ``path``), or skip (fail on CI) when ../shared is absent."""
    path = EURUSD_RAW if path is None else path
    if not path.is_dir():
        msg = (
            f"../shared (real EUR-USD data) is absent: expected {path}; "
            "the data tests need the research data beside the repository"
        )
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return path


def series_paths(raw: Path) -> list[Path]:
    return [raw / d for d in SERIES_DIRS]


@pytest.fixture(scope="session")
def eurusd_raw() -> Path:
    return require_shared()


@pytest.fixture(scope="session")
def eurusd_store(eurusd_raw: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fxdelay.data import import_files

    prebuilt = os.environ.get("FXDELAY_TEST_STORE")
    if prebuilt:
        from fxdelay.data import available_years

        if available_years("EURUSD", data_dir=prebuilt) != sorted(EURUSD_YEAR_BARS):
            pytest.fail(f"FXDELAY_TEST_STORE={prebuilt} does not hold the EURUSD 2016-2019 import")
        return Path(prebuilt)
    data_dir = tmp_path_factory.mktemp("eurusd_store")
    import_files(series_paths(eurusd_raw), symbol="EURUSD", data_dir=data_dir)
    return data_dir


@pytest.fixture
def eurusd_store_copy(eurusd_store: Path, tmp_path: Path) -> Path:
    dest = tmp_path / "store"
    shutil.copytree(eurusd_store, dest)
    return dest


@pytest.fixture(scope="session")
def eurusd_ticks() -> Path:
    return require_shared(EURUSD_TICKS)


@pytest.fixture(scope="session")
def tick_store(eurusd_ticks: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from fxdelay.data import import_files

    data_dir = tmp_path_factory.mktemp("tick_store")
    import_files([eurusd_ticks], symbol="EURUSD", data_dir=data_dir)
    return data_dir


# ============================ end of section fxdelay.data ============================


# =====================================================================================
# Section: the five other major pairs (owner: fxdelay.studies.pairs)
#
# ../shared/data/fx-majors/raw holds HistData M1 bid bars of GBP-USD, USD-JPY, USD-CHF,
# AUD-USD and USD-CAD for 2017-2019 (its SOURCES.md), never committed.
#
#   majors_raw          Path of ../shared/data/fx-majors/raw, or skip (fail on CI).
#   majors_files(raw, pair)  the three yearly files of ``pair`` (e.g. "USDJPY").
#   pairs_store         Data dir of a store holding the EURUSD 2016-2019 series and the
#                       USDJPY 2017-2019 files (a copy of eurusd_store plus one import,
#                       once per session). Read-only.
# =====================================================================================

MAJORS_RAW = SHARED / "data" / "fx-majors" / "raw"


def majors_files(raw: Path, pair: str) -> list[Path]:
    low = pair.lower()
    return [
        raw
        / "parrondo__deeptrading"
        / "data"
        / "raw"
        / low
        / f"HISTDATA_COM_ASCII_{pair}_M1_2017.zip",
        raw / "shengsheng555__FFML" / f"HISTDATA_COM_ASCII_{pair}_M12018.zip",
        raw / "shengsheng555__FFML" / f"HISTDATA_COM_ASCII_{pair}_M12019.zip",
    ]


@pytest.fixture(scope="session")
def majors_raw() -> Path:
    return require_shared(MAJORS_RAW)


@pytest.fixture(scope="session")
def pairs_store(
    eurusd_store: Path, majors_raw: Path, tmp_path_factory: pytest.TempPathFactory
) -> Path:
    from fxdelay.data import import_files

    data_dir = tmp_path_factory.mktemp("pairs_store") / "store"
    shutil.copytree(eurusd_store, data_dir)
    import_files(majors_files(majors_raw, "USDJPY"), symbol="USDJPY", data_dir=data_dir)
    return data_dir


# ======================= end of section fxdelay.studies.pairs ========================

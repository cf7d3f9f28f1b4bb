"""The symbol table (fxdelay.data.symbols): each pair's pip, quote precision, default
spread and plausible range, and what uses them: features and spreads in the pair's own
pips, EUR-USD exactly as before, an unknown pair refused in one sentence."""

from __future__ import annotations

import hashlib
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame

from fxdelay.cli.main import main
from fxdelay.common.errors import ConfigError
from fxdelay.data.symbols import (
    SYMBOLS,
    SymbolSpec,
    register_symbol,
    symbol_spec,
    unregister_symbol,
)
from fxdelay.market import MarketConfig, build_market
from fxdelay.pipeline import RunConfig

# --------------------------------------------------------------------------- the table


@pytest.mark.parametrize(
    "symbol, pip, decimals, spread",
    [
        ("EURUSD", 1e-4, 5, 1e-5),
        ("GBPUSD", 1e-4, 5, 1e-5),
        ("AUDUSD", 1e-4, 5, 1e-5),
        ("USDCHF", 1e-4, 5, 1e-5),
        ("USDCAD", 1e-4, 5, 1e-5),
        ("USDJPY", 1e-2, 3, 1e-3),
    ],
)
def test_each_pair_has_its_pip_precision_and_default_spread(symbol, pip, decimals, spread):
    spec = symbol_spec(symbol)
    assert (spec.pip, spec.decimals, spec.point) == (pip, decimals, 10.0**-decimals)
    cfg = MarketConfig(symbol=symbol)
    assert cfg.pip == pip and cfg.spread == spread  # 0.1 pip of its own pip, in price units
    assert spec.spread_pips == 0.1 and spec.price(0.1) == spread


@pytest.mark.parametrize(
    "symbol, inside, outside",
    [
        ("EURUSD", 1.1, 109.6),  # the 2019 levels of EUR-USD and of USD-JPY
        ("USDJPY", 109.6, 1.1),
        ("GBPUSD", 1.27, 109.6),
        ("AUDUSD", 0.70, 1.27),
        ("USDCHF", 0.99, 109.6),
        ("USDCAD", 1.33, 109.6),
    ],
)
def test_plausible_ranges_hold_the_pair_and_refuse_another(symbol, inside, outside):
    spec = symbol_spec(symbol)
    assert not spec.outside(inside, inside)
    assert spec.outside(outside, outside)


@pytest.mark.parametrize("name", ["eurusd", "EUR/USD", "eur-usd"])
def test_a_symbol_reads_the_way_traders_write_it(name):
    assert symbol_spec(name).name == "EURUSD"
    assert MarketConfig(symbol=name).symbol == "EURUSD"


@pytest.mark.parametrize("build", [symbol_spec, lambda s: MarketConfig(symbol=s)])
def test_unknown_symbol_is_one_sentence(build):
    with pytest.raises(
        ConfigError, match=r"^unknown symbol 'EURXYZ': the symbol table knows EURUSD, "
    ) as e:
        build("EURXYZ")
    assert "\n" not in str(e.value)


def test_unknown_symbol_on_the_command_line_exits_2(tmp_path, capsys):
    argv = ["backtest", "--year", "2019", "--symbol", "NZDUSD", "--reports-dir", str(tmp_path)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown symbol 'NZDUSD'" in err
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("source", ["histdata", "dukascopy"])
def test_unknown_symbol_is_refused_before_a_download(source, tmp_path, capsys):
    """Nothing is fetched (the base URL is a closed port) and nothing written."""
    argv = ["data", "download", "--source", source, "--symbol", "EURXYZ"]
    argv += ["--start", "2019-02-04", "--end", "2019-02-05", "--years", "2019"]
    argv += ["--base-url", "http://127.0.0.1:9", "--data-dir", str(tmp_path / "store")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown symbol 'EURXYZ'" in err
    assert not (tmp_path / "store").exists()


def test_register_and_unregister_a_pair():
    spec = SymbolSpec("NZDUSD", 1e-4, 5, 0.2, (0.35, 1.0), "NZD-USD")
    register_symbol(spec)
    try:
        assert MarketConfig(symbol="NZDUSD").spread == 2e-5
        with pytest.raises(ConfigError, match="^symbol 'NZDUSD' is already registered$"):
            register_symbol(spec)
    finally:
        unregister_symbol("NZDUSD")
    assert "NZDUSD" not in SYMBOLS
    with pytest.raises(ConfigError, match="is the default and cannot be removed"):
        unregister_symbol("EURUSD")


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"pip": 0.0}, "a pip must be a positive price"),
        ({"price_range": (2.0, 1.0)}, "the plausible range needs 0 < low < high"),
        ({"spread_pips": -1.0}, "the default spread must be >= 0 pips"),
        ({"name": "eur usd"}, "must be upper-case letters and digits"),
    ],
)
def test_bad_symbol_specs_are_refused(kw, message):
    args = {"name": "XXXYYY", "pip": 1e-4, "decimals": 5, "spread_pips": 0.1}
    with pytest.raises(ConfigError, match=message):
        SymbolSpec(**{**args, "price_range": (0.5, 2.0), **kw})


# --------------------------------------------------------------------------- spreads


def test_a_spread_moved_to_another_pair_keeps_its_pips():
    eur = MarketConfig(spread=3e-5)  # 0.3 pip
    jpy = eur.with_symbol("USDJPY")
    assert (jpy.symbol, jpy.spread) == ("USDJPY", 0.003)
    assert jpy.with_symbol("EURUSD") == eur
    assert MarketConfig(spread="data").with_symbol("USDJPY").spread == "data"


@pytest.mark.parametrize(
    "extra, symbol, spread",
    [
        ([], "EURUSD", 1e-5),
        ([], "USDJPY", 1e-3),
        (["--spread", "0.001"], "USDJPY", 1e-3),  # price units, as before
        (["--spread", "2e-5"], "EURUSD", 2e-5),
        (["--spread-pips", "0.3"], "EURUSD", 3e-5),
        (["--spread-pips", "0.3"], "USDJPY", 3e-3),
        (["--spread", "data"], "USDJPY", "data"),
    ],
)
def test_spread_options_per_pair(extra, symbol, spread):
    import argparse

    from fxdelay.cli.common import add_run_options, run_config_from_args

    p = argparse.ArgumentParser()
    add_run_options(p)
    cfg = run_config_from_args(p.parse_args(["--symbol", symbol, *extra]))
    assert cfg.market.spread == spread


def test_spread_and_spread_pips_are_exclusive(capsys):
    import argparse

    from fxdelay.cli.common import add_run_options

    p = argparse.ArgumentParser()
    add_run_options(p)
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--spread", "1e-5", "--spread-pips", "0.1"])
    assert e.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


def test_the_spread_table_counts_in_the_pairs_pips():
    from fxdelay.studies.spreads import spread_config

    jpy = RunConfig(market=MarketConfig(symbol="USDJPY"))
    assert spread_config(jpy, 0.3).market.spread == 0.003
    assert spread_config(RunConfig(), 0.3).market.spread == 3e-5


# --------------------------------------------------------------------------- features

# USD-JPY closes from 06:55, three decimals (one pip = 0.01); each bar opens at the
# previous close. The one-minute changes of the known price (the last close), in pips:
# 06:56 +1.2, 06:57 -2.1, 06:58 +6.4, 06:59 -0.5, 07:00 +3.1, 07:01 -4.1.
JPY_CLOSES = [109.650, 109.662, 109.641, 109.705, 109.700, 109.731, 109.690, 109.690]


def _jpy_market(**kw):
    closes = np.array(JPY_CLOSES + [109.690] * 6)
    opens = np.concatenate([[109.650], closes[:-1]])
    cfg = MarketConfig(
        symbol="USDJPY",
        session_start="07:00",
        session_end="07:03",
        window=3,
        state="lags+returns",
        returns_minutes=(1, 3),
        **kw,
    )
    return build_market(cfg, bars=bars_frame(opens, closes))


def test_usdjpy_features_are_in_its_own_pips():
    """Decision j at 07:00 + j knows the close of the bar that ends there (06:59 + j):
    07:00 knows 109.700, the lags (oldest first) are 06:57 -2.1, 06:58 +6.4, 06:59 -0.5,
    the 1-min return -0.5 and the 3-min return 109.700 - 109.662 = +3.8 pips; 07:01 knows
    109.731: lags +6.4, -0.5, +3.1, returns +3.1 and 109.731 - 109.641 = +9.0; 07:02 knows
    109.690: lags -0.5, +3.1, -4.1, returns -4.1 and 109.690 - 109.705 = -1.5. In EUR-USD
    pips (1e-4) every one of these would be 100 times larger."""
    m = _jpy_market()
    assert m.feature_names() == ["dp_3", "dp_2", "dp_1", "ret_1m", "ret_3m", "hour"]
    want = [
        [-2.1, 6.4, -0.5, -0.5, 3.8, 7.0],
        [6.4, -0.5, 3.1, 3.1, 9.0, 7 + 1 / 60],
        [-0.5, 3.1, -4.1, -4.1, -1.5, 7 + 2 / 60],
    ]
    np.testing.assert_allclose(m.agent_features()[0], want, atol=1e-4)


def test_usdjpy_costs_are_its_default_spread():
    """The default spread is 0.1 USD-JPY pip = 0.001 yen: the half-spread cost of a unit
    of position at 109.7 is 0.0005 / mid."""
    m = _jpy_market()
    np.testing.assert_array_equal(m.fill_spread(), np.full((1, 4), 0.001))
    _, cost = m.returns_and_costs(0.0)
    np.testing.assert_allclose(cost, 0.0005 / m.fill_mid(0.0), rtol=1e-12)


# --------------------------------------------------------------------------- EUR-USD unchanged


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


@pytest.mark.parametrize(
    "state, expected",
    [("returns", "4730c9ade4e2a28c"), ("lags", "d3173c7f9b07b4d3")],
)
def test_eurusd_features_and_rewards_are_unchanged(eurusd_store: Path, state, expected):
    """The agent's and the undelayed features, the returns and the costs of January 2019
    (22 sessions) hash as they did before the symbol table (computed on main at
    87bb80a): EUR-USD's pip and default spread are the old constants, to the byte."""
    from fxdelay.data import load_bars

    jan = load_bars(
        "EURUSD",
        start=pd.Timestamp("2019-01-01", tz="UTC"),
        end=pd.Timestamp("2019-02-01", tz="UTC"),
        data_dir=eurusd_store,
    )
    m = build_market(MarketConfig(state=state), bars=jan)
    assert m.n_days == 22
    arrays = (m.agent_features(), m.undelayed_features(), *m.returns_and_costs())
    assert _digest(*arrays, *m.returns_and_costs(0.0)) == expected


def test_eurusd_calibrated_fill_model_is_unchanged(tick_store: Path):
    """The calibrated model's coefficients (fitted in the pair's pips) on the two tick
    days, as before the symbol table (main at 87bb80a)."""
    m = build_market(MarketConfig(price_model="calibrated"), 2019, data_dir=tick_store)
    assert _digest(m.price_model.coef) == "5e8e62ea422599c0"


def test_eurusd_stage_folders_are_unchanged():
    """The product's and the paper's EUR-USD stage folders (the cache keys) are the ones
    they were before the symbol table: the resolved default spread is the old 1e-5."""
    from fxdelay.learning.delayed_fqi import delayed_fqi_config

    r = RunConfig()
    assert r.expert.folder_name() == "expert-d3adb04dbd14"
    assert r.dida_run(0).folder(Path("R")).parent.name == "dida-0120653aff66"
    assert r.dida_run(0, 0.0).folder(Path("R")).parent.name == "dida-3b4f856689b9"
    assert delayed_fqi_config(r.expert, 10.0).folder_name() == "delayed-fqi-e0c858eee3ef"
    assert RunConfig.paper().expert.folder_name() == "expert-0f3e057277a3"
    jpy = RunConfig(market=MarketConfig(symbol="USDJPY"))
    assert jpy.expert.folder_name() != r.expert.folder_name()


# --------------------------------------------------------------------------- the importer

EUR_ROWS = "20190102 100000;1.146000;1.146200;1.145900;1.146100;0\n20190102 100100;1.146100;1.146300;1.146000;1.146200;0\n"
JPY_LATER = "20190102 110000;108.646;108.662;108.590;108.610;0\n"
JPY_ROWS = "20190102 100000;108.646;108.662;108.590;108.610;0\n20190102 100100;108.610;108.630;108.600;108.620;0\n"


def _snapshot(store: Path) -> dict[str, bytes]:
    """Every file of a store (the journal's lock file aside) and its bytes."""
    return {
        str(p.relative_to(store)): p.read_bytes()
        for p in sorted(store.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


@pytest.fixture
def eur_store(tmp_path: Path) -> Path:
    """A store holding two EUR-USD bars, to show that a refused import leaves it as it was."""
    from fxdelay.data import import_files

    good = tmp_path / "eur.csv"
    good.write_text(EUR_ROWS)
    import_files([good], data_dir=tmp_path / "store")
    return tmp_path / "store"


def test_import_by_name_puts_each_file_in_its_pair(majors_raw: Path, tmp_path, capsys):
    """One command, no --symbol, both HistData naming patterns: USD-JPY's 2019 zip
    (``..._M12019.zip``) and GBP-USD's 2017 zip (``..._M1_2017.zip``) go into their own
    symbols, every minute of each (SOURCES.md's counts), EURUSD untouched."""
    from conftest import majors_files

    from fxdelay.data import available_years, load_bars

    jpy = majors_files(majors_raw, "USDJPY")[2]
    gbp = majors_files(majors_raw, "GBPUSD")[0]
    store = tmp_path / "store"
    assert main(["data", "import", str(jpy), str(gbp), "--data-dir", str(store), "--quiet"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert [re.search(r"/ \((\w+)\): ", line)[1] for line in out] == ["GBPUSD", "USDJPY"]
    assert available_years("USDJPY", data_dir=store) == [2019]
    assert available_years("GBPUSD", data_dir=store) == [2017]
    assert available_years("EURUSD", data_dir=store) == []
    bars = {s: load_bars(s, data_dir=store) for s in ("USDJPY", "GBPUSD")}
    # SOURCES.md's rows; USD-JPY 2019's hold 60 identical repeats, kept once
    assert (len(bars["USDJPY"]), len(bars["GBPUSD"])) == (372_585 - 60, 371_204)
    assert bars["USDJPY"]["close"].between(100, 120).all()  # yen prices in the yen pair
    assert bars["GBPUSD"]["close"].between(1.1, 1.5).all()
    assert bars["USDJPY"].index[0] == pd.Timestamp("2019-01-01 22:00", tz="UTC")  # EST + 5 h


def _jpy_csv(majors_raw: Path, folder: Path, name: str, rows: int = 2000) -> Path:
    """The first ``rows`` minutes of the real USD-JPY 2019 file, under a name that says
    no pair (so only its prices can tell)."""
    import zipfile

    from conftest import majors_files

    with zipfile.ZipFile(majors_files(majors_raw, "USDJPY")[2]) as z:
        text = z.read("DAT_ASCII_USDJPY_M1_2019.csv").decode()
    path = folder / name
    path.write_text("".join(text.splitlines(keepends=True)[:rows]))
    return path


@pytest.mark.parametrize("symbol", [["--symbol", "EURUSD"], []])
def test_usdjpy_file_forced_into_eurusd_is_refused(majors_raw, eur_store, tmp_path, capsys, symbol):
    """Real USD-JPY bars (108-110) in a file whose name says no pair, imported as EURUSD
    (explicitly, or by default): one sentence naming the file and EUR-USD's range, exit
    2, the store byte for byte as it was."""
    before = _snapshot(eur_store)
    path = _jpy_csv(majors_raw, tmp_path, "bars_2019.csv")
    assert main(["data", "import", str(path), "--data-dir", str(eur_store), *symbol]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"{path}: its prices run from " in err
    assert "outside EURUSD's plausible range 0.75-1.7 (the symbol table)" in err
    assert "nothing was imported" in err
    assert _snapshot(eur_store) == before


def test_the_same_file_imports_as_usdjpy(majors_raw, tmp_path):
    from fxdelay.data import import_files

    path = _jpy_csv(majors_raw, tmp_path, "bars_2019.csv")
    r = import_files([path], symbol="usdjpy", data_dir=tmp_path / "store")
    assert r.symbol == "USDJPY" and r.total == {2019: 2000}


def test_a_file_named_for_another_pair_is_refused_under_an_explicit_symbol(
    majors_raw, eur_store, capsys
):
    from conftest import majors_files

    before = _snapshot(eur_store)
    jpy = majors_files(majors_raw, "USDJPY")[1]
    assert (
        main(["data", "import", str(jpy), "--symbol", "EURUSD", "--data-dir", str(eur_store)]) == 2
    )
    err = capsys.readouterr().err
    assert "the file says USDJPY but the import is for EURUSD; pass --symbol USDJPY" in err
    assert err.count("\n") == 1 and _snapshot(eur_store) == before


def _zip(path: Path, member: str, text: str) -> Path:
    import zipfile

    with zipfile.ZipFile(path, "w") as z:
        z.writestr(member, text)
    return path


@pytest.mark.parametrize(
    "make, message",
    [
        (  # a zip named for one pair holding another's file
            lambda d: _zip(
                d / "HISTDATA_COM_ASCII_GBPUSD_M12019.zip", "DAT_ASCII_EURUSD_M1_2019.csv", EUR_ROWS
            ),
            "its names say both EURUSD and GBPUSD",
        ),
        (  # one file whose rows are two pairs' prices
            lambda d: _write(
                d / "DAT_ASCII_EURUSD_M1_2019.csv",
                EUR_ROWS + JPY_LATER,
            ),
            "outside EURUSD's plausible range",
        ),
        (  # a zip holding two pairs' files
            lambda d: _zip2(d / "pairs.zip"),
            "expected exactly one .csv inside the zip, found 2",
        ),
        (  # a pair the table does not know
            lambda d: _write(d / "DAT_ASCII_EURGBP_M1_2019.csv", EUR_ROWS),
            "its name says EURGBP, a pair the symbol table does not know",
        ),
    ],
)
def test_mixed_or_unknown_pairs_refuse_the_whole_import(make, message, eur_store, tmp_path, capsys):
    """Beside a good USD-JPY file: the import by name refuses in one sentence and writes
    nothing for any pair."""
    from fxdelay.data import available_years

    good = _write(tmp_path / "DAT_ASCII_USDJPY_M1_201901.csv", JPY_ROWS)
    before = _snapshot(eur_store)
    bad = make(tmp_path)
    assert main(["data", "import", str(good), str(bad), "--data-dir", str(eur_store)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and str(bad) in err
    assert _snapshot(eur_store) == before
    assert available_years("USDJPY", data_dir=eur_store) == []


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _zip2(path: Path) -> Path:
    import zipfile

    with zipfile.ZipFile(path, "w") as z:
        z.writestr("DAT_ASCII_EURUSD_M1_2019.csv", EUR_ROWS)
        z.writestr("DAT_ASCII_USDJPY_M1_2019.csv", JPY_ROWS)
    return path


def test_ticks_outside_their_pairs_range_are_refused(eurusd_ticks, tmp_path):
    """Real Dukascopy EUR-USD ticks (about 1.14) in the folder of a pair registered for
    the test, EUR-SEK (about 10): decoded with its point they lie far outside its range,
    and nothing is written. (Into USD-JPY they would read 114, Dukascopy's point
    scaling them with the pair, which is why the test needs a pair priced otherwise.)"""
    import shutil

    from fxdelay.common.errors import DataError
    from fxdelay.data import import_by_name

    shutil.copytree(eurusd_ticks / "EURUSD", tmp_path / "raw" / "EURSEK")
    register_symbol(SymbolSpec("EURSEK", 1e-4, 5, 0.1, (8.0, 12.5), "EUR-SEK"))
    try:
        with pytest.raises(
            DataError, match=r"outside EURSEK's plausible range 8-12.5 \(the symbol table\)"
        ):
            import_by_name([tmp_path / "raw"], data_dir=tmp_path / "store")
    finally:
        unregister_symbol("EURSEK")
    assert not (tmp_path / "store" / "ticks").exists()
    assert not (tmp_path / "store" / "bars").exists()


# --------------------------------------------------------------------------- models per pair

CHANGES = [0, 1.2, -2.1, 6.4, -0.5, 3.1, -4.1, 0, 2.0, -1.0, 0.5, 0, 0, 0, 0]  # pips


def _pair_market(symbol: str, day: str = "2019-01-02", state: str = "lags"):
    """One 07:00-07:05 session of the same moves in pips on ``symbol`` (EUR-USD near
    1.1, USD-JPY near 109.7): the same state, each in its own pair's pips."""
    base = {"EURUSD": 1.1, "USDJPY": 109.7}[symbol]
    closes = base + np.cumsum(CHANGES) * symbol_spec(symbol).pip
    opens = np.concatenate([[closes[0]], closes[:-1]])
    cfg = MarketConfig(
        symbol=symbol, session_start="07:00", session_end="07:05", window=3, state=state
    )
    return build_market(cfg, bars=bars_frame(opens, closes, start=f"{day} 06:55"))


@pytest.fixture
def eur_models(tmp_path):
    """An FQI expert and a one-iteration DIDA run, both really trained (in well under a
    second) on a EUR-USD session, saved under ``tmp_path``."""
    from market_helpers import exact_xgb

    from fxdelay.learning.dida import DIDAConfig, ExtraTreesParams
    from fxdelay.learning.dida_run import DIDARunConfig, train_dida_run
    from fxdelay.learning.expert import ExpertConfig, train_expert
    from fxdelay.learning.fqi import FQIConfig

    train, val = _pair_market("EURUSD"), _pair_market("EURUSD", "2018-01-02")
    cfg = ExpertConfig(
        market=train.config,
        fqi=FQIConfig(iterations=1, xgb=exact_xgb(1, 2)),
        train_years=(2019,),
        validation_year=2018,
    )
    expert = train_expert(cfg, 0, train, val, tmp_path)
    trees = ExtraTreesParams(n_estimators=1, max_samples=None, threads=1)
    run_cfg = DIDARunConfig(cfg, DIDAConfig(iterations=1, params=trees), 10.0, 0)
    run = train_dida_run(run_cfg, expert, train, val, [], tmp_path)
    return expert, run


def _on_jpy(config):
    """The same configuration on USD-JPY (its spread kept in pips)."""
    import dataclasses

    from fxdelay.learning.dida_run import DIDARunConfig

    if isinstance(config, DIDARunConfig):
        return dataclasses.replace(config, expert=_on_jpy(config.expert))
    return dataclasses.replace(config, market=config.market.with_symbol("USDJPY"))


EXPERT_REFUSED = (
    "was trained on EURUSD and cannot act on USDJPY: its state is EURUSD's price changes "
    "in EURUSD's pips; train one on USDJPY"
)


def test_an_expert_trained_on_one_pair_is_refused_for_another(eur_models, tmp_path):
    """In memory (its tables on a USD-JPY market), from disk (its folder where a USD-JPY
    expert would be, through the stage cache) and as a training input: one sentence."""
    import shutil

    from fxdelay.common.errors import ModelError
    from fxdelay.learning.expert import expert_dir, load_expert, train_expert
    from fxdelay.pipeline import Pipeline

    expert, _ = eur_models
    jpy = _pair_market("USDJPY")
    assert expert.table(_pair_market("EURUSD")).shape == (1, 5, 3)
    for act in (expert.table, expert.label_table):
        with pytest.raises(ModelError, match=f"^the expert of seed 0 {EXPERT_REFUSED}$"):
            act(jpy)
    jpy_cfg = _on_jpy(expert.config)
    folder = expert_dir(tmp_path / "jpy", jpy_cfg, 0)
    shutil.copytree(expert_dir(tmp_path, expert.config, 0), folder)
    with pytest.raises(ModelError, match=f"^the expert in {folder} {EXPERT_REFUSED}$"):
        load_expert(folder, expect=jpy_cfg)
    run = RunConfig(
        market=jpy_cfg.market,
        fqi=jpy_cfg.fqi,
        train_years=jpy_cfg.train_years,
        validation_year=jpy_cfg.validation_year,
        seeds=(0,),
    )
    with pytest.raises(ModelError, match=f"^the expert in {folder} {EXPERT_REFUSED}$"):
        Pipeline(run, tmp_path / "no-store", tmp_path / "jpy").expert(0, train_missing=False)
    with pytest.raises(ModelError, match=f"^an expert for EURUSD {EXPERT_REFUSED}$"):
        train_expert(expert.config, 1, jpy, jpy, tmp_path)


def test_a_dida_run_trained_on_one_pair_is_refused_for_another(eur_models, tmp_path):
    import shutil

    from fxdelay.common.errors import ModelError
    from fxdelay.learning.dida_run import read_dida_run, train_dida_run

    expert, run = eur_models
    jpy = _pair_market("USDJPY")
    assert run.action_table(2020, market=lambda: _pair_market("EURUSD")).shape == (1, 5, 3)
    with pytest.raises(ModelError, match=f"^the DIDA run in {run.folder} {EXPERT_REFUSED}$"):
        run.action_table(2020, market=lambda: jpy)
    jpy_cfg = _on_jpy(run.config)
    folder = jpy_cfg.folder(tmp_path / "jpy")
    shutil.copytree(run.folder, folder)
    with pytest.raises(ModelError, match=f"^the DIDA run in {folder} {EXPERT_REFUSED}$"):
        read_dida_run(jpy_cfg, folder)
    with pytest.raises(ModelError, match=f"^a DIDA run for EURUSD {EXPERT_REFUSED}$"):
        train_dida_run(run.config, expert, jpy, jpy, [], tmp_path / "again")


def test_manifests_record_the_state_definition(eur_models):
    import json

    from fxdelay.learning.expert import expert_dir

    expert, run = eur_models
    want = {"symbol": "EURUSD", "pip": 1e-4, "state": "lags", "window": 3}
    for folder in (expert_dir(run.folder.parents[2], expert.config, 0), run.folder):
        state = json.loads((folder / "manifest.json").read_text())["state"]
        assert {k: state[k] for k in want} == want


def test_a_model_whose_pip_the_table_no_longer_gives_is_refused(eur_models):
    """A pair whose table entry changed (here a plug-in re-registering EURUSD with
    another pip) makes every saved model of it unusable, in one sentence."""
    import dataclasses

    from fxdelay.common.errors import ModelError
    from fxdelay.learning.expert import expert_dir, load_expert
    from fxdelay.market.config import refuse_other_pair

    expert, run = eur_models
    folder = expert_dir(run.folder.parents[2], expert.config, 0)
    old = SYMBOLS["EURUSD"]
    SYMBOLS["EURUSD"] = dataclasses.replace(old, pip=1e-5)
    try:
        with pytest.raises(
            ModelError,
            match=r"learnt EURUSD's state with a pip of 0.0001, but the symbol table now "
            r"gives 1e-05; train it again$",
        ):
            load_expert(folder, expect=expert.config)
    finally:
        SYMBOLS["EURUSD"] = old
    refuse_other_pair("x", {}, expert.config.market)  # nothing recorded: nothing to refuse

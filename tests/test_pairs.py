"""The cross-pair table (``fxdelay backtest --year 2019 --symbols ...``) on real bars of
two pairs, in a cheap configuration (one hour a day, three FQI and DIDA iterations,
one seed, the XGBoost imitator): the right rows, years and columns, the year report's
own numbers for each pair, and one sentence for a pair it cannot run."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from fxdelay.cli.main import main
from fxdelay.common.errors import ConfigError
from fxdelay.pipeline import RunConfig
from fxdelay.studies.pairs import PairsRequest, pair_config

CHEAP = [
    "--session",
    "07:00-08:00",
    "--fqi-iterations",
    "3",
    "--dida-iterations",
    "3",
    "--seeds",
    "0",
    "--imitator",
    "xgboost",
    "--no-decompose",
    "--resamples",
    "199",
    "--threads",
    "1",
]


def _stores(data: Path, root: Path) -> list[str]:
    return ["--data-dir", str(data), "--reports-dir", str(root)]


@pytest.fixture(scope="module")
def pairs_run(pairs_store: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("pairs_reports")
    args = ["backtest", "--year", "2019", "--symbols", "EURUSD", "usd/jpy"]
    assert main([*args, *_stores(pairs_store, root), *CHEAP]) == 0
    return root


def test_table_has_each_pair_on_its_own_years(pairs_run: Path) -> None:
    out = pairs_run / "pairs_2019"
    table = pd.read_csv(out / "pairs.csv", dtype={"train_years": str})
    assert list(table["symbol"]) == ["EURUSD", "USDJPY"]
    # EUR-USD has the default 2016-2017; USD-JPY's files start in 2017
    assert list(table["train_years"]) == ["2016 2017", "2017"]
    assert set(table["validation_year"]) == {2018} and set(table["test_year"]) == {2019}
    # the default 0.1 pip in each pair's own pips (symbol table): 0.001 yen on USD-JPY
    assert list(table["spread"]) == pytest.approx([1e-5, 1e-3])
    for kind in ("expert", "naive", "dida", "dfqi"):
        for col in ("return_pct", "ci_low", "ci_high", "trades_per_day"):
            assert table[f"{kind}_{col}"].notna().all(), (kind, col)
    assert (table["delay_cost_ci_low"] <= table["delay_cost"]).all()
    assert (table["delay_cost"] <= table["delay_cost_ci_high"]).all()
    detectable = (table["delay_cost_ci_low"] > 0) | (table["delay_cost_ci_high"] < 0)
    assert list(table["delay_cost_detectable"]) == list(detectable)
    # the naive expert plays the expert's actions later: as many trades
    assert (table["naive_trades_per_day"] == table["expert_trades_per_day"]).all()
    for sym in ("EURUSD", "USDJPY"):
        assert (out / sym / "stats.csv").is_file() and (out / sym / "daily_returns.csv").is_file()
    assert (out / "delay_cost.png").stat().st_size > 5000
    man = json.loads((out / "manifest.json").read_text())
    assert man["kind"] == "pairs-report"
    assert man["train_years"] == {"EURUSD": [2016, 2017], "USDJPY": [2017]}
    assert man["config"]["USDJPY"]["market"]["symbol"] == "USDJPY"
    assert man["command"].startswith("fxdelay ")
    page = (out / "report.html").read_text()
    assert "USDJPY (trained on 2017, validated on 2018)" in page
    assert "data:image/png;base64" in page


def test_each_row_is_the_year_reports_own_numbers(
    pairs_run: Path, pairs_store: Path, capsys
) -> None:
    """A pair's row is what its own year report says (same stages, same comparison)."""
    table = pd.read_csv(pairs_run / "pairs_2019" / "pairs.csv").set_index("symbol")
    args = ["backtest", "--year", "2019", "--symbol", "USDJPY", "--train", "2017"]
    assert main([*args, *_stores(pairs_store, pairs_run), *CHEAP]) == 0
    assert "training" not in capsys.readouterr().err  # every stage reused
    stats = json.loads((pairs_run / "2019" / "stats.json").read_text())["uncertainty"]
    cost = stats["terms"]["delay_cost"]["mean"]
    row = table.loc["USDJPY"]
    assert row["delay_cost"] == pytest.approx(cost["estimate"], abs=1e-12)
    assert row["delay_cost_ci_low"] == pytest.approx(cost["ci_low"], abs=1e-12)
    assert row["delay_cost_ci_high"] == pytest.approx(cost["ci_high"], abs=1e-12)
    assert row["dida_return_pct"] == pytest.approx(
        stats["returns"]["dida_mean"]["estimate"], abs=1e-12
    )
    per = pd.read_csv(pairs_run / "2019" / "stats.csv", index_col=0)
    assert row["dida_trades_per_day"] == pytest.approx(per.loc["dida_seed0", "Trades per Day"])


def test_explicit_train_applies_to_every_pair() -> None:
    base = RunConfig()
    for sym, stored in (("EURUSD", [2016, 2017, 2018, 2019]), ("USDJPY", [2017, 2018, 2019])):
        cfg = pair_config(base, sym, stored, 2019, (2017,))
        assert cfg.train_years == (2017,) and cfg.market.symbol == sym
        assert cfg.validation_year == 2018
    assert pair_config(base, "USDJPY", [2017, 2018, 2019], 2019, None).train_years == (2017,)
    assert pair_config(base, "EURUSD", [2016, 2017, 2018, 2019], 2019, None) == base
    with pytest.raises(ConfigError, match="USDJPY has no bars for its test year 2020"):
        pair_config(base, "USDJPY", [2017, 2018, 2019], 2020, None)
    with pytest.raises(ConfigError, match="USDJPY has none of the training years 2016-2017"):
        pair_config(base, "USDJPY", [2018, 2019], 2019, None)
    with pytest.raises(ConfigError, match="more than once"):
        PairsRequest(2019, ("EURUSD", "eur/usd"))


@pytest.mark.parametrize(
    ("symbols", "extra", "words"),
    [
        (["EURUSD", "XXXYYY"], [], "unknown symbol 'XXXYYY'"),
        (["EURUSD", "GBPUSD"], [], "the store holds no GBPUSD bars"),
        (["USDJPY", "EURUSD"], ["--train", "2016"], "USDJPY has no bars for the training year"),
        (["EURUSD"], ["--delays", "0", "10"], "--delays is for one pair's report"),
    ],
)
def test_a_pair_it_cannot_run_is_one_sentence_and_nothing_written(
    symbols, extra, words, pairs_store: Path, tmp_path: Path, capsys
) -> None:
    args = ["backtest", "--year", "2019", "--symbols", *symbols, *extra]
    assert main([*args, *_stores(pairs_store, tmp_path), *CHEAP]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fxdelay: error:") and len(err.strip().splitlines()) == 1
    assert words in err
    assert not any(tmp_path.iterdir())  # nothing trained, nothing half-written


def test_published_block_from_the_runs_own_files(pairs_run: Path, tmp_path: Path) -> None:
    """The README block renders the committed files: one row per pair with its years,
    and the words of (a) chosen by its interval."""
    import shutil

    from fxdelay.reports.blocks import pairs_table
    from fxdelay.reports.publish import Results

    dst = tmp_path / "pairs_2019"
    dst.mkdir()
    for f in ("pairs.csv", "manifest.json"):
        shutil.copy(pairs_run / "pairs_2019" / f, dst / f)
    timing = {"command": "fxdelay backtest --symbols ...", "commit": "0123456789abcdef"}
    (dst / "timing.json").write_text(json.dumps({**timing, "figures": {"wall_s": 600.0}}))
    block = pairs_table(Results(tmp_path))
    table = pd.read_csv(dst / "pairs.csv")
    lines = [x for x in block.splitlines() if x.startswith("| ")]
    assert len(lines) == 1 + len(table)  # the header, one row per pair
    assert lines[1].startswith("| EURUSD | 2016-2017 | 2018 |")
    assert lines[2].startswith("| USDJPY | 2017 | 2018 |")
    for line, (_, r) in zip(lines[1:], table.iterrows(), strict=True):
        apart = r.delay_cost_ci_low > 0 or r.delay_cost_ci_high < 0
        assert ("more than noise" in line) == apart
        assert ("no detectable difference" in line) == (not apart)
    n = int(table["delay_cost_detectable"].sum())
    assert f"(a) is detectable from zero on {n} of 2 pairs" in block
    assert "commit `0123456789`" in block


def test_the_pairs_grid_names_each_pairs_stages_once(pairs_store: Path, tmp_path: Path) -> None:
    """The pairs are independent jobs of one grid: each pair's stages under its own
    configuration, each folder once."""
    from fxdelay.pipeline import Pipeline
    from fxdelay.studies.pairs import pair_stages, plan_pairs

    base = Pipeline(RunConfig(seeds=(0, 1)), pairs_store, tmp_path, progress=None)
    caches = plan_pairs(base, PairsRequest(2019, ("EURUSD", "USDJPY")))
    stages = pair_stages(caches)
    folders = {base.stage_folder(s) for s in stages}
    # per pair: 2 experts, 2 DIDA runs, 2 delayed FQI and the decomposition's 2 0-s DIDA runs
    assert len(folders) == len(stages) == 2 * 8
    by_pair = {s.config.market.symbol: s.config.train_years for s in stages}
    assert by_pair == {"EURUSD": (2016, 2017), "USDJPY": (2017,)}
    assert not any(tmp_path.iterdir())  # planning trains nothing


def test_committed_eurusd_row_is_the_default_reports() -> None:
    """The committed six-pair run's EUR-USD policies are the committed default one-pair
    report's (``docs/results/report_2019``): the same stages, the same backtests."""
    results = Path(__file__).resolve().parents[1] / "docs" / "results"
    pairs = pd.read_csv(results / "pairs_2019" / "EURUSD" / "stats.csv", index_col=0)
    default = pd.read_csv(results / "report_2019" / "stats.csv", index_col=0)
    keys = [f"{k}_seed{s}" for k in ("expert", "naive", "dida") for s in (0, 1)]
    cols = ["Return [%]", "Trades per Day", "# Trades", "Costs [%]"]
    pd.testing.assert_frame_equal(pairs.loc[keys, cols], default.loc[keys, cols])

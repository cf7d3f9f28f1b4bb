"""The whole job on a small configuration of the real data: train, cache, report, errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fxdelay.cli.main import main
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.learning.dida import BoostedParams, DIDAConfig
from fxdelay.learning.fqi import FQIConfig, XGBParams
from fxdelay.market import MarketConfig
from fxdelay.pipeline import Pipeline, RunConfig
from fxdelay.reports import load_report, write_year_report

SMALL = RunConfig(
    market=MarketConfig(session_start="07:00", session_end="08:00"),
    fqi=FQIConfig(iterations=2, xgb=XGBParams(n_estimators=10, min_child_weight=200)),
    dida=DIDAConfig(iterations=3, params=BoostedParams(rounds=4)),
    train_years=(2016,),
    validation_year=2018,
    seeds=(0, 1),
    sweep_iterations=2,
)
SMALL_ARGS = [
    "--session",
    "07:00-08:00",
    "--fqi-iterations",
    "2",
    "--dida-iterations",
    "3",
    "--train",
    "2016",
    "--validation",
    "2018",
    "--sweep-iterations",
    "2",
]


@pytest.fixture(scope="module")
def small_run(eurusd_store, tmp_path_factory):
    root = tmp_path_factory.mktemp("reports")
    messages: list[str] = []
    pipe = Pipeline(SMALL, data_dir=eurusd_store, reports_root=root, progress=messages.append)
    yr = pipe.evaluate_year(2019, delays=[0, 10, 30])
    out = write_year_report(pipe, yr, root / "2019", command="test")
    return pipe, yr, out, messages, root


def test_report_folder_is_complete(small_run):
    _, yr, out, _, _ = small_run
    for name in (
        "report.html",
        "stats.csv",
        "stats.json",
        "equity.png",
        "dida_validation.png",
        "expert_validation.png",
        "latency.png",
        "latency.csv",
        "manifest.json",
        "daily_returns.csv",
    ):
        assert (out / name).is_file(), name
    assert {p.stem for p in (out / "minutes").glob("*.parquet")} == set(yr.results)
    heat = {p.name for p in (out / "heatmaps").glob("*.png")}
    assert "expert_2019_seed0.png" in heat and "expert_train_seed1.png" in heat
    assert any(n.startswith("dida_train_it01") for n in heat) and any(
        n.startswith("dida_2019_it03") for n in heat
    )
    html = (out / "report.html").read_text()
    assert 'src="http' not in html and "data:image/png;base64," in html  # opens offline
    man = json.loads((out / "manifest.json").read_text())
    assert man["year"] == 2019 and man["seeds"] == [0, 1]
    assert man["config"]["market"]["delay_s"] == 10.0 and "xgboost" in "".join(man["versions"])
    assert man["data_range"][0].startswith("2019-01")


def test_results_are_consistent(small_run):
    _, yr, _, _, _ = small_run
    st = yr.stats_table()
    assert st.loc["flat", "Return [%]"] == 0.0
    # the naive expert is the expert's own table replayed with the delay
    assert (
        yr.results["naive_seed0"].frame["position"] != yr.results["expert_seed0"].frame["position"]
    ).sum() == 0
    assert (
        yr.results["naive_seed0"].stats["Return [%]"]
        != yr.results["expert_seed0"].stats["Return [%]"]
    )
    sweep = {(r["delay_s"], r["seed"]): r for r in yr.sweep.to_dict("records")}
    # the sweep at the main delay reuses the main DIDA run and the report's numbers
    assert sweep[(10.0, "0")]["dida_return_pct"] == pytest.approx(
        yr.results["dida_seed0"].stats["Return [%]"]
    )
    assert sweep[(30.0, "0")]["dida_iterations"] == 2
    # the decomposition's 0-s imitator runs the full count, and is the sweep's 0-s DIDA
    assert sweep[(0.0, "0")]["dida_iterations"] == SMALL.dida.iterations
    assert sweep[(10.0, "0")]["imitator0_return_pct"] == pytest.approx(
        yr.results["imitator0_seed0"].stats["Return [%]"]
    )
    for r in sweep.values():
        assert r["naive_ci_low"] <= r["naive_return_pct"] <= r["naive_ci_high"]


def test_decomposition_and_intervals(small_run):
    _, yr, out, _, _ = small_run
    comp = yr.comparison
    ret = {k: r.stats["Return [%]"] for k, r in yr.results.items()}
    for s in SMALL.seeds:
        t = {name: by[f"seed{s}"] for name, by in comp.terms.items()}
        assert t["delay_cost"].estimate == pytest.approx(
            ret[f"expert_seed{s}"] - ret[f"naive_seed{s}"]
        )
        assert t["imitation_effect"].estimate == pytest.approx(
            ret[f"imitator0_seed{s}"] - ret[f"naive_seed{s}"]
        )
        assert t["adaptation_effect"].estimate == pytest.approx(
            ret[f"dida_seed{s}"] - ret[f"imitator0_seed{s}"]
        )
        assert 0 <= t["dida_minus_naive"].p_value <= 1
        iv = comp.returns[f"dida_seed{s}"]
        assert iv.low <= iv.estimate <= iv.high
    stats = json.loads((out / "stats.json").read_text())
    assert stats["uncertainty"]["bootstrap"]["block_days"] == 5
    assert set(stats["uncertainty"]["terms"]) >= {
        "delay_cost",
        "imitation_effect",
        "adaptation_effect",
    }
    assert "dida_seed0" in stats["policies"] and stats["summary"]
    html = (out / "report.html").read_text()
    assert "(c) delay adaptation" in html and "share won back" not in html
    assert "blocks of 5 trading days" in html and "never used to choose" in html


def test_spread_table(small_run, eurusd_store):
    from fxdelay.pipeline import spread_sensitivity
    from fxdelay.reports.run import spread_pivot, spread_verdict

    pipe, yr, _, _, root = small_run
    t = spread_sensitivity(
        SMALL, 2019, [0.1, 0.3], data_dir=eurusd_store, reports_root=root, progress=None, base=yr
    )
    assert set(t["spread_pips"]) == {0.1, 0.3}
    assert set(t["policy"]) >= {"expert", "naive", "dida", "dida_minus_naive"}
    base = t[(t["spread_pips"] == 0.1) & (t["policy"] == "dida") & (t["seed"] == "0")]
    assert base["estimate"].iloc[0] == pytest.approx(yr.results["dida_seed0"].stats["Return [%]"])
    assert (t["ci_low"] <= t["estimate"]).all() and (t["estimate"] <= t["ci_high"]).all()
    assert spread_pivot(t).shape[0] == 2 * 3  # two spreads x (two seeds + mean)
    assert "Return of the seed-mean policy" in spread_verdict(t) and "interval" in spread_verdict(t)
    with pytest.raises(ConfigError, match="non-negative"):
        spread_sensitivity(SMALL, 2019, [0.1, -0.2], data_dir=eurusd_store, reports_root=root)
    # replay: the same actions at a higher cost can only earn less
    r = spread_sensitivity(
        SMALL, 2019, [0.1, 0.5], data_dir=eurusd_store, progress=None, base=yr, retrain=False
    )
    assert set(r["mode"]) == {"replayed"}
    est = r[r["seed"] == "0"].pivot_table(index="policy", columns="spread_pips", values="estimate")
    for policy in ("expert", "naive", "dida"):
        assert est.loc[policy, 0.5] < est.loc[policy, 0.1] + 1e-6
    assert est.loc["dida", 0.1] == pytest.approx(yr.results["dida_seed0"].stats["Return [%]"])


def test_second_run_reuses_everything(small_run, eurusd_store):
    _, _, _, messages, root = small_run
    assert any("training FQI" in m for m in messages)
    again: list[str] = []
    pipe = Pipeline(SMALL, data_dir=eurusd_store, reports_root=root, progress=again.append)
    pipe.evaluate_year(2019)
    assert not any("training" in m or "iterations on" in m for m in again), again
    assert sum("reusing" in m for m in again) == 6  # experts, DIDA, 0-s imitators
    # a reloaded expert acts exactly as the one just trained
    first, _, _, _, _ = small_run
    market = first.market(2019)
    for seed in SMALL.seeds:
        assert (pipe.expert(seed).table(market) == first.expert(seed).table(market)).all()


def test_loaded_report_for_notebooks(small_run):
    _, yr, out, _, _ = small_run
    rep = load_report(out)
    assert set(rep.policies) == set(yr.results)
    assert rep.minutes("dida_seed0")["reward"].sum() * 100 == pytest.approx(
        yr.results["dida_seed0"].stats["Return [%]"]
    )
    assert rep.latency is not None and len(rep.latency) == 9  # 3 delays x (2 seeds + mean)
    assert rep.decomposition is not None and "adaptation_effect" in rep.decomposition
    assert "uncertainty" in rep.stats_json


def stores(data_dir, reports) -> list[str]:
    return ["--data-dir", str(data_dir), "--reports-dir", str(reports)]


def test_cli_backtest_warm_and_errors(small_run, eurusd_store, capsys):
    _, _, _, _, root = small_run
    args = ["backtest", "--year", "2019", *stores(eurusd_store, root), *SMALL_ARGS]
    assert main(args) == 0
    assert "report:" in capsys.readouterr().out
    assert main([*args[:2], "2021", *args[3:]]) == 2
    err = capsys.readouterr().err
    assert "2021" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main([*args[:2], "2018", *args[3:]]) == 2  # the validation year
    evaluate = ["expert", "evaluate", "--year", "2019", *stores(eurusd_store, root), *SMALL_ARGS]
    assert main([*evaluate, "--gamma", "0.5"]) == 2
    assert "no expert" in capsys.readouterr().err


@pytest.mark.parametrize(
    "bad",
    [
        ["--spread=-1e-5"],
        ["--delay=-10"],
        ["--session", "07:00-07:00"],
        ["--spreads", "0.1", "-0.2"],
        ["--block-days", "0"],
    ],
)
def test_cli_bad_market_options_are_one_sentence(bad, eurusd_store, tmp_path, capsys):
    assert main(["backtest", "--year", "2019", *stores(eurusd_store, tmp_path), *bad]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fxdelay: error:") and len(err.strip().splitlines()) == 1
    assert not any(tmp_path.iterdir())  # nothing half-written


def test_cli_heatmap_on_demand(small_run, eurusd_store, tmp_path):
    _, _, _, _, root = small_run
    out = tmp_path / "h.png"
    heatmap = ["report", "heatmap", "--year", "2019", "--policy", "dida", "--iteration", "2"]
    assert main([*heatmap, "--out", str(out), *stores(eurusd_store, root), *SMALL_ARGS]) == 0
    assert out.stat().st_size > 1000


def test_run_config_rejects_validation_in_training():
    with pytest.raises(ConfigError):
        RunConfig(train_years=(2016, 2018), validation_year=2018)


def test_help_texts_explain_themselves():
    for cmd in (
        [],
        ["backtest"],
        ["expert", "train"],
        ["dida", "train"],
        ["report", "heatmap"],
        ["data", "import"],
    ):
        res = subprocess.run(
            [sys.executable, "-m", "fxdelay", *cmd, "--help"],
            capture_output=True,
            text=True,
            env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
        )
        assert res.returncode == 0 and len(res.stdout) > 300, cmd


def test_analysis_notebook_runs(small_run):
    import nbformat
    from nbclient import NotebookClient

    _, _, out, _, _ = small_run
    nb_path = Path(__file__).resolve().parents[1] / "notebooks" / "analysis.ipynb"
    nb = nbformat.read(nb_path, as_version=4)
    os.environ["FXDELAY_REPORT"] = str(out)
    try:
        NotebookClient(
            nb, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(out)}}
        ).execute()
    finally:
        os.environ.pop("FXDELAY_REPORT", None)
    assert any(
        o.get("output_type") == "display_data"
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.get("outputs", [])
    )


def test_both_imitators_side_by_side_and_reloaded_tables(small_run, eurusd_store):
    """An Extra Trees run beside the boosted one: the report shows both; a reloaded
    run's kept model predicts exactly the tables it stored."""
    import dataclasses

    import numpy as np
    import pandas as pd

    from fxdelay.learning.imitators import FeatureBlock, imitator_class

    first, _, _, _, root = small_run
    cfg = dataclasses.replace(
        SMALL, dida=DIDAConfig(iterations=3, imitator="extra-trees"), decompose=False
    )
    pipe = Pipeline(cfg, data_dir=eurusd_store, reports_root=root, progress=None)
    yr = pipe.evaluate_year(2019)
    assert yr.imitators is not None and set(yr.imitators) == {"extra-trees", "xgboost"}
    out = write_year_report(pipe, yr, root / "2019-both", command="test")
    table = pd.read_csv(out / "imitators.csv")
    assert sorted(set(table["imitator"])) == ["extra-trees", "xgboost"]
    assert len(table) == 2 * len(SMALL.seeds)
    assert table["agreement_own_path"].between(0.5, 1.0).all()
    html = (out / "report.html").read_text()
    assert "Imitators side by side" in html and (out / "imitators_validation.png").is_file()
    market = pipe.market(2019)
    for name, runs in yr.imitators.items():
        for run in runs.values():
            again = pipe.imitator_runs(run.config.seed)[name]  # read back from disk
            stored = again.action_table(2019)
            fresh = again.model().table(FeatureBlock(market.agent_features(), 1))
            assert np.array_equal(stored, fresh), name
            if not imitator_class(name).saves_all_iterations:  # only the kept forest
                other = 1 if again.selected != 1 else 2
                with pytest.raises(ModelError):
                    again.model(other)


def test_cli_price_models_replay_the_same_policies(
    small_run, eurusd_store, eurusd_ticks, tmp_path, capsys
):
    """--price-model from the CLI: no stage retrains, the manifest records the model, the
    report adds the fill model against the line and, on the tick days, the real ticks."""
    import shutil

    import pandas as pd

    from fxdelay.data import import_files

    _, yr, _, _, root = small_run
    store = tmp_path / "store"
    shutil.copytree(eurusd_store, store)
    import_files([eurusd_ticks], data_dir=store)
    args = ["backtest", "--year", "2019", *stores(store, root), *SMALL_ARGS]
    assert main([*args, "--out", str(tmp_path / "linear")]) == 0  # trains or reuses
    assert not (tmp_path / "linear" / "fill_models.csv").exists()
    capsys.readouterr()
    for model in ("calibrated", "bridge", "fine"):
        out = tmp_path / model
        assert main([*args, "--price-model", model, "--out", str(out)]) == 0
        assert "training" not in capsys.readouterr().err
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["config"]["market"]["price_model"] == model
        assert manifest["price_model"]["name"] == model
        fills = pd.read_csv(out / "fill_models.csv")
        assert fills["period"].str.startswith("tick days 2019-02-04, 2019-02-05").any()
        if model == "bridge":  # several path seeds, to show the spread
            assert fills["model"].str.startswith("bridge:").sum() >= 4
        no_delay = fills[
            fills["policy"].str.startswith("expert (no delay)") & (fills["model"] != "real ticks")
        ]
        if model != "fine":  # orders at the bar boundaries fill at the open in every bar model
            assert (no_delay["minus_line_bp"].dropna().abs() < 1e-9).all()
    assert main([*args, "--price-model", "cubic"]) == 2
    err = capsys.readouterr().err
    assert "unknown intra-bar price model 'cubic'" in err and len(err.strip().splitlines()) == 1

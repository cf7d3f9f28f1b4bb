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
from fxdelay.studies import YearRequest, evaluate_year, year_report

SMALL = RunConfig(
    market=MarketConfig(session_start="07:00", session_end="08:00"),
    fqi=FQIConfig(iterations=2, xgb=XGBParams(n_estimators=10, min_child_weight=200)),
    dida=DIDAConfig(iterations=3, imitator="xgboost", params=BoostedParams(rounds=4)),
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
    "--imitator",
    "xgboost",
    "--sweep-iterations",
    "2",
]


@pytest.fixture(scope="module")
def small_report(eurusd_store, tmp_path_factory):
    root = tmp_path_factory.mktemp("reports")
    messages: list[str] = []
    pipe = Pipeline(SMALL, data_dir=eurusd_store, reports_root=root, progress=messages.append)
    report = year_report(pipe, YearRequest(2019, delays=(0, 10, 30)))
    out = write_year_report(report.sections, root / "2019", command="test")
    return pipe, report, out, messages, root


@pytest.fixture(scope="module")
def small_run(small_report):
    pipe, report, out, messages, root = small_report
    return pipe, report.year, out, messages, root


# -- an independent replay: bars -> fill mids -> plain-loop rollout and P&L -------------------


@pytest.fixture(scope="module")
def minute_prices(eurusd_store):
    """Per year: 1 January (UTC) and bid open/close on every minute from it, a missing
    bar flat at the last close (the data's own convention, README)."""
    import numpy as np
    import pandas as pd

    from fxdelay.data import load_bars

    out = {}
    for year in (2018, 2019):
        start = pd.Timestamp(f"{year}-01-01", tz="UTC")
        bars = load_bars(
            "EURUSD",
            start=start - pd.Timedelta(days=3),
            end=f"{year}-12-31 23:59",
            data_dir=eurusd_store,
        )
        minute = (pd.DatetimeIndex(bars.index) - start) // pd.Timedelta(minutes=1)
        inside = minute.to_numpy() >= 0
        n = 366 * 1440
        opens, closes = np.full(n, np.nan), np.full(n, np.nan)
        opens[minute[inside]] = bars["open"].to_numpy()[inside]
        closes[minute[inside]] = bars["close"].to_numpy()[inside]
        last = bars["close"].to_numpy()[~inside][-1]  # the close before 1 January
        missing = np.isnan(closes)  # a missing bar is flat at the last close
        closes = pd.Series(closes).ffill().fillna(last).to_numpy()
        opens[missing] = np.concatenate([[last], closes[:-1]])[missing]
        out[year] = (start, opens, closes)
    return out


def plain_replay(prices, days, table, delay_s, spread=1e-5, start_min=420, steps=60):
    """Daily returns (%) and per-step rewards of ``table`` (D, N, 3) replayed with the
    fill ``delay_s`` (< 60 s) into each bar on the line from its open to its close, the
    position marked at bid + spread / 2, half a spread per unit traded, flat at the end."""
    start, opens, closes = prices
    frac = delay_s / 60.0
    daily, rewards, positions = [], [], []
    for d, day in enumerate(days):
        i0 = int((day - start).total_seconds() // 60) + start_min
        mid = [
            opens[i0 + j] + frac * (closes[i0 + j] - opens[i0 + j]) + spread / 2
            for j in range(steps + 1)
        ]
        prev, total = 0, 0.0
        for j in range(steps):
            a = int(table[d, j, prev + 1])
            r = a * (mid[j + 1] - mid[j]) / mid[j] - abs(a - prev) * (spread / 2) / mid[j]
            if j == steps - 1:
                r -= abs(a) * (spread / 2) / mid[steps]  # the forced close
            rewards.append(r)
            positions.append(a)
            total += r
            prev = a
        daily.append(100 * total)
    return daily, rewards, positions


def plain_trades(positions, steps=60):
    """Runs of one non-flat position within a day (a flip starts a new one)."""
    n = 0
    for k, a in enumerate(positions):
        prev = 0 if k % steps == 0 else positions[k - 1]
        n += a != 0 and a != prev
    return n


def policy_tables(yr):
    """Each report policy's table as the stages stored it: the expert's on the year, the
    DIDA runs' tables at their selected iteration, delayed FQI's (reloaded from its
    folder), the references."""
    import numpy as np

    from fxdelay.learning.delayed_fqi import delayed_fqi_config
    from fxdelay.learning.expert import expert_dir, load_expert

    m = yr.market
    out = {}
    for s in SMALL.seeds:
        t = yr.experts[s].table(m)
        out[f"expert_seed{s}"], out[f"naive_seed{s}"] = (t, 0.0), (t, 10.0)
        run, run0 = yr.runs[s], yr.runs0[s]
        out[f"dida_seed{s}"] = (run.tables(2019)[run.selected - 1], 10.0)
        out[f"imitator0_seed{s}"] = (run0.tables(2019)[run0.selected - 1], 10.0)
        dcfg = delayed_fqi_config(SMALL.expert, 10.0)
        root = run.folder.parents[2]
        out[f"dfqi_seed{s}"] = (load_expert(expert_dir(root, dcfg, s)).table(m), 10.0)
    for ref, a in (("flat", 0), ("long", 1), ("short", -1)):
        out[ref] = (np.full((m.n_days, m.steps, 3), a, np.int8), 10.0)
    return out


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


def test_report_numbers_equal_an_independent_replay(small_run, minute_prices):
    """stats.csv, daily_returns.csv and each policy's minutes equal a plain-loop replay
    of the policy's stored table on the bars (not the engine)."""
    import numpy as np
    import pandas as pd

    _, yr, out, _, _ = small_run
    stats = pd.read_csv(out / "stats.csv", index_col=0)
    daily = pd.read_csv(out / "daily_returns.csv", index_col=0)
    tables = policy_tables(yr)
    assert set(tables) == set(stats.index) == set(daily.columns)
    days = yr.market.days
    assert len(days) == len(daily) and days[0] == pd.Timestamp("2019-01-02", tz="UTC")
    for name, (table, delay) in tables.items():
        d, rewards, pos = plain_replay(minute_prices[2019], days, table, delay)
        np.testing.assert_allclose(daily[name].to_numpy(), d, rtol=1e-9, atol=1e-12, err_msg=name)
        assert stats.loc[name, "Return [%]"] == pytest.approx(sum(d), rel=1e-9, abs=1e-12), name
        assert stats.loc[name, "# Trades"] == plain_trades(pos), name
        assert stats.loc[name, "Exposure Time [%]"] == pytest.approx(
            100 * np.mean(np.array(pos) != 0)
        ), name
        minutes = pd.read_parquet(out / "minutes" / f"{name}.parquet")
        assert minutes["position"].tolist() == pos, name
        np.testing.assert_allclose(minutes["reward"], rewards, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(
            minutes["equity_pct"], 100 * np.cumsum(rewards), rtol=1e-9, atol=1e-12
        )
    assert stats.loc["flat", "Return [%]"] == 0.0 and stats.loc["flat", "# Trades"] == 0
    assert stats.loc["long", "# Trades"] == len(days)  # one long per session, closed by force


def test_selected_iterations_are_the_best_on_the_validation_year(small_run, minute_prices):
    """Each DIDA run's validation scores equal a plain replay of its stored 2018 tables
    under the delay, and the selected iteration is the best of them (the first best)."""
    import numpy as np

    pipe, yr, _, _, _ = small_run
    days = pipe.market(2018, train=True).days
    for s in SMALL.seeds:
        for run, delay in ((yr.runs[s], 10.0), (yr.runs0[s], 0.0)):
            tables = run.tables(2018)
            assert len(tables) == len(run.scores) == SMALL.dida.iterations
            plain = [sum(plain_replay(minute_prices[2018], days, t, delay)[0]) for t in tables]
            got = [r["validation_return_pct"] for r in run.scores]
            np.testing.assert_allclose(got, plain, rtol=1e-9, atol=1e-12)
            assert run.selected == 1 + int(np.argmax(plain))
        assert yr.experts[s].iteration == 1 + int(
            np.argmax([r["validation_return_pct"] for r in yr.experts[s].scores])
        )


def test_results_are_consistent(small_report):
    _, report, _, _, _ = small_report
    yr = report.year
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
    sweep = {(r["delay_s"], r["seed"]): r for r in report.get("latency").table.to_dict("records")}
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


def test_spread_table(small_run, eurusd_store, minute_prices):
    from fxdelay.studies.spreads import spread_pivot, spread_sensitivity, spread_verdict

    pipe, yr, _, _, root = small_run
    quiet = Pipeline(SMALL, data_dir=eurusd_store, reports_root=root, progress=None)
    t = spread_sensitivity(quiet, 2019, [0.1, 0.3], base=yr).table
    assert set(t["spread_pips"]) == {0.1, 0.3}
    assert set(t["policy"]) >= {"expert", "naive", "dida", "dida_minus_naive"}
    base = t[(t["spread_pips"] == 0.1) & (t["policy"] == "dida") & (t["seed"] == "0")]
    assert base["estimate"].iloc[0] == pytest.approx(yr.results["dida_seed0"].stats["Return [%]"])
    assert (t["ci_low"] <= t["estimate"]).all() and (t["estimate"] <= t["ci_high"]).all()
    assert spread_pivot(t).shape[0] == 2 * 3  # two spreads x (two seeds + mean)
    assert "Return of the seed-mean policy" in spread_verdict(t) and "interval" in spread_verdict(t)
    with pytest.raises(ConfigError, match="non-negative"):
        spread_sensitivity(quiet, 2019, [0.1, -0.2])
    # replay: the same actions at a higher cost can only earn less
    r = spread_sensitivity(quiet, 2019, [0.1, 0.5], base=yr, retrain=False).table
    assert set(r["mode"]) == {"replayed"}
    est = r[r["seed"] == "0"].pivot_table(index="policy", columns="spread_pips", values="estimate")
    tables = policy_tables(yr)
    for policy in ("expert", "naive", "dida"):
        assert est.loc[policy, 0.5] < est.loc[policy, 0.1] + 1e-6
        # the replay at 0.5 pip is the plain loop's on the same table at that spread
        plain = plain_replay(minute_prices[2019], yr.market.days, *tables[f"{policy}_seed0"], 5e-5)
        assert est.loc[policy, 0.5] == pytest.approx(sum(plain[0]), rel=1e-9, abs=1e-12)
    assert est.loc["dida", 0.1] == pytest.approx(yr.results["dida_seed0"].stats["Return [%]"])


def test_second_run_reuses_everything(small_run, eurusd_store):
    _, _, _, messages, root = small_run
    assert any("training FQI" in m for m in messages)
    again: list[str] = []
    pipe = Pipeline(SMALL, data_dir=eurusd_store, reports_root=root, progress=again.append)
    evaluate_year(pipe, 2019)
    assert not any("training" in m or "iterations on" in m for m in again), again
    assert sum("reusing" in m for m in again) == 6  # experts, DIDA, 0-s imitators
    # a reloaded expert acts exactly as the one just trained
    first, _, _, _, _ = small_run
    market = first.market(2019)
    for seed in SMALL.seeds:
        assert (pipe.expert(seed).table(market) == first.expert(seed).table(market)).all()


def test_loaded_report_for_notebooks(small_run, minute_prices):
    import numpy as np

    pipe, yr, out, _, _ = small_run
    rep = load_report(out)
    assert set(rep.policies) == set(yr.results)
    # the notebook's numbers are the independent replay's, not the engine's own parquet
    tables = policy_tables(yr)
    days = yr.market.days
    for name in ("dida_seed0", "naive_seed1"):
        d, rewards, _ = plain_replay(minute_prices[2019], days, *tables[name])
        np.testing.assert_allclose(rep.minutes(name)["reward"], rewards, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(rep.daily[name], d, rtol=1e-9, atol=1e-12)
        assert rep.stats.loc[name, "Return [%]"] == pytest.approx(sum(d), rel=1e-9)
    lat = rep.latency
    assert lat is not None and len(lat) == 9  # 3 delays x (2 seeds + mean)
    for s in SMALL.seeds:
        expert_table = tables[f"naive_seed{s}"][0]
        for delay in (0.0, 10.0, 30.0):
            row = lat[(lat["delay_s"] == delay) & (lat["seed"].astype(str) == str(s))].iloc[0]
            naive = sum(plain_replay(minute_prices[2019], days, expert_table, delay)[0])
            assert row["naive_return_pct"] == pytest.approx(naive, rel=1e-9, abs=1e-12)
            run = pipe.dida(s, delay, full=delay == 0.0)  # reused, never trained here
            dida = plain_replay(
                minute_prices[2019], days, run.tables(2019)[run.selected - 1], delay
            )
            assert row["dida_return_pct"] == pytest.approx(sum(dida[0]), rel=1e-9, abs=1e-12)
            assert row["dida_selected"] == run.selected
    for delay in (0.0, 10.0, 30.0):  # the seed-mean policy's return is the seeds' mean
        g = lat[lat["delay_s"] == delay]
        g = g.set_index(g["seed"].astype(str))
        for col in ("naive_return_pct", "dida_return_pct"):
            assert g.loc["mean", col] == pytest.approx(g.loc[["0", "1"], col].mean(), rel=1e-9)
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
        ["--delay-s=-10"],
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


def test_cli_heatmap_on_demand(small_run, eurusd_store, tmp_path, minute_prices):
    _, yr, _, _, root = small_run
    out = tmp_path / "h.png"
    heatmap = ["report", "heatmap", "--year", "2019", "--policy", "dida", "--iteration", "2"]
    assert main([*heatmap, "--out", str(out), *stores(eurusd_store, root), *SMALL_ARGS]) == 0
    # the picture's colours are DIDA's iteration-2 actions on 2019 (seed 0) of the run the
    # command's options name (the CLI cannot set SMALL's tree sizes: its own run), rolled
    # out from the run's stored table by a plain loop: share of short / flat / long cells
    import matplotlib.image
    import numpy as np

    from fxdelay.cli.common import run_config_from_args
    from fxdelay.cli.main import build_parser

    cfg = run_config_from_args(
        build_parser().parse_args([*heatmap, *stores(eurusd_store, root), *SMALL_ARGS])
    )
    said: list[str] = []
    run = Pipeline(cfg, data_dir=eurusd_store, reports_root=root, progress=said.append).dida(0)
    assert any("reusing" in m for m in said) and not any("training" in m for m in said)
    _, _, pos = plain_replay(minute_prices[2019], yr.market.days, run.tables(2019)[1], 10.0)
    want = np.array([np.mean(np.array(pos) == a) for a in (-1, 0, 1)])
    img = (matplotlib.image.imread(out)[..., :3] * 255).round().astype(int)
    colours = [(0xD6, 0x27, 0x28), (0xF2, 0xF2, 0xF2), (0x2C, 0xA0, 0x2C)]  # short, flat, long
    pixels = np.array([(img == c).all(-1).sum() for c in colours], dtype=float)
    np.testing.assert_allclose(pixels / pixels.sum(), want, atol=0.01)  # seen: 0.003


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


def test_both_imitators_side_by_side_and_reloaded_tables(small_run, eurusd_store, minute_prices):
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
    report = year_report(pipe, YearRequest(2019))
    yr, imitators = report.year, report.get("imitators")
    assert imitators is not None and set(imitators.runs) == {"extra-trees", "xgboost"}
    out = write_year_report(report.sections, root / "2019-both", command="test")
    table = pd.read_csv(out / "imitators.csv")
    assert sorted(set(table["imitator"])) == ["extra-trees", "xgboost"]
    assert len(table) == 2 * len(SMALL.seeds)
    assert table["agreement_own_path"].between(0.5, 1.0).all()
    # every row's numbers from the run's stored tables, replayed by the plain loop
    for _, row in table.iterrows():
        run = imitators.runs[row["imitator"]][int(row["seed"])]
        best = 1 + int(np.argmax([r["validation_return_pct"] for r in run.scores]))
        assert row["selected_iteration"] == run.selected == best
        d, _, pos = plain_replay(
            minute_prices[2019], yr.market.days, run.tables(2019)[best - 1], 10.0
        )
        assert row["return_2019_pct"] == pytest.approx(sum(d), rel=1e-9, abs=1e-12)
        assert row["trades_per_day_2019"] == pytest.approx(plain_trades(pos) / len(d))
    html = (out / "report.html").read_text()
    assert "Imitators side by side" in html and (out / "imitators_validation.png").is_file()
    market = pipe.market(2019)
    for name, runs in imitators.runs.items():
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

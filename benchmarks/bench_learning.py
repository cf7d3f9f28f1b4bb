"""Speed and memory of the learners on the real training years (2016-2017, 07-17 UTC).

Run: ``python benchmarks/bench_learning.py [CASE...]`` (store in ./data or
$FXDELAY_DATA). Each case runs in its own process so that its peak memory (max RSS)
is its own:

- FQI iteration with the decomposition (3 regressors on one row per minute) vs the
  naive dataset (one regressor on nine (position, action) rows per minute);
- DIDA iterations on the seed-0 expert's labels, for each imitator: fit, the action
  tables of the training, validation and test years (what one DIDA iteration of
  ``fxdelay backtest`` computes), wall and CPU seconds, the saved model's size and
  the held-out (2018) agreement with the expert's labels;
- the paper's exact setting (``RunConfig.paper()``: raw-lag state, 200 trees,
  ``min_samples_split=100``, sqrt features, one forest) for one iteration, and the
  ratio of the default Extra Trees iteration to it.

Wall times depend on what else runs on the machine; CPU seconds less so.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import RESULTS, write_result


def _markets(state: str | None = None):
    from fxdelay.market import MarketConfig, build_market

    cfg = MarketConfig() if state is None else MarketConfig(state=state)
    return build_market(cfg, (2016, 2017)), cfg


def case_fqi_decomposed() -> dict:
    from fxdelay.learning.fqi import FQIConfig, fit_fqi

    m, _ = _markets()
    ret, cost = m.returns_and_costs(0.0)
    t = time.perf_counter()
    fit_fqi(m.agent_features(), ret, cost, FQIConfig(iterations=2))
    return {"rows": m.n_days * m.steps, "s_per_iteration": (time.perf_counter() - t) / 2}


def case_fqi_nine_pairs() -> dict:
    import xgboost as xgb

    from fxdelay.learning.fqi import ACTION_VALUES, XGBParams

    m, _ = _markets()
    f = m.agent_features()
    f = f.reshape(-1, f.shape[-1])
    ret, cost = m.returns_and_costs(0.0)
    a = ACTION_VALUES
    pos, act = np.meshgrid(a, a, indexing="ij")
    pairs = np.stack([pos.ravel(), act.ravel()], 1).astype(np.float32)
    x = np.concatenate([np.repeat(f, 9, axis=0), np.tile(pairs, (len(f), 1))], axis=1)
    r = (
        a[None, None, :] * ret.reshape(-1)[:, None, None]
        - np.abs(a[None, None, :] - a[None, :, None]) * cost[:, :-1].reshape(-1)[:, None, None]
    ) * 1e4
    p = XGBParams()
    t = time.perf_counter()
    dm = xgb.QuantileDMatrix(x, label=r.reshape(-1).astype(np.float32), max_bin=p.max_bin)
    b = xgb.train(p.booster_params(0), dm, num_boost_round=p.n_estimators)
    q = b.inplace_predict(x)  # the next iteration's max needs Q on every row
    del q
    return {"rows": len(x), "s_per_iteration": time.perf_counter() - t}


# The Extra Trees settings before issue 18 (30 trees, bootstraps of 50,000 rows), kept
# here only so that the bench can show the default's before/after on the same machine.
ET_BEFORE = {"n_estimators": 30, "max_samples": 50_000}


def case_dida(which: str, iterations: int, seed: int = 0) -> dict:
    import dataclasses

    from fxdelay.backtest.engine import run_backtest
    from fxdelay.learning.dida import DIDA, DIDAConfig, imitation_agreement
    from fxdelay.learning.imitators import ExtraTreesParams
    from fxdelay.pipeline import Pipeline, RunConfig

    cfg = {
        "xgboost": RunConfig(dida=DIDAConfig(imitator="xgboost")),
        "extra-trees": RunConfig(dida=DIDAConfig(imitator="extra-trees")),
        "extra-trees-before": RunConfig(
            dida=DIDAConfig(imitator="extra-trees", params=ExtraTreesParams(**ET_BEFORE))
        ),
        "paper": RunConfig.paper(),
    }[which]
    cfg = dataclasses.replace(cfg, dida=dataclasses.replace(cfg.dida, iterations=iterations))
    pipe = Pipeline(cfg, progress=None)
    train, val, test = pipe.market(cfg.train_years), pipe.market(2018), pipe.market(2019)
    # the real expert of this configuration and seed (trained first if not cached)
    expert = pipe.expert(seed)
    labels = expert.label_table(train)
    val_labels = expert.label_table(val)
    rows = []
    daily = {}
    clock = [time.perf_counter(), time.process_time()]

    def record(it):
        tables = it.tables
        wall, cpu = time.perf_counter() - clock[0], time.process_time() - clock[1]
        with tempfile.TemporaryDirectory() as d:
            it.model.save(Path(d))
            mb = sum(p.stat().st_size for p in Path(d).iterdir()) / 1e6
        agree = imitation_agreement(tables["val"], val_labels, 1)
        res = run_backtest(val, tables["val"], delay_s=cfg.market.delay_s)
        daily[it.iteration] = res.daily.to_numpy().tolist()
        rows.append(
            {
                "iteration": it.iteration,
                "rows": it.rows,
                "fit_s": round(it.fit_s, 2),
                "tables_s": round(it.predict_s, 2),
                "iteration_wall_s": round(wall, 2),
                "iteration_cpu_s": round(cpu, 2),
                "model_mb": round(mb, 2),
                "validation_return_pct": round(float(res.stats["Return [%]"]), 4),
                **{k: round(v, 4) for k, v in agree.items()},
            }
        )
        clock[0], clock[1] = time.perf_counter(), time.process_time()

    extra = {"val": val.agent_features(), "test": test.agent_features()}
    for it in DIDA(train.agent_features(), labels, cfg.dida, 1, seed=seed, extra=extra):
        record(it)
    return {
        "config": cfg.dida.describe(),
        "params": dataclasses.asdict(cfg.dida.params),
        "state": cfg.market.state,
        "seed": seed,
        "iterations": rows,
        "validation_daily": daily,
    }


def compare_extra_trees(results: dict) -> dict | None:
    """The default Extra Trees against their settings before issue 18, per seed: wall
    and CPU seconds per iteration, and the differences in held-out agreement and 2018
    validation return (paired day-block bootstrap intervals, at each run's best
    iteration on 2018, the iteration the pipeline would keep)."""
    from fxdelay.backtest.uncertainty import paired_bootstrap

    out = {}
    for name, res in results.items():
        if not name.startswith("dida-extra-trees-before"):
            continue
        after = results.get(name.replace("-before", ""))
        if after is None:
            continue
        b_rows, a_rows = res["iterations"], after["iterations"]
        bb = max(b_rows, key=lambda r: r["validation_return_pct"])
        ab = max(a_rows, key=lambda r: r["validation_return_pct"])
        daily_a = {int(k): v for k, v in after["validation_daily"].items()}
        daily_b = {int(k): v for k, v in res["validation_daily"].items()}
        diff = paired_bootstrap(
            daily_a[ab["iteration"]], daily_b[bb["iteration"]], what="validation, after - before"
        )
        mean = lambda rows, k: sum(r[k] for r in rows) / len(rows)  # noqa: E731
        out[f"seed{res['seed']}"] = {
            "before_wall_s": mean(b_rows, "iteration_wall_s"),
            "after_wall_s": mean(a_rows, "iteration_wall_s"),
            "before_cpu_s": mean(b_rows, "iteration_cpu_s"),
            "after_cpu_s": mean(a_rows, "iteration_cpu_s"),
            "before_best_validation_pct": bb["validation_return_pct"],
            "after_best_validation_pct": ab["validation_return_pct"],
            "validation_after_minus_before": diff.as_dict(),
            "agreement_expert_path_before_after": [
                mean(b_rows, "agreement_expert_path"),
                mean(a_rows, "agreement_expert_path"),
            ],
            "agreement_own_path_before_after": [
                mean(b_rows, "agreement_own_path"),
                mean(a_rows, "agreement_own_path"),
            ],
        }
    return out or None


CASES = {
    "fqi-decomposed": lambda: case_fqi_decomposed(),
    "fqi-nine-pairs": lambda: case_fqi_nine_pairs(),
    "dida-xgboost": lambda: case_dida("xgboost", 5),
    "dida-extra-trees": lambda: case_dida("extra-trees", 5),
    "dida-extra-trees-before": lambda: case_dida("extra-trees-before", 5),
    "dida-extra-trees-seed1": lambda: case_dida("extra-trees", 5, seed=1),
    "dida-extra-trees-before-seed1": lambda: case_dida("extra-trees-before", 5, seed=1),
    "dida-paper": lambda: case_dida("paper", 1),
}
OUT = RESULTS / "learning.json"


def run_case(name: str) -> None:
    out = CASES[name]()
    out["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    print(json.dumps(out))


def main() -> None:
    names = sys.argv[1:] or list(CASES)
    results = {}
    for name in names:
        res = subprocess.run(
            [sys.executable, __file__, "--case", name], capture_output=True, text=True
        )
        if res.returncode:
            print(f"{name}: failed\n{res.stderr[-2000:]}")
            continue
        results[name] = json.loads(res.stdout.strip().splitlines()[-1])
        print(f"{name}: {json.dumps(results[name])}", flush=True)
    if "fqi-decomposed" in results and "fqi-nine-pairs" in results:
        d, n = results["fqi-decomposed"], results["fqi-nine-pairs"]
        print(
            f"FQI iteration: decomposed {d['s_per_iteration']:.1f} s ({d['rows']:,} rows x 3 models, "
            f"{d['peak_rss_gb']:.2f} GB peak) vs nine pairs {n['s_per_iteration']:.1f} s ({n['rows']:,} rows, "
            f"{n['peak_rss_gb']:.2f} GB peak): {n['s_per_iteration'] / d['s_per_iteration']:.1f}x time, "
            f"{n['peak_rss_gb'] / d['peak_rss_gb']:.1f}x memory"
        )

    if "dida-extra-trees" in results and "dida-paper" in results:
        e, p = results["dida-extra-trees"]["iterations"], results["dida-paper"]["iterations"][0]
        it = lambda r: r["fit_s"] + r["tables_s"]  # noqa: E731
        mean = sum(map(it, e)) / len(e)
        print(
            f"DIDA iteration, Extra Trees default vs the paper's setting: {mean:.1f} s vs "
            f"{it(p):.1f} s wall ({it(p) / mean:.1f}x faster), model {e[-1]['model_mb']:.1f} MB "
            f"vs {p['model_mb']:.1f} MB, held-out agreement (own path) "
            f"{e[-1]['agreement_own_path']:.3f} vs {p['agreement_own_path']:.3f}"
        )
    comparison = compare_extra_trees(results)
    if comparison:
        for seed, c in comparison.items():
            v = c["validation_after_minus_before"]
            print(
                f"Extra Trees {seed}: {c['before_wall_s']:.1f} -> {c['after_wall_s']:.1f} s wall, "
                f"{c['before_cpu_s']:.1f} -> {c['after_cpu_s']:.1f} CPU-s per iteration; best 2018 "
                f"validation {c['before_best_validation_pct']:+.2f} -> {c['after_best_validation_pct']:+.2f} % "
                f"(after - before {v['estimate']:+.2f} [{v['ci_low']:+.2f}, {v['ci_high']:+.2f}], "
                f"p = {v['p_value']:.2f})"
            )
    if not results:
        return
    # the cases not rerun keep their figures (each says its own command in "measured_by")
    previous = json.loads(OUT.read_text()).get("figures", {}) if OUT.exists() else {}
    command = "python benchmarks/bench_learning.py " + " ".join(sys.argv[1:])
    for res in results.values():  # the daily series served the intervals; too long to keep
        res.pop("validation_daily", None)
        res["measured_by"] = command
    figures = {**previous, **results}
    if comparison:
        figures["extra_trees_before_after"] = comparison
    write_result("learning", figures)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--case":
        run_case(sys.argv[2])
    else:
        main()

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

Wall times depend on what else runs on the machine; CPU seconds less so. Writes every
case's figures with the machine's facts to ``docs/results/bench/learning.json``.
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
from timing import write_result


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


def case_dida(which: str, iterations: int) -> dict:
    import dataclasses

    from fxdelay.learning.dida import DIDA, DIDAConfig, imitation_agreement
    from fxdelay.pipeline import Pipeline, RunConfig

    cfg = {
        "xgboost": RunConfig(dida=DIDAConfig(imitator="xgboost")),
        "extra-trees": RunConfig(dida=DIDAConfig(imitator="extra-trees")),
        "paper": RunConfig.paper(),
    }[which]
    cfg = dataclasses.replace(cfg, dida=dataclasses.replace(cfg.dida, iterations=iterations))
    pipe = Pipeline(cfg, progress=None)
    train, val, test = pipe.market(cfg.train_years), pipe.market(2018), pipe.market(2019)
    # the real seed-0 expert of this configuration (trained first if not cached)
    expert = pipe.expert(0)
    labels = expert.label_table(train)
    val_labels = expert.label_table(val)
    rows = []
    size = {}
    clock = [time.process_time()]

    def record(it):
        tables = it.tables
        cpu = time.process_time() - clock[0]
        with tempfile.TemporaryDirectory() as d:
            it.model.save(Path(d))
            mb = sum(p.stat().st_size for p in Path(d).iterdir()) / 1e6
        agree = imitation_agreement(tables["val"], val_labels, 1)
        rows.append(
            {
                "iteration": it.iteration,
                "rows": it.rows,
                "fit_s": round(it.fit_s, 1),
                "tables_s": round(it.predict_s, 1),
                "cpu_s": round(cpu, 1),
                "model_mb": round(mb, 2),
                **{k: round(v, 4) for k, v in agree.items()},
            }
        )
        clock[0] = time.process_time()

    extra = {"val": val.agent_features(), "test": test.agent_features()}
    for it in DIDA(train.agent_features(), labels, cfg.dida, 1, extra=extra):
        record(it)
    return {"config": cfg.dida.describe(), "state": cfg.market.state, "iterations": rows, **size}


CASES = {
    "fqi-decomposed": lambda: case_fqi_decomposed(),
    "fqi-nine-pairs": lambda: case_fqi_nine_pairs(),
    "dida-xgboost": lambda: case_dida("xgboost", 5),
    "dida-extra-trees": lambda: case_dida("extra-trees", 5),
    "dida-paper": lambda: case_dida("paper", 1),
}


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
    if results:
        write_result("learning", results)


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--case":
        run_case(sys.argv[2])
    else:
        main()

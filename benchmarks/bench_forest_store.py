"""Extra Trees forests on disk: the old joblib (pickle) file against the npz arrays that
replaced it (issue 23). Size, load time, and a check that the rebuilt forest predicts
bit for bit what the fitted one does.

Run (one thread; a trained expert folder, e.g. from ``fxdelay expert train``)::

    python benchmarks/bench_forest_store.py --expert reports/models/expert-XXXX/seed0 \\
        --data-dir data [--paper] [--out docs/results/bench/forest_store.json]

The forest is a real first DIDA iteration: the expert's labels on its training years at
the 10-s delay, fitted with the product's Extra Trees (or ``--paper``: the paper's 200
trees, one forest). Load times are the best of ``--repeat`` calls (wall and CPU seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import tempfile
import time
from pathlib import Path

import joblib
from timing import timed_cpu

from fxdelay.common.machine import git_commit, machine_facts
from fxdelay.common.manifest import library_versions, to_jsonable, write_json_atomic
from fxdelay.learning.dida import DIDA, DIDAConfig, expand_to_histories
from fxdelay.learning.expert import load_expert
from fxdelay.learning.forest_store import load_forests, save_forests
from fxdelay.learning.imitators import ExtraTreesParams, FeatureBlock
from fxdelay.market.market import build_market

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--expert", type=Path, required=True, help="a trained expert's folder")
    ap.add_argument("--data-dir", type=Path, default=Path("data"), help="the bar store")
    ap.add_argument("--delay-s", type=float, default=10.0, help="DIDA's delay (default 10)")
    ap.add_argument("--paper", action="store_true", help="the paper's forest (200 trees)")
    ap.add_argument("--repeat", type=int, default=5, help="load timings to take the best of")
    ap.add_argument("--out", type=Path, default=REPO / "docs/results/bench/forest_store.json")
    a = ap.parse_args()

    expert = load_expert(a.expert)
    ecfg = expert.config
    market_cfg = dataclasses.replace(ecfg.market, delay_s=a.delay_s)
    train = build_market(market_cfg, ecfg.train_years, data_dir=a.data_dir)
    valid = build_market(market_cfg, (ecfg.validation_year,), data_dir=a.data_dir)
    n_pending = market_cfg.n_pending
    params = ExtraTreesParams.paper() if a.paper else ExtraTreesParams()
    params = dataclasses.replace(params, threads=1)
    labels = expand_to_histories(expert.label_table(train, a.delay_s), n_pending)
    t0 = time.perf_counter()
    dida = DIDA(
        train.agent_features(),
        labels,
        DIDAConfig(iterations=1, imitator="extra-trees", params=params),
        n_pending,
    )
    first = dida.step()
    fit_s = time.perf_counter() - t0
    model, rows = first.model, first.rows
    forests = model.forests
    trees = sum(len(f.estimators_) for f in forests.values())
    nodes = sum(e.tree_.node_count for f in forests.values() for e in f.estimators_)

    with tempfile.TemporaryDirectory() as tmp:
        old, new = Path(tmp) / "forest.joblib", Path(tmp) / "forest.npz"
        t_old_save, _, _ = timed_cpu(lambda: joblib.dump(forests, old, compress=3))
        t_new_save, _, desc = timed_cpu(lambda: save_forests(new, forests))
        desc = json.loads(json.dumps(desc))  # as it reads back from forest.json
        old_s, old_cpu, _ = timed_cpu(lambda: joblib.load(old), a.repeat)
        new_s, new_cpu, back = timed_cpu(lambda: load_forests(new, desc, 1), a.repeat)
        sizes = {"joblib_bytes": old.stat().st_size, "npz_bytes": new.stat().st_size}

    block = FeatureBlock(valid.agent_features(), n_pending)
    identical = bool((model.table(block) == _table(back, block, model)).all())
    for key, f in forests.items():
        x = block.joint() if key is None else block.flat
        identical &= bool((f.predict_proba(x) == back[key].predict_proba(x)).all())

    out = {
        "what": "Extra Trees forest of a real DIDA iteration 1: joblib (pickle) vs npz arrays",
        "command": "python benchmarks/bench_forest_store.py "
        + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in vars(a).items() if k != "paper")
        + (" --paper" if a.paper else ""),
        "commit": git_commit() or "unknown",
        "machine": machine_facts(),
        "expert": str(a.expert),
        "expert_stage": ecfg.folder_name(),
        "train_years": list(ecfg.train_years),
        "validation_year": ecfg.validation_year,
        "delay_s": a.delay_s,
        "params": to_jsonable(params),
        "forests": len(forests),
        "trees": trees,
        "nodes": nodes,
        "buffer_rows": int(rows),
        "fit_s": round(fit_s, 2),
        **sizes,
        "size_ratio_npz_over_joblib": round(sizes["npz_bytes"] / sizes["joblib_bytes"], 3),
        "save_s": {"joblib": round(t_old_save, 3), "npz": round(t_new_save, 3)},
        "load_s": {"joblib": round(old_s, 4), "npz": round(new_s, 4)},
        "load_cpu_s": {"joblib": round(old_cpu, 4), "npz": round(new_cpu, 4)},
        "load_ratio_npz_over_joblib": round(new_s / old_s, 3),
        "repeat": a.repeat,
        "bit_identical_on_validation_year": identical,
        "threads": 1,
        "versions": library_versions(),
    }
    write_json_atomic(a.out, out)
    print(json.dumps({k: out[k] for k in ("trees", "nodes", "joblib_bytes", "npz_bytes")}))
    print(json.dumps({k: out[k] for k in ("load_s", "load_cpu_s", "save_s")}))
    print(f"bit-identical on {ecfg.validation_year}: {identical}; wrote {a.out}")


def _table(forests, block, like):
    im = type(like)(like.params, like.seed, like.n_pending)
    im.forests, im.iteration = forests, like.iteration
    return im.table(block)


if __name__ == "__main__":
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    main()

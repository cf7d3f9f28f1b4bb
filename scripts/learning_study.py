"""What learning can win back of the 10-s delay (issue 18): one resumable driver.

Run from the repository root, after importing the series and the tick folder::

    nice -n 19 python scripts/learning_study.py [STAGE ...] [--seeds 0 1 2 3 4]

Stages (all by default, in this order; each is skipped when its result file exists,
and every model is a cached stage under ``reports/models/``, so a killed run resumes):

- ``gap``: the construction argument, measured on 2019 (returns state, 07-17 UTC):
  how far the expert's labelled state at ``D_j + 10 s`` is from the agent's state at
  ``D_j`` in each label world, and how often that flips the expert's action (DIDA's
  label) against the naive expert's; on the tick days, how often each world's label
  agrees with the label computed on the real ticks.
- ``search``: the FQI settings search for delayed FQI, scored on 2018 only under the
  10-s linear fills (a reduced grid: see ``SEARCH``).
- ``main``: per seed, the expert, the 0-s imitator, DIDA at 10 s in each label world
  and delayed FQI under the linear and the calibrated fills; the 2019 daily returns of
  every policy under both fill models (DIDA and the imitator replayed: they train
  under the line; delayed FQI learns under the fill it is scored on).
- ``table``: the decomposition per label world and fill model, (a) (b) (c) (d) and
  DIDA - delayed FQI, per seed and for the seed-mean, with day-block intervals.
- ``latency``: naive expert, DIDA (bars world) and delayed FQI at 0-60 s under the
  linear fills, for the latency seeds.

DIDA runs ``ITERATIONS`` iterations here (the product default is 30): on this 2-core
machine shared by five engineers the study's 40 DIDA runs at 30 iterations would take
hours; Extra Trees DIDA's best 2018 validation came at iterations 2-4 of 5 in the bench
(docs/results/bench/learning.json), and every run keeps its best iteration on 2018.
Raw outputs go to ``reports/learning_2019/``; the small result files and a manifest
(command, commit, configuration, versions) to ``docs/results/learning_2019/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from fxdelay.backtest.compare import TERMS, compare_year
from fxdelay.backtest.engine import run_backtest
from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.common.manifest import library_versions, to_jsonable, write_json_atomic
from fxdelay.learning.construction import label_flips, state_gap
from fxdelay.learning.dida import DIDAConfig
from fxdelay.learning.fqi import FQIConfig
from fxdelay.learning.search import Candidate, best_candidate, run_search, summarise
from fxdelay.market import MarketConfig, build_market
from fxdelay.pipeline import Pipeline, RunConfig
from fxdelay.studies.decomposition import imitator0_table

ROOT = Path(__file__).resolve().parent.parent
RAW = ROOT / "reports" / "learning_2019"
OUT = ROOT / "docs" / "results" / "learning_2019"
YEAR, DELAY = 2019, 10.0
ITERATIONS = 5
WORLDS = ("bars", "bridge", "line")
FILLS = ("linear", "calibrated")
LATENCY = (0.0, 5.0, 10.0, 20.0, 30.0, 60.0)
TICK_DAYS = ("2019-02-04", "2019-02-05")
_base = Candidate(state="returns", iterations=4)
# the expert's chosen setting, then the discount and the leaf size one step each (the
# expert's search also moved the depth; cut for CPU on the shared machine)
SEARCH = (
    _base,
    dataclasses.replace(_base, gamma=0.5),
    dataclasses.replace(_base, min_child_weight=8000.0),
)
SEARCH_SEEDS = (0, 1)


def say(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# one thread everywhere (a shared 2-core machine); threads change speed, not the models
FQI_1T = dataclasses.replace(FQIConfig(), xgb=dataclasses.replace(FQIConfig().xgb, nthread=1))


def pipeline(world: str = "bars", seeds=(0,)) -> Pipeline:
    cfg = RunConfig(
        fqi=FQI_1T,
        dida=DIDAConfig(iterations=ITERATIONS).with_threads(1),
        seeds=tuple(seeds),
        label_world=world,
        sweep_iterations=ITERATIONS,
    )
    return Pipeline(cfg, progress=say)


# -- gap ---------------------------------------------------------------------------------


def stage_gap(seeds) -> None:
    pipe = pipeline()
    m = pipe.market(YEAR, price_model="linear")
    gaps = {w: state_gap(m, DELAY, w, seed=0) for w in WORLDS}
    per_world = {
        w: {
            "mean_abs_gap_pips": g["mean_abs_gap"],
            "mean_abs_gap_pips_per_feature": g["gap_per_feature"],
        }
        for w, g in gaps.items()
    }
    flips = []
    for seed in seeds:
        expert = pipe.expert(seed)
        for world in WORLDS:
            row = label_flips(expert, m, DELAY, world)
            if world == "bars":
                same = np.all(m.label_features(DELAY, "bars") == m.agent_features(), axis=-1)
                differs = expert.label_table(m, DELAY, "bars") != expert.table(m)
                row["states_identical_share"] = float(same.mean())
                row["label_differs_where_states_identical"] = int(differs[same].sum())
            flips.append(row)
        say(f"gap: seed {seed} done")
    fine = tick_day_agreement(pipe, seeds)
    doc = {
        "year": YEAR,
        "delay_s": DELAY,
        "what": "mean |state at D_j + 10 s in the world - state at D_j| per return feature, "
        "in pips, 2019 07-17 UTC, over every decision; feature sizes = mean |feature|",
        "feature_mean_abs_pips": gaps["bars"]["feature_mean_abs"],
        "worlds": per_world,
        "flips": flips,
        "tick_days": fine,
    }
    write_json_atomic(RAW / "gap.json", to_jsonable(doc))


def tick_day_agreement(pipe: Pipeline, seeds) -> list[dict]:
    """On the tick days: the share of (decision, position) labels of each world equal to
    the label on the real ticks, with a 95 % bootstrap interval over 30-minute blocks."""
    from scipy import stats as sps

    cfg = dataclasses.replace(pipe.config.train_market, price_model="fine")
    fine = build_market(cfg, YEAR)
    line = pipe.market(YEAR, price_model="linear")
    days = pd.DatetimeIndex([pd.Timestamp(d, tz="UTC") for d in TICK_DAYS])
    di_f, di_l = fine.days.get_indexer(days), line.days.get_indexer(days)
    agent = line.agent_features()[di_l][..., :-1].astype(np.float64)
    rows = [
        {
            "world": world,
            "mean_abs_gap_pips_on_tick_days": float(
                np.abs(
                    (fine if world == "fine" else line).label_features(DELAY, world)[
                        di_f if world == "fine" else di_l
                    ][..., :-1]
                    - agent
                ).mean()
            ),
        }
        for world in (*WORLDS, "fine")
    ]
    for seed in seeds:
        expert = pipe.expert(seed)
        truth = expert.label_table(fine, DELAY, "fine")[di_f]
        naive = expert.table(line)[di_l]
        rows.append(
            {"seed": seed, "world": "fine", "label_differs_share": float((truth != naive).mean())}
        )
        for world in WORLDS:
            lab = expert.label_table(line, DELAY, world)[di_l]
            agree = lab == truth  # (days, steps, positions)
            per_block = agree.reshape(len(days), -1, 30, 3).mean(axis=(2, 3)).ravel()
            ci = sps.bootstrap(
                (per_block,), np.mean, n_resamples=4999, rng=np.random.default_rng(0)
            ).confidence_interval
            rows.append(
                {
                    "seed": seed,
                    "world": world,
                    "agreement_with_ticks": float(agree.mean()),
                    "ci_low": float(ci.low),
                    "ci_high": float(ci.high),
                    "decisions": int(agree.shape[0] * agree.shape[1]),
                }
            )
    return rows


# -- search ------------------------------------------------------------------------------


def stage_search() -> FQIConfig:
    folder = RAW / "search_dfqi"
    scores = run_search(
        SEARCH,
        SEARCH_SEEDS,
        folder,
        market=MarketConfig(),
        fqi=FQI_1T,
        fill_delay_s=DELAY,
        progress=say,
    )
    summary = summarise(scores, iteration_counts=(4,))
    summary.to_csv(RAW / "search_dfqi_summary.csv", index=False)
    scores.to_csv(RAW / "search_dfqi_scores.csv", index=False)
    return chosen_fqi(summary)


def chosen_fqi(summary: pd.DataFrame | None = None) -> FQIConfig:
    if summary is None:
        summary = pd.read_csv(RAW / "search_dfqi_summary.csv")
    best = best_candidate(summary)
    base = FQI_1T
    xgb = dataclasses.replace(
        base.xgb, max_depth=int(best["max_depth"]), min_child_weight=float(best["min_child_weight"])
    )
    return dataclasses.replace(
        base, gamma=float(best["gamma"]), iterations=int(best["iterations"]), xgb=xgb
    )


# -- main --------------------------------------------------------------------------------


def _daily(market, table, delay) -> np.ndarray:
    return run_backtest(market, table, delay_s=delay).daily.to_numpy()


def stage_main(seeds, fqi: FQIConfig, worlds=WORLDS, fills=FILLS) -> None:
    pipes = {w: pipeline(w) for w in worlds}
    base = pipes["bars"]
    test = {f: base.market(YEAR, price_model=f) for f in FILLS}
    # priority order: what the main table under linear fills needs first
    plan = [("bars", "linear")]
    plan += [("bars", f) for f in fills if f != "linear"]
    plan += [(w, "linear") for w in worlds if w != "bars"]
    for world, fill in plan:
        for seed in seeds:
            path = RAW / "daily" / f"{world}_{fill}_seed{seed}.npz"
            if path.exists():
                continue
            t0 = time.perf_counter()
            expert = base.expert(seed)
            run0 = base.dida(seed, 0.0, full=True)
            run = pipes[world].dida(seed)
            dfqi = base.delayed_fqi(seed, DELAY, price_model=fill, fqi=fqi)
            m = test[fill]
            e_table = expert.table(m)
            out = {
                "expert": _daily(m, e_table, 0.0),
                "naive": _daily(m, e_table, DELAY),
                "imitator0": _daily(m, imitator0_table(base, run0, YEAR, DELAY), DELAY),
                "dida": _daily(m, pipes[world].dida_table(run, YEAR), DELAY),
                "dfqi": _daily(m, dfqi.table(m), DELAY),
                "dida_selected": np.array([run.selected]),
                "dfqi_iteration": np.array([dfqi.iteration]),
            }
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, **out)
            say(f"main: {world} world, {fill} fills, seed {seed}: {time.perf_counter() - t0:.0f} s")
    # the other label worlds under the calibrated fills are replays of their DIDA runs
    for world in worlds:
        if world == "bars":
            continue
        for seed in seeds:
            path = RAW / "daily" / f"{world}_calibrated_seed{seed}.npz"
            src = RAW / "daily" / f"bars_calibrated_seed{seed}.npz"
            if path.exists() or not src.exists():
                continue
            if not (RAW / "daily" / f"{world}_linear_seed{seed}.npz").exists():
                continue
            m = test["calibrated"]
            with np.load(src) as z:
                out = {k: z[k] for k in z.files}
            run = pipes[world].dida(seed)
            out["dida"] = _daily(m, pipes[world].dida_table(run, YEAR), DELAY)
            out["dida_selected"] = np.array([run.selected])
            np.savez(path, **out)


def stage_table(seeds) -> pd.DataFrame:
    cfg = BootstrapConfig()
    rows, words = [], {}
    for world in WORLDS:
        for fill in FILLS:
            files = [RAW / "daily" / f"{world}_{fill}_seed{s}.npz" for s in seeds]
            have = [s for s, p in zip(seeds, files, strict=True) if p.exists()]
            if len(have) < 2:
                continue
            daily, meta = {}, {}
            for s in have:
                with np.load(RAW / "daily" / f"{world}_{fill}_seed{s}.npz") as z:
                    for kind in ("expert", "naive", "imitator0", "dida", "dfqi"):
                        daily[f"{kind}_seed{s}"] = z[kind]
                    meta[s] = (int(z["dida_selected"][0]), int(z["dfqi_iteration"][0]))
            comp = compare_year(daily, have, cfg)
            for tag in [f"seed{s}" for s in have] + ["mean"]:
                for kind in comp.kinds:
                    iv = comp.returns[f"{kind}_{tag}"]
                    rows.append(_row(world, fill, len(have), tag, kind, iv))
                for term in TERMS:
                    if term in comp.terms:
                        rows.append(_row(world, fill, len(have), tag, term, comp.terms[term][tag]))
            for key, (m, sd) in comp.seed_spread.items():
                rows.append(
                    {
                        "world": world,
                        "fill_model": fill,
                        "seeds": len(have),
                        "seed": "mean ± std",
                        "quantity": key,
                        "estimate": m,
                        "std_over_seeds": sd,
                    }
                )
            words[f"{world}/{fill}"] = comp.sentences()
    table = pd.DataFrame(rows)
    table.to_csv(RAW / "decomposition.csv", index=False)
    write_json_atomic(RAW / "sentences.json", words)
    return table


def _row(world, fill, n, tag, quantity, iv) -> dict:
    return {
        "world": world,
        "fill_model": fill,
        "seeds": n,
        "seed": tag.removeprefix("seed"),
        "quantity": quantity,
        "estimate": iv.estimate,
        "ci_low": iv.low,
        "ci_high": iv.high,
        "p_value": iv.p_value,
    }


# -- latency -----------------------------------------------------------------------------


def stage_latency(seeds, fqi: FQIConfig) -> None:
    pipe = pipeline("bars")
    m = pipe.market(YEAR, price_model="linear")
    for delay in LATENCY:
        for seed in seeds:
            path = RAW / "latency" / f"d{delay:g}_seed{seed}.npz"
            if path.exists():
                continue
            expert = pipe.expert(seed)
            run = pipe.dida(seed, delay, full=delay == 0.0)
            learner = expert if delay == 0.0 else pipe.delayed_fqi(seed, delay, "linear", fqi)
            out = {
                "naive": _daily(m, expert.table(m), delay),
                "dida": _daily(m, pipe.dida_table(run, YEAR), delay),
                "dfqi": _daily(m, learner.table(m), delay),
            }
            path.parent.mkdir(parents=True, exist_ok=True)
            np.savez(path, **out)
            say(f"latency {delay:g}s seed {seed}: done")
    rows = []
    cfg = BootstrapConfig()
    for delay in LATENCY:
        have = [s for s in seeds if (RAW / "latency" / f"d{delay:g}_seed{s}.npz").exists()]
        if not have:
            continue
        daily = {}
        for s in have:
            with np.load(RAW / "latency" / f"d{delay:g}_seed{s}.npz") as z:
                for kind in ("naive", "dida", "dfqi"):
                    daily[f"{kind}_seed{s}"] = z[kind]
        comp = compare_year(daily, have, cfg)
        for tag in [f"seed{s}" for s in have] + ["mean"]:
            row = {"delay_s": delay, "seed": tag.removeprefix("seed"), "seeds": len(have)}
            for kind in ("naive", "dida", "dfqi"):
                iv = comp.returns[f"{kind}_{tag}"]
                row |= {
                    f"{kind}_pct": iv.estimate,
                    f"{kind}_ci_low": iv.low,
                    f"{kind}_ci_high": iv.high,
                }
            for term in ("dida_minus_naive", "dfqi_minus_naive", "dida_minus_dfqi"):
                iv = comp.terms[term][tag]
                row |= {
                    term: iv.estimate,
                    f"{term}_ci_low": iv.low,
                    f"{term}_ci_high": iv.high,
                    f"{term}_p": iv.p_value,
                }
            rows.append(row)
    pd.DataFrame(rows).to_csv(RAW / "latency.csv", index=False)


# -- publish -----------------------------------------------------------------------------


def publish(argv: list[str], fqi: FQIConfig | None) -> None:
    """Copy the small result files into docs/results/learning_2019/ with a manifest."""
    OUT.mkdir(parents=True, exist_ok=True)
    copied = []
    for name in (
        "gap.json",
        "decomposition.csv",
        "sentences.json",
        "latency.csv",
        "search_dfqi_summary.csv",
        "search_dfqi_scores.csv",
    ):
        src = RAW / name
        if src.exists():
            (OUT / name).write_bytes(src.read_bytes())
            copied.append(name)
    commit = subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()
    manifest = {
        "command": "python scripts/learning_study.py " + " ".join(argv),
        "commit": commit,
        "written": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "files": copied,
        "config": {
            "run": to_jsonable(pipeline().config),
            "dida_iterations": ITERATIONS,
            "label_worlds": list(WORLDS),
            "fill_models": list(FILLS),
            "delayed_fqi": to_jsonable(fqi) if fqi else None,
            "search": [dataclasses.asdict(c) for c in SEARCH],
            "search_seeds": list(SEARCH_SEEDS),
            "latency_delays_s": list(LATENCY),
        },
        "versions": library_versions(),
    }
    (OUT / "manifest.json").write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
    say(f"published {', '.join(copied)} to {OUT}")


def main(argv: list[str]) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument(
        "stages",
        nargs="*",
        default=["gap", "search", "main", "table", "latency", "publish"],
        help="stages to run (default all): gap search main table latency publish",
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--latency-seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument(
        "--worlds", nargs="+", default=list(WORLDS), help="label worlds of the main stage"
    )
    a = p.parse_args(argv)
    RAW.mkdir(parents=True, exist_ok=True)
    fqi = None
    for stage in a.stages:
        t0 = time.perf_counter()
        if stage == "gap" and not (RAW / "gap.json").exists():
            stage_gap(a.seeds)
        elif stage == "search":
            fqi = stage_search()
        elif stage == "main":
            fqi = fqi or chosen_fqi()
            stage_main(a.seeds, fqi, tuple(a.worlds))
        elif stage == "table":  # every seed with results, whatever --seeds says
            stage_table([0, 1, 2, 3, 4])
        elif stage == "latency":
            fqi = fqi or chosen_fqi()
            stage_latency(a.latency_seeds, fqi)
        elif stage == "publish":
            publish(
                argv, fqi or (chosen_fqi() if (RAW / "search_dfqi_summary.csv").exists() else None)
            )
        say(f"stage {stage}: {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main(sys.argv[1:])

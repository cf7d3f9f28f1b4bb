"""A small, documented search over FQI settings, scored on the validation year only.

Why a search at all: the first pipeline's experts made +3.42 and +0.71 % in 2019,
below what a first throwaway prototype had made, and their 2018 score swings by points
from one FQI iteration to the next (docs/design.md §6). Why this shape:

- every candidate is trained on the training years and scored on the *validation*
  year (2018 by default) only; the test year is never read here;
- every FQI iteration's validation return is kept, so the number of iterations is a
  search dimension at no extra cost (a candidate with ``K`` iterations is the first
  ``K`` of a longer run);
- a candidate's score is the mean, over seeds and over its last three iterations
  (``K - 2 .. K``), of the validation return. The pipeline then keeps the best
  iteration on 2018; scoring with that maximum would reward the candidates whose
  score swings most. The plateau mean rewards settings whose late iterations are
  good *and* stable;
- results are checkpointed one (candidate, seed) file at a time, so an interrupted
  search resumes where it stopped.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from fxdelay.backtest.engine import run_backtest
from fxdelay.backtest.stats import score_row
from fxdelay.common.errors import ConfigError
from fxdelay.common.manifest import config_hash, read_json, write_json_atomic, write_manifest
from fxdelay.learning.fqi import FQIConfig, QModel, fit_fqi
from fxdelay.market.config import MarketConfig
from fxdelay.market.market import Market, build_market

PLATEAU = 3  # iterations averaged in a candidate's score


@dataclass(frozen=True)
class Candidate:
    """One FQI setting of the search; ``iterations`` is the longest run trained."""

    gamma: float = 0.9
    max_depth: int = 4
    min_child_weight: float = 2000.0
    window: int = 60
    iterations: int = 12
    # "lags" (the last ``window`` one-minute changes), "returns" (cumulative changes over
    # the market's ``returns_minutes``, window unused) or "lags+returns" (both)
    state: str = "lags"

    def __post_init__(self) -> None:
        if self.window < 1 or self.max_depth < 1 or self.iterations < PLATEAU:
            raise ConfigError(
                f"a search candidate needs window >= 1, depth >= 1 and >= {PLATEAU} iterations"
            )

    @property
    def setting(self) -> str:
        """The name without the iteration count (the paper's lag state is unmarked)."""
        s = f"g{self.gamma:g}_d{self.max_depth}_mcw{self.min_child_weight:g}_w{self.window}"
        return s if self.state == "lags" else f"{s}_{self.state.replace('+', '-')}"

    @property
    def name(self) -> str:
        return f"{self.setting}_k{self.iterations}"

    def fqi(self, base: FQIConfig) -> FQIConfig:
        xgb = dataclasses.replace(
            base.xgb, max_depth=self.max_depth, min_child_weight=self.min_child_weight
        )
        return dataclasses.replace(base, gamma=self.gamma, iterations=self.iterations, xgb=xgb)

    def market(self, base: MarketConfig) -> MarketConfig:
        """The base market with this state (set explicitly: the base's default state
        must not leak into a candidate that names another)."""
        return dataclasses.replace(base, window=self.window, state=self.state, delay_s=0.0)


def default_grid(iterations: int = 12) -> list[Candidate]:
    """Stage 1 of the documented grid: the old default (gamma 0.9, depth 4,
    min_child_weight 2000, the paper's state of 60 one-minute lags), then gamma, the
    lag window and the state (cumulative changes "returns", "lags+returns") changed one
    at a time. The iteration counts ``4, 8, 12`` are read off every run. Small on purpose:
    the machine has two cores shared by five jobs."""
    base = Candidate(iterations=iterations)
    r = dataclasses.replace
    return [
        base,
        r(base, gamma=0.5),
        r(base, gamma=0.99),
        r(base, window=15),
        r(base, window=30),
        r(base, state="returns"),
        r(base, state="lags+returns"),
    ]


def second_stage(leader: Candidate, iterations: int = 6) -> list[Candidate]:
    """Stage 2: around stage 1's leader, the tree depth, min_child_weight and (for a lag
    state) a shorter window changed one at a time (``iterations`` each, scored on the
    first seed only: exploratory; the default is chosen among settings scored on at
    least two seeds, see :func:`best_candidate`)."""
    base = dataclasses.replace(leader, iterations=iterations)
    r = dataclasses.replace
    out = [
        r(base, max_depth=2),
        r(base, max_depth=6),
        r(base, min_child_weight=500.0),
        r(base, min_child_weight=8000.0),
    ]
    if base.state != "returns":  # the window is part of the state only with lags
        out.append(r(base, window=max(1, base.window // 3)))
    return [c for c in out if c.setting != leader.setting]


def _checkpoint(folder: Path, cand: Candidate, seed: int) -> Path:
    return folder / "runs" / f"{cand.name}_seed{seed}.json"


def _finished(folder: Path, cand: Candidate, seed: int) -> bool:
    """A run of the same setting and seed at least as long counts: FQI's first k
    iterations do not depend on how many follow."""
    for path in (folder / "runs").glob(f"{cand.setting}_k*_seed{seed}.json"):
        k = path.name.removeprefix(f"{cand.setting}_k").split("_seed")[0]
        if k.isdigit() and int(k) >= cand.iterations:
            return True
    return False


def run_search(
    candidates: Sequence[Candidate],
    seeds: Sequence[int],
    folder: Path,
    *,
    market: MarketConfig | None = None,
    fqi: FQIConfig | None = None,
    train_years: Iterable[int] = (2016, 2017),
    validation_year: int = 2018,
    data_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
    fill_delay_s: float = 0.0,
) -> pd.DataFrame:
    """Train every (candidate, seed) not yet checkpointed under ``folder``; return every
    iteration's validation score as a long table. With ``fill_delay_s`` the candidates
    are delayed FQI (:mod:`fxdelay.learning.delayed_fqi`): rewards paid at the fills that
    many seconds after each decision under the base market's price model, and scored
    on the validation year under that delay."""
    say = progress or (lambda _m: None)
    base_market = market or MarketConfig()
    base_fqi = fqi or FQIConfig()
    train_years = tuple(sorted(train_years))
    if validation_year in train_years:
        raise ConfigError(f"validation year {validation_year} is also a training year")
    folder = Path(folder)
    markets: dict[tuple[MarketConfig, tuple[int, ...]], Market] = {}

    def get_market(cfg: MarketConfig, years: tuple[int, ...]) -> Market:
        key = (cfg, years)  # the whole config: window and state both shape the features
        if key not in markets:
            markets[key] = build_market(
                cfg, years, data_dir=None if data_dir is None else str(data_dir)
            )
        return markets[key]

    folder.mkdir(parents=True, exist_ok=True)
    for cand in candidates:
        mcfg = cand.market(base_market)
        fcfg = cand.fqi(base_fqi)
        for seed in seeds:
            path = _checkpoint(folder, cand, seed)
            if _finished(folder, cand, seed):
                continue
            train = get_market(mcfg, train_years)
            val = get_market(mcfg, (validation_year,))
            t0 = time.perf_counter()
            rows = _score_run(train, val, fcfg, seed, fill_delay_s)
            write_json_atomic(
                path,
                {
                    "candidate": dataclasses.asdict(cand),
                    "name": cand.name,
                    "seed": seed,
                    "key": config_hash(
                        {"market": mcfg, "fqi": fcfg}
                        | ({"fill_delay_s": fill_delay_s} if fill_delay_s else {})
                    ),
                    "fill_delay_s": fill_delay_s,
                    "scores": rows,
                    "train_seconds": round(time.perf_counter() - t0, 1),
                },
            )
            last = rows[-1]["validation_return_pct"]
            say(
                f"search {cand.name} seed {seed}: {time.perf_counter() - t0:.0f} s, "
                f"last iteration {last:+.2f} %, best {max(r['validation_return_pct'] for r in rows):+.2f} %"
            )
    # written last, listing every checkpoint with its checksum (a stage is finished only
    # when its manifest says so)
    write_manifest(
        folder,
        kind="fqi-search",
        config={"market": base_market, "fqi": base_fqi},
        candidates=[dataclasses.asdict(c) for c in candidates],
        seeds=list(seeds),
        train_years=list(train_years),
        validation_year=validation_year,
        fill_delay_s=fill_delay_s,
        score=f"mean validation return over seeds and the last {PLATEAU} iterations",
    )
    return load_search(folder)


def _score_run(
    train: Market, val: Market, fcfg: FQIConfig, seed: int, fill_delay_s: float = 0.0
) -> list[dict[str, Any]]:
    """Train one FQI run; every iteration's validation return (undelayed, or under the
    delayed fills of a delayed FQI)."""
    ret, cost = train.returns_and_costs(fill_delay_s)
    _, vcost = val.returns_and_costs(0.0)
    vfeat = val.agent_features()
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()

    def score(k: int, model: QModel) -> float:
        table = model.greedy_table(vfeat, vcost[:, :-1])
        res = run_backtest(val, table, delay_s=fill_delay_s)
        rows.append(
            {
                "iteration": k,
                **score_row(res.stats, "validation", "return_pct", "trades_per_day"),
                "elapsed_s": round(time.perf_counter() - t0, 1),
            }
        )
        return float(rows[-1]["validation_return_pct"])

    fit_fqi(train.agent_features(), ret, cost, fcfg, seed=seed, score=score)
    return rows


def load_search(folder: Path) -> pd.DataFrame:
    """Every checkpointed iteration score: one row per (candidate, seed, iteration)."""
    rows = []
    for path in sorted((Path(folder) / "runs").glob("*.json")):
        run = read_json(path)
        for r in run["scores"]:
            cand = {"state": "lags", **run["candidate"]}  # runs from before the state field
            rows.append({**cand, "name": run["name"], "seed": run["seed"], **r})
    if not rows:
        raise ConfigError(f"no finished search runs under {folder}")
    return pd.DataFrame(rows)


def summarise(scores: pd.DataFrame, iteration_counts: Sequence[int] = (4, 8, 12)) -> pd.DataFrame:
    """One row per (setting, K): the plateau score (mean over seeds of the mean of
    iterations K-2..K), its spread over seeds, and the best-iteration score the
    pipeline's selection would see (optimistic: a maximum of noisy values). ``seeds``
    says how many seeds a row rests on (a second-stage candidate may have fewer)."""
    out = []
    scores = scores.assign(setting=scores["name"].str.rsplit("_k", n=1).str[0])
    # FQI's iteration k does not depend on how many iterations follow it, so runs of one
    # setting trained to different lengths share their first iterations: keep, per seed,
    # the longest run
    longest = scores.groupby(["setting", "seed"])["iterations"].transform("max")
    scores = scores[scores["iterations"] == longest]
    for setting, g in scores.groupby("setting"):
        for k in iteration_counts:
            if k < PLATEAU:
                continue
            have = g.groupby("seed")["iteration"].max()
            seeds = have[have >= k].index
            if len(seeds) == 0:
                continue
            g_k = g[g["seed"].isin(seeds)]
            window = g_k[(g_k["iteration"] > k - PLATEAU) & (g_k["iteration"] <= k)]
            per_seed = window.groupby("seed")["validation_return_pct"].mean()
            best = g_k[g_k["iteration"] <= k].groupby("seed")["validation_return_pct"].max()
            first = g.iloc[0]
            out.append(
                {
                    "candidate": f"{setting}_K{k}",
                    "gamma": first["gamma"],
                    "max_depth": int(first["max_depth"]),
                    "min_child_weight": first["min_child_weight"],
                    "window": int(first["window"]),
                    "state": first["state"],
                    "iterations": k,
                    "seeds": len(per_seed),
                    "score": float(per_seed.mean()),
                    "score_std_over_seeds": float(per_seed.std(ddof=1))
                    if len(per_seed) > 1
                    else float("nan"),
                    "best_iteration_score": float(best.mean()),
                    "trades_per_day": float(window["validation_trades_per_day"].mean()),
                }
            )
    table = pd.DataFrame(out).sort_values("score", ascending=False).reset_index(drop=True)
    return table


def best_candidate(summary: pd.DataFrame, min_seeds: int = 2) -> pd.Series:
    """The highest plateau score among rows resting on at least ``min_seeds`` seeds (one
    seed's score swings by points between iterations: not enough to change a default)."""
    ok = summary[summary["seeds"] >= min_seeds]
    if ok.empty:
        raise ConfigError("no candidate has enough finished seeds to choose from")
    return ok.iloc[int(np.argmax(ok["score"].to_numpy()))]


COUNTS = (4, 8, 12)  # the iteration counts each run is read off at


def two_stage_search(
    seeds: Sequence[int],
    folder: Path,
    *,
    max_iterations: int = 12,
    stage2_iterations: int = 6,
    **common: Any,
) -> pd.DataFrame:
    """The documented search (``fxdelay expert search``): stage 1 is
    :func:`default_grid` on every seed; stage 2 is :func:`second_stage` around stage
    1's leader (:func:`best_candidate` of its summary), on the first seed only.
    ``common`` are :func:`run_search`'s keywords (market, FQI, years, store,
    progress). Returns every score of both stages; checkpointed like ``run_search``."""
    say = common.get("progress") or (lambda _m: None)
    stage1 = run_search(default_grid(max_iterations), seeds, folder, **common)
    lead = best_candidate(summarise(stage1, COUNTS))
    leader = Candidate(
        gamma=float(lead["gamma"]),
        max_depth=int(lead["max_depth"]),
        min_child_weight=float(lead["min_child_weight"]),
        window=int(lead["window"]),
        state=str(lead["state"]),
        iterations=stage2_iterations,
    )
    say(f"search stage 2 around {leader.setting} on seed {seeds[0]}")
    return run_search(second_stage(leader, stage2_iterations), seeds[:1], folder, **common)


def save_search(scores: pd.DataFrame, folder: Path) -> pd.DataFrame:
    """Write ``scores.csv`` and ``summary.csv`` into ``folder``; returns the summary."""
    summary = summarise(scores, COUNTS)
    scores.to_csv(Path(folder) / "scores.csv", index=False)
    summary.to_csv(Path(folder) / "summary.csv", index=False)
    return summary


__all__ = [
    "COUNTS",
    "Candidate",
    "PLATEAU",
    "best_candidate",
    "default_grid",
    "second_stage",
    "load_search",
    "run_search",
    "save_search",
    "summarise",
    "two_stage_search",
]

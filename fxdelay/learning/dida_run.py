"""A DIDA training run on the real market, with what it keeps on disk.

Keeping every iteration's forest is what makes a naive implementation cost hours
and tens of GB (DESIGN.md, issue 6). What selection, heatmaps and reports need is
each iteration's *action table* on the training, validation and test years (int8,
a few MB compressed), so those are computed while the model is in memory. Of the
models, the boosted imitator keeps its one booster (every iteration is a prefix of
its rounds, a few MB in all); Extra Trees keep only the selected forest.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fxdelay.backtest.engine import run_backtest
from fxdelay.common.errors import ModelError
from fxdelay.common.manifest import (
    config_hash,
    read_json,
    staged_dir,
    to_jsonable,
    write_json_atomic,
    write_manifest,
)
from fxdelay.learning.dida import (
    DIDAConfig,
    expand_to_histories,
    imitation_agreement,
    predict_table,
    run_dida,
)
from fxdelay.learning.expert import Expert, ExpertConfig
from fxdelay.learning.imitators import imitator_class, load_imitator
from fxdelay.market.market import Market


@dataclass(frozen=True)
class DIDARunConfig:
    expert: ExpertConfig
    dida: DIDAConfig
    delay_s: float
    seed: int

    def key(self) -> dict:
        d = {
            "expert": self.expert.key(),
            "dida": to_jsonable(self.dida),
            "delay_s": self.delay_s,
            "seed": self.seed,
        }
        d["dida"]["params"].pop("threads", None)  # threads change speed, not the model
        return d

    def folder(self, root: Path) -> Path:
        return root / "models" / f"dida-{config_hash(self.key())}" / f"seed{self.seed}"


@dataclass
class DIDARun:
    """A finished DIDA run: per-iteration validation scores and action tables."""

    folder: Path
    config: DIDARunConfig
    scores: list[dict]
    selected: int  # 1-based iteration chosen on the validation year
    years: list[int] = field(default_factory=list)

    def tables(self, year: int | str) -> np.ndarray:
        """``(iterations, D, N, 3**n)`` the imitator's table of every iteration on ``year``
        (``"train"`` for the training years)."""
        path = self.folder / f"tables_{year}.npz"
        if not path.exists():
            raise ModelError(f"DIDA run {self.folder} has no action tables for {year}")
        with np.load(path) as z:
            return z["tables"]

    def has_year(self, year: int | str) -> bool:
        return (self.folder / f"tables_{year}.npz").exists()

    def action_table(
        self,
        year: int | str,
        iteration: int | None = None,
        market: Callable[[], Market] | None = None,
    ) -> np.ndarray:
        """DIDA's action table ``(D, N, 3**n)`` for ``year`` at ``iteration`` (default:
        the selected one); the one place that decides where it comes from.

        ``"train"`` (or the only training year) is the training tables; a year
        tabulated at training time is read from disk; any other year is predicted
        with the kept model, on the market ``market()`` builds.
        """
        k = iteration or self.selected
        if not 1 <= k <= self.config.dida.iterations:
            raise ModelError(
                f"DIDA run {self.folder} has iterations 1-{self.config.dida.iterations}, not {k}"
            )
        train_years = tuple(self.config.expert.train_years)
        if year != "train" and int(year) in train_years:
            if len(train_years) > 1:
                raise ModelError(
                    "DIDA's training tables cover all training years together "
                    f"({', '.join(map(str, train_years))}); pick a test or validation year"
                )
            year = "train"
        if self.has_year(year):
            return self.tables(year)[k - 1]
        if market is None:
            raise ModelError(f"DIDA run {self.folder} has no action tables for {year}")
        m = market()
        n_pending = m.config.with_delay(self.config.delay_s).n_pending
        return predict_table(self.model(k), m.agent_features(), n_pending)

    def table(self, year: int | str, iteration: int | None = None) -> np.ndarray:
        return self.action_table(year, iteration)

    def model(self, iteration: int | None = None):
        """The imitator of an iteration (default: the selected one), loaded from disk."""
        k = iteration or self.selected
        d = self.config.dida
        n_pending = self.config.expert.market.with_delay(self.config.delay_s).n_pending
        return load_imitator(d.imitator, self.folder, d.params, self.config.seed, n_pending, k)

    def disk_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.folder.rglob("*") if p.is_file())


def load_dida_run(config: DIDARunConfig, root: Path) -> DIDARun | None:
    folder = config.folder(root)
    man_path = folder / "manifest.json"
    if not man_path.exists():
        return None
    man = read_json(man_path)
    if json.dumps(man["key"], sort_keys=True) != json.dumps(config.key(), sort_keys=True):
        raise ModelError(f"the DIDA run in {folder} was trained with a different configuration")
    return DIDARun(
        folder,
        config,
        read_json(folder / "scores.json"),
        int(man["selected_iteration"]),
        man["years"],
    )


def train_dida_run(
    config: DIDARunConfig,
    expert: Expert,
    train: Market,
    validation: Market,
    others: list[Market],
    root: Path,
    keep_model: bool = True,
    progress: Callable[[str], None] | None = None,
) -> DIDARun:
    """Train DIDA for one expert; score each iteration under the delay on ``validation``;
    store the tables of every iteration on train, validation and ``others``."""
    say = progress or (lambda _m: None)
    delay = config.delay_s
    n_pending = train.config.with_delay(delay).n_pending
    labels = expand_to_histories(expert.label_table(train, delay), n_pending)
    # the expert's labels on the validation year: the held-out agreement of each iteration
    val_labels = expand_to_histories(expert.label_table(validation, delay), n_pending)
    markets = {validation.years[0]: validation, **{m.years[0]: m for m in others}}
    feats = {y: m.agent_features() for y, m in markets.items()}
    tables: dict[int | str, list[np.ndarray]] = {"train": [], **{y: [] for y in markets}}
    scores: list[dict] = []
    train_tables: list[np.ndarray] = []
    best = {"score": -np.inf, "iteration": 0, "model": None}
    last: dict = {"model": None}
    started = time.perf_counter()

    def on_iteration(it, predicted: dict[str, np.ndarray]) -> None:
        for y in markets:
            tables[y].append(predicted[str(y)])
        res = run_backtest(validation, tables[validation.years[0]][-1], delay_s=delay)
        fit_res = run_backtest(train, train_tables[-1], delay_s=delay)
        row = {
            "iteration": it.iteration,
            "beta": it.beta,
            "buffer_rows": it.rows,
            "buffer_visits": it.weight,
            "fit_s": round(it.fit_s, 2),
            "predict_s": round(it.predict_s, 2),
            "validation_return_pct": float(res.stats["Return [%]"]),
            "validation_trades_per_day": float(res.stats["Trades per Day"]),
            **{
                f"validation_{k}": v
                for k, v in imitation_agreement(
                    tables[validation.years[0]][-1], val_labels, n_pending
                ).items()
            },
            "train_return_pct": float(fit_res.stats["Return (Ann.) [%]"]),
            "elapsed_s": round(time.perf_counter() - started, 1),
        }
        scores.append(row)
        last["model"] = it.model
        if row["validation_return_pct"] > best["score"]:
            best.update(
                score=row["validation_return_pct"],
                iteration=it.iteration,
                model=it.model if keep_model else None,
            )
        say(
            f"DIDA seed {config.seed} delay {delay:g}s: iteration {it.iteration}/{config.dida.iterations}: "
            f"validation {row['validation_return_pct']:+.2f} %, {row['validation_trades_per_day']:.1f} trades/day, "
            f"agreement {row['validation_agreement_expert_path']:.3f} (expert path) / "
            f"{row['validation_agreement_own_path']:.3f} (own path), "
            f"{it.rows:,} rows, fit {it.fit_s:.1f} s, tables {it.predict_s:.1f} s ({row['elapsed_s']:.0f} s)"
        )

    run_dida(
        train.agent_features(),
        labels,
        config.dida,
        n_pending,
        seed=config.seed,
        on_iteration=on_iteration,
        keep_tables=train_tables,
        extra={str(y): f for y, f in feats.items()},
    )
    final = config.folder(root)
    with staged_dir(final) as tmp:
        np.savez_compressed(tmp / "tables_train.npz", tables=np.stack(train_tables))
        for y in markets:
            np.savez_compressed(tmp / f"tables_{y}.npz", tables=np.stack(tables[y]))
        if imitator_class(config.dida.imitator).saves_all_iterations:
            last["model"].save(tmp)  # holds every iteration
        elif keep_model and best["model"] is not None:
            best["model"].save(tmp)  # the only forest a later command can need
        write_json_atomic(tmp / "scores.json", scores)
        write_manifest(
            tmp,
            kind="dida",
            config=config,
            key=config.key(),
            selected_iteration=int(best["iteration"]),
            years=sorted(markets),
            train_years=train.years,
            expert_iteration=expert.iteration,
            train_seconds=round(time.perf_counter() - started, 1),
        )
    return DIDARun(final, config, scores, int(best["iteration"]), sorted(markets))

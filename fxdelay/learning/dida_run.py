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
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import joblib
import numpy as np
import xgboost as xgb

from fxdelay.backtest.engine import run_backtest
from fxdelay.common.errors import ModelError
from fxdelay.common.integrity import (
    DamagedFileError,
    check_file,
    check_listed,
    file_record,
    read_verified,
)
from fxdelay.common.lock import resume_path
from fxdelay.common.manifest import (
    config_hash,
    read_json,
    staged_dir,
    to_jsonable,
    write_json_atomic,
    write_manifest,
)
from fxdelay.learning.dida import (
    BoostedPolicy,
    DIDAConfig,
    DIDAState,
    expand_to_histories,
    predict_table,
    run_dida,
)
from fxdelay.learning.expert import Expert, ExpertConfig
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
        d["dida"]["trees"].pop("n_jobs", None)
        d["dida"]["boosted"].pop("nthread", None)
        return d

    def folder(self, root: Path) -> Path:
        return root / "models" / f"dida-{config_hash(self.key())}" / f"seed{self.seed}"


@dataclass
class DIDARun:
    """A finished DIDA run: per-iteration validation scores and action tables.

    Its files were checked against the manifest's sizes and hashes when it was loaded
    (``manifest``); a file that cannot be read later still raises
    :class:`DamagedFileError` naming it, never a numpy or XGBoost traceback.
    """

    folder: Path
    config: DIDARunConfig
    scores: list[dict]
    selected: int  # 1-based iteration chosen on the validation year
    years: list[int] = field(default_factory=list)
    manifest: dict = field(default_factory=dict, repr=False)

    def _file(self, name: str) -> Path:
        if self.manifest:
            return check_listed(self.folder, self.manifest, name)
        return self.folder / name

    def _listed(self, name: str) -> bool:
        if self.manifest:
            return name in self.manifest.get("files", {})
        return (self.folder / name).exists()

    def tables(self, year: int | str) -> np.ndarray:
        """``(iterations, D, N, 3**n)`` the imitator's table of every iteration on ``year``
        (``"train"`` for the training years)."""
        name = f"tables_{year}.npz"
        if not self._listed(name):
            raise ModelError(f"DIDA run {self.folder} has no action tables for {year}")
        path = self._file(name)
        try:
            with np.load(path) as z:
                return z["tables"]
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise DamagedFileError(path, f"numpy cannot read it: {exc}") from None

    def table(self, year: int | str, iteration: int | None = None) -> np.ndarray:
        return self.tables(year)[(iteration or self.selected) - 1]

    def has_year(self, year: int) -> bool:
        return self._listed(f"tables_{year}.npz")

    def model(self, iteration: int | None = None):
        """The imitator of an iteration (default: the selected one), loaded from disk."""
        k = iteration or self.selected
        if self._listed("imitator.ubj"):
            path = self._file("imitator.ubj")
            booster = xgb.Booster()
            try:
                booster.load_model(path)
            except xgb.core.XGBoostError:
                raise DamagedFileError(path, "XGBoost cannot read it") from None
            return BoostedPolicy(booster, k * self.config.dida.boosted.rounds)
        if self._listed("model_selected.joblib") and k == self.selected:
            path = self._file("model_selected.joblib")
            try:
                return joblib.load(path)
            except Exception as exc:  # joblib/pickle raise many types on a damaged file
                raise DamagedFileError(
                    path, f"joblib cannot read it: {type(exc).__name__}"
                ) from None
        raise ModelError(f"DIDA run {self.folder} kept no model for iteration {k}")

    def predict_year(self, market: Market, iteration: int | None = None) -> np.ndarray:
        """An iteration's table on a year that was not in the store at training time."""
        n_pending = market.config.with_delay(self.config.delay_s).n_pending
        return predict_table(self.model(iteration), market.agent_features(), n_pending)


def read_dida_run(config: DIDARunConfig, folder: Path, manifest: dict | None = None) -> DIDARun:
    """The DIDA run in ``folder``, its files checked against its manifest (pass
    ``manifest`` when the folder was just verified). Damage raises
    :class:`DamagedFileError`; a run of another configuration, :class:`ModelError`."""
    folder = Path(folder)
    man = manifest if manifest is not None else read_verified(folder, kind="dida")
    if json.dumps(man.get("key"), sort_keys=True) != json.dumps(config.key(), sort_keys=True):
        raise ModelError(f"the DIDA run in {folder} was trained with a different configuration")
    try:
        selected, years = int(man["selected_iteration"]), list(man["years"])
    except (KeyError, TypeError, ValueError):
        raise DamagedFileError(
            folder / "manifest.json", "its run description is malformed"
        ) from None
    scores = read_json(check_listed(folder, man, "scores.json"))
    return DIDARun(folder, config, scores, selected, years, man)


def load_dida_run(config: DIDARunConfig, root: Path) -> DIDARun | None:
    """The finished run of ``config`` under ``root``, or None when none was built."""
    folder = config.folder(root)
    if not folder.exists():
        return None
    return read_dida_run(config, folder)


_PROGRESS = "progress.json"


@dataclass
class _Resumed:
    state: DIDAState
    tables: dict[int | str, list[np.ndarray]]
    scores: list[dict]
    best: dict
    files: dict[str, dict]


def _read_checkpoint(ckpt: Path, config: DIDARunConfig, years: list, say) -> _Resumed | None:
    """The finished iterations a killed run left in ``ckpt``: each iteration's tables,
    and the state after the last one, every file checked against its recorded hash."""
    if not (ckpt / _PROGRESS).exists():
        return None
    try:
        prog = read_json(ckpt / _PROGRESS)
        if prog.get("key") != json.loads(json.dumps(config.key())):
            return None
        files = prog["files"]
        for name, record in files.items():
            check_file(ckpt / name, record)
        done = int(prog["iteration"])
        tables: dict[int | str, list[np.ndarray]] = {y: [] for y in ["train", *years]}
        for k in range(1, done + 1):
            with np.load(ckpt / f"it{k:03d}.npz") as z:
                for y in tables:
                    tables[y].append(z[f"t_{y}"])
        with np.load(ckpt / f"state{done:03d}.npz") as z:
            weights, imitator = z["weights"], z["imitator"]
        booster = None
        if (ckpt / f"booster{done:03d}.ubj").exists():
            booster = xgb.Booster()
            booster.load_model(ckpt / f"booster{done:03d}.ubj")
            booster.set_param({"nthread": config.dida.boosted.nthread})
        best = dict(prog["best"])
        best["model"] = joblib.load(ckpt / best["file"]) if best.get("file") else None
        if booster is not None:
            best["model"] = None
    except DamagedFileError as err:
        say(f"{err.path} is damaged ({err.reason}): not resuming from it, DIDA starts over")
        return None
    except Exception as exc:  # numpy/XGBoost/joblib raise many types on a bad file
        say(f"the DIDA checkpoint in {ckpt} is unreadable ({type(exc).__name__}): DIDA starts over")
        return None
    state = DIDAState(done, weights, prog["rng_state"], imitator, booster)
    say(
        f"DIDA seed {config.seed} delay {config.delay_s:g}s: resuming after iteration {done} from {ckpt}"
    )
    return _Resumed(state, tables, list(prog["scores"]), best, files)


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
    store the tables of every iteration on train, validation and ``others``.

    Each finished iteration is checkpointed in a hidden folder beside the stage (its
    tables, the buffer's visit counts, the generator's state, the booster; then a
    progress file naming them with their hashes, written last). A run killed at any
    instant resumes after the last finished iteration and ends identical to an
    uninterrupted one. Callers hold the stage's lock.
    """
    say = progress or (lambda _m: None)
    delay = config.delay_s
    n_pending = train.config.with_delay(delay).n_pending
    labels = expand_to_histories(expert.label_table(train, delay), n_pending)
    markets = {validation.years[0]: validation, **{m.years[0]: m for m in others}}
    feats = {y: m.agent_features() for y, m in markets.items()}
    final = config.folder(root)
    ckpt = resume_path(final)
    resumed = _read_checkpoint(ckpt, config, list(markets), say)
    if resumed is None:
        shutil.rmtree(ckpt, ignore_errors=True)
    ckpt.mkdir(parents=True, exist_ok=True)
    tables: dict[int | str, list[np.ndarray]] = (
        resumed.tables if resumed else {"train": [], **{y: [] for y in markets}}
    )
    train_tables = tables["train"]
    scores: list[dict] = resumed.scores if resumed else []
    files: dict[str, dict] = resumed.files if resumed else {}
    best = resumed.best if resumed else {"score": -np.inf, "iteration": 0, "model": None}
    last: dict = {"model": None}
    if resumed and resumed.state.booster is not None:
        last["model"] = BoostedPolicy(
            resumed.state.booster, resumed.state.iteration * config.dida.boosted.rounds
        )
    started = time.perf_counter()
    offset = float(scores[-1]["elapsed_s"]) if scores else 0.0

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
            "train_return_pct": float(fit_res.stats["Return (Ann.) [%]"]),
            "elapsed_s": round(offset + time.perf_counter() - started, 1),
        }
        scores.append(row)
        last["model"] = it.model
        if row["validation_return_pct"] > best["score"]:
            best.update(
                score=row["validation_return_pct"],
                iteration=it.iteration,
                model=it.model if keep_model else None,
                file=None,
            )
            if keep_model and not isinstance(it.model, BoostedPolicy):
                best["file"] = f"best{it.iteration:03d}.joblib"
                joblib.dump(it.model, ckpt / best["file"], compress=3)

    def on_state(state: DIDAState) -> None:
        i = state.iteration
        new = [f"it{i:03d}.npz", f"state{i:03d}.npz"]
        np.savez_compressed(ckpt / new[0], **{f"t_{y}": tables[y][-1] for y in ["train", *markets]})
        np.savez_compressed(ckpt / new[1], weights=state.weights, imitator=state.imitator)
        if state.booster is not None:
            new.append(f"booster{i:03d}.ubj")
            state.booster.save_model(ckpt / new[-1])
        if best.get("file") == f"best{i:03d}.joblib":
            new.append(best["file"])
        stale = [n for n in files if n.startswith(("state", "booster", "best")) and n not in new]
        stale = [n for n in stale if n != best.get("file")]
        for name in new:
            files[name] = file_record(ckpt / name)
        for name in stale:
            files.pop(name)
        write_json_atomic(
            ckpt / _PROGRESS,
            {
                "key": config.key(),
                "iteration": i,
                "rng_state": state.rng_state,
                "scores": scores,
                "best": {k: v for k, v in best.items() if k != "model"},
                "files": files,
            },
        )
        for name in stale:  # only once the progress file no longer names them
            (ckpt / name).unlink(missing_ok=True)
        row = scores[-1]
        say(
            f"DIDA seed {config.seed} delay {delay:g}s: iteration {i}/{config.dida.iterations}: "
            f"validation {row['validation_return_pct']:+.2f} %, {row['validation_trades_per_day']:.1f} trades/day, "
            f"{row['buffer_rows']:,} rows, fit {row['fit_s']:.0f} s ({row['elapsed_s']:.0f} s)"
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
        resume=resumed.state if resumed else None,
        on_state=on_state,
    )
    with staged_dir(final) as tmp:
        np.savez_compressed(tmp / "tables_train.npz", tables=np.stack(train_tables))
        for y in markets:
            np.savez_compressed(tmp / f"tables_{y}.npz", tables=np.stack(tables[y]))
        if isinstance(last["model"], BoostedPolicy):
            last["model"].booster.save_model(tmp / "imitator.ubj")
        elif keep_model and best["model"] is not None:
            joblib.dump(best["model"], tmp / "model_selected.joblib", compress=3)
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
            train_seconds=scores[-1]["elapsed_s"] if scores else 0.0,
        )
    shutil.rmtree(ckpt, ignore_errors=True)
    return read_dida_run(config, final)

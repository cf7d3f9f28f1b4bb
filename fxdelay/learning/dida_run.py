"""A DIDA training run on the real market, with what it keeps on disk.

Keeping every iteration's forest is what makes a naive implementation cost hours
and tens of GB (docs/design.md §4, issue 6). What selection, heatmaps and reports need is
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

import numpy as np

from fxdelay.backtest.engine import run_backtest
from fxdelay.common.checkpoint import Checkpoint
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.integrity import (
    DamagedFileError,
    check_listed,
    read_verified,
    refuse_pickled,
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
    DIDAConfig,
    DIDAState,
    expand_to_histories,
    imitation_agreement,
    predict_table,
    run_dida,
)
from fxdelay.learning.expert import Expert, ExpertConfig
from fxdelay.learning.imitators import imitator_class, load_imitator, params_from_json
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

    def has_year(self, year: int | str) -> bool:
        return self._listed(f"tables_{year}.npz")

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
        """The imitator of an iteration (default: the selected one), loaded from disk
        through the registry, its files checked against the manifest first."""
        k = iteration or self.selected
        d = self.config.dida
        cls = imitator_class(d.imitator)
        if not all(self._listed(n) for n in cls.files()):
            raise ModelError(f"DIDA run {self.folder} kept no model for iteration {k}")
        for n in cls.files():
            self._file(n)
        n_pending = self.config.expert.market.with_delay(self.config.delay_s).n_pending
        return load_imitator(d.imitator, self.folder, d.params, self.config.seed, n_pending, k)

    def disk_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.folder.rglob("*") if p.is_file())


def read_dida_run(config: DIDARunConfig, folder: Path, manifest: dict | None = None) -> DIDARun:
    """The DIDA run in ``folder``, its files checked against its manifest (pass
    ``manifest`` when the folder was just verified). Damage raises
    :class:`DamagedFileError`; a run of another configuration, :class:`ModelError`."""
    folder = Path(folder)
    man = manifest if manifest is not None else read_verified(folder, kind="dida")
    if json.dumps(man.get("key"), sort_keys=True) != json.dumps(config.key(), sort_keys=True):
        raise ModelError(f"the DIDA run in {folder} was trained with a different configuration")
    refuse_pickled(folder, man.get("files", {}))  # an older fxdelay's joblib forest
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


def find_dida_runs(root: Path, config: DIDARunConfig) -> dict[str, DIDARun]:
    """Finished runs under ``root`` of the same DIDA procedure as ``config`` (expert,
    delay, seed, iterations, beta routine), one per imitator whatever its parameters
    (the newest when several): what the report sets side by side."""
    want = config.key()
    found: dict[str, tuple[float, DIDARun]] = {}
    for man_path in sorted(Path(root, "models").glob(f"dida-*/seed{config.seed}/manifest.json")):
        try:
            key = read_json(man_path)["key"]
            d = key["dida"]
            same = all(key.get(k) == want[k] for k in ("expert", "delay_s", "seed")) and all(
                d.get(k) == want["dida"][k] for k in ("iterations", "beta", "beta_decay")
            )
            if not same:
                continue
            name = d["imitator"]
            dida = DIDAConfig(
                iterations=d["iterations"],
                beta=d["beta"],
                beta_decay=d["beta_decay"],
                imitator=name,
                params=params_from_json(name, d["params"]),
            )
            cfg = DIDARunConfig(config.expert, dida, config.delay_s, config.seed)
            run = read_dida_run(cfg, man_path.parent)
        except (ModelError, KeyError, TypeError, ValueError, ConfigError):
            continue  # a damaged or foreign run is simply not shown
        t = man_path.stat().st_mtime
        if name not in found or t > found[name][0]:
            found[name] = (t, run)
    return {name: run for name, (_, run) in found.items()}


@dataclass
class _Resumed:
    state: DIDAState
    tables: dict[int | str, list[np.ndarray]]
    scores: list[dict]
    best: dict


def _read_checkpoint(ckpt: Checkpoint, config: DIDARunConfig, years: list, say) -> _Resumed | None:
    """The finished iterations a killed run left in ``ckpt``: each iteration's tables,
    and the state after the last one, every file checked against its recorded hash."""
    try:
        prog = ckpt.read()
        if prog is None:
            return None
        refuse_pickled(ckpt.folder, ckpt.files)
        done = int(prog["iteration"])
        tables: dict[int | str, list[np.ndarray]] = {y: [] for y in ["train", *years]}
        for k in range(1, done + 1):
            with np.load(ckpt.path(f"it{k:03d}.npz")) as z:
                for y in tables:
                    tables[y].append(z[f"t_{y}"])
        with np.load(ckpt.path(f"state{done:03d}.npz")) as z:
            weights, imitator = z["weights"], z["imitator"]
        d = config.dida
        n_pending = config.expert.market.with_delay(config.delay_s).n_pending
        model = None
        if prog.get("model_prefix"):
            model = load_imitator(
                d.imitator,
                ckpt.folder,
                d.params,
                config.seed,
                n_pending,
                done,
                prog["model_prefix"],
            )
        best = dict(prog["best"])
        best["model"] = None
        if best.get("prefix"):
            best["model"] = load_imitator(
                d.imitator,
                ckpt.folder,
                d.params,
                config.seed,
                n_pending,
                best["iteration"],
                best["prefix"],
            )
    except DamagedFileError as err:
        say(f"{err.summary}: not resuming from it, DIDA starts over")
        return None
    except Exception as exc:  # numpy/XGBoost/sklearn raise many types on a bad file
        say(
            f"the DIDA checkpoint in {ckpt.folder} is unreadable ({type(exc).__name__}): "
            "DIDA starts over"
        )
        return None
    state = DIDAState(done, weights, prog["rng_state"], imitator, model)
    say(
        f"DIDA seed {config.seed} delay {config.delay_s:g}s: resuming after iteration {done} from {ckpt.folder}"
    )
    return _Resumed(state, tables, list(prog["scores"]), best)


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
    # the expert's labels on the validation year: the held-out agreement of each iteration
    val_labels = expand_to_histories(expert.label_table(validation, delay), n_pending)
    cls = imitator_class(config.dida.imitator)
    markets = {validation.years[0]: validation, **{m.years[0]: m for m in others}}
    feats = {y: m.agent_features() for y, m in markets.items()}
    final = config.folder(root)
    ckpt = Checkpoint(resume_path(final), {"key": config.key()})
    resumed = _read_checkpoint(ckpt, config, list(markets), say)
    if resumed is None:
        shutil.rmtree(ckpt.folder, ignore_errors=True)
        ckpt.files = {}
    ckpt.folder.mkdir(parents=True, exist_ok=True)
    tables: dict[int | str, list[np.ndarray]] = (
        resumed.tables if resumed else {"train": [], **{y: [] for y in markets}}
    )
    train_tables = tables["train"]
    scores: list[dict] = resumed.scores if resumed else []
    best = resumed.best if resumed else {"score": -np.inf, "iteration": 0, "model": None}
    last: dict = {"model": None}
    if resumed and resumed.state.model is not None:
        last["model"] = resumed.state.model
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
            **{
                f"validation_{k}": v
                for k, v in imitation_agreement(
                    tables[validation.years[0]][-1], val_labels, n_pending
                ).items()
            },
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
                prefix=None,
                names=[],
            )
            if keep_model and not cls.saves_all_iterations:
                best["prefix"] = f"best{it.iteration:03d}_"
                best["names"] = it.model.save(ckpt.folder, best["prefix"])

    def on_state(state: DIDAState) -> None:
        i = state.iteration
        new = [f"it{i:03d}.npz", f"state{i:03d}.npz"]
        np.savez_compressed(
            ckpt.path(new[0]), **{f"t_{y}": tables[y][-1] for y in ["train", *markets]}
        )
        np.savez_compressed(ckpt.path(new[1]), weights=state.weights, imitator=state.imitator)
        prefix = None
        if state.model is not None:
            prefix = f"model{i:03d}_"
            new += state.model.save(ckpt.folder, prefix)
        if best.get("prefix") == f"best{i:03d}_":
            new += best["names"]
        stale = [n for n in ckpt.files if n.startswith(("state", "model", "best"))]
        stale = [n for n in stale if n not in new and n not in best.get("names", [])]
        ckpt.commit(
            {
                "iteration": i,
                "rng_state": state.rng_state,
                "model_prefix": prefix,
                "scores": scores,
                "best": {k: v for k, v in best.items() if k != "model"},
            },
            written=new,
            drop=stale,
        )
        row = scores[-1]
        say(
            f"DIDA seed {config.seed} delay {delay:g}s: iteration {i}/{config.dida.iterations}: "
            f"validation {row['validation_return_pct']:+.2f} %, {row['validation_trades_per_day']:.1f} trades/day, "
            f"agreement {row['validation_agreement_expert_path']:.3f} (expert path) / "
            f"{row['validation_agreement_own_path']:.3f} (own path), {row['buffer_rows']:,} rows, "
            f"fit {row['fit_s']:.1f} s, tables {row['predict_s']:.1f} s ({row['elapsed_s']:.0f} s)"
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
        if cls.saves_all_iterations:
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
            train_seconds=scores[-1]["elapsed_s"] if scores else 0.0,
        )
    shutil.rmtree(ckpt.folder, ignore_errors=True)
    return read_dida_run(config, final)

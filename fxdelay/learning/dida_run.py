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
from typing import Any

import numpy as np

from fxdelay.backtest.engine import run_backtest
from fxdelay.backtest.stats import score_row, upgrade_score_rows
from fxdelay.common.checkpoint import Checkpoint
from fxdelay.common.delay import Delay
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
from fxdelay.common.progress import Progress as ProgressBar
from fxdelay.learning.dida import (
    DIDA,
    DIDAConfig,
    DIDARecord,
    DIDAState,
    expand_to_histories,
    imitation_agreement,
    predict_table,
)
from fxdelay.learning.expert import Expert, ExpertConfig
from fxdelay.learning.imitators import (
    Imitator,
    imitator_class,
    load_imitator,
    params_from_json,
)
from fxdelay.market.config import MarketConfig, refuse_other_pair
from fxdelay.market.label_worlds import check_trainable
from fxdelay.market.market import Market

Progress = Callable[[str], None]


@dataclass(frozen=True)
class DIDARunConfig:
    """One DIDA run: the expert it imitates, DIDA's settings, the delay in seconds it is
    trained under and its seed. The expert is undelayed (its key leaves the market's
    delay out), so the run carries the delay itself: its market is the expert's market
    under ``delay_s`` (:attr:`market`), from which the delay's value and ``n_pending``
    come."""

    expert: ExpertConfig
    dida: DIDAConfig
    delay_s: float
    seed: int
    # the price the expert's labelled state sees at the fill instant
    # (fxdelay.market.label_worlds); DIDA's inputs are the bar-close state in every world
    label_world: str = "bars"

    def __post_init__(self) -> None:
        check_trainable(self.label_world)

    @property
    def market(self) -> MarketConfig:
        return self.expert.market.with_delay(self.delay_s)

    @property
    def delay(self) -> Delay:
        return self.market.delay

    @property
    def n_pending(self) -> int:
        """Actions pending under the delay: the imitator's history length."""
        return self.delay.n_pending

    def key(self) -> dict[str, Any]:
        d = {
            "expert": self.expert.key(),
            "dida": to_jsonable(self.dida),
            "delay_s": self.delay_s,
            "seed": self.seed,
        }
        if self.label_world != "bars":  # runs from before label worlds keep their folders
            d["label_world"] = self.label_world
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
    scores: list[dict[str, Any]]
    selected: int  # 1-based iteration chosen on the validation year
    years: list[int] = field(default_factory=list)
    manifest: dict[str, Any] = field(default_factory=dict, repr=False)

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
                return np.asarray(z["tables"])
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
            return np.asarray(self.tables(year)[k - 1])
        if market is None:
            raise ModelError(f"DIDA run {self.folder} has no action tables for {year}")
        m = market()
        refuse_other_pair(f"the DIDA run in {self.folder}", self.config.market, m.config)
        return predict_table(self.model(k), m.agent_features(), self.config.n_pending)

    def model(self, iteration: int | None = None) -> Imitator:
        """The imitator of an iteration (default: the selected one), loaded from disk
        through the registry, its files checked against the manifest first."""
        k = iteration or self.selected
        d = self.config.dida
        cls = imitator_class(d.imitator)
        if not all(self._listed(n) for n in cls.files()):
            raise ModelError(f"DIDA run {self.folder} kept no model for iteration {k}")
        for n in cls.files():
            self._file(n)
        c = self.config
        return load_imitator(d.imitator, self.folder, d.params, c.seed, c.n_pending, k)

    def disk_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.folder.rglob("*") if p.is_file())


def read_dida_run(
    config: DIDARunConfig, folder: Path, manifest: dict[str, Any] | None = None
) -> DIDARun:
    """The DIDA run in ``folder``, its files checked against its manifest (pass
    ``manifest`` when the folder was just verified). Damage raises
    :class:`DamagedFileError`; a run of another configuration, :class:`ModelError`."""
    folder = Path(folder)
    man = manifest if manifest is not None else read_verified(folder, kind="dida")
    recorded = man.get("state") or man.get("key", {}).get("expert", {}).get("market", {})
    refuse_other_pair(f"the DIDA run in {folder}", recorded, config.market)
    if json.dumps(man.get("key"), sort_keys=True) != json.dumps(config.key(), sort_keys=True):
        raise ModelError(f"the DIDA run in {folder} was trained with a different configuration")
    refuse_pickled(folder, man.get("files", {}))  # an older fxdelay's joblib forest
    try:
        selected, years = int(man["selected_iteration"]), list(man["years"])
    except (KeyError, TypeError, ValueError):
        raise DamagedFileError(
            folder / "manifest.json", "its run description is malformed"
        ) from None
    scores = upgrade_score_rows(read_json(check_listed(folder, man, "scores.json")))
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
            same = (
                all(key.get(k) == want[k] for k in ("expert", "delay_s", "seed"))
                and key.get("label_world") == want.get("label_world")
                and all(d.get(k) == want["dida"][k] for k in ("iterations", "beta", "beta_decay"))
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
            cfg = DIDARunConfig(
                config.expert, dida, config.delay_s, config.seed, config.label_world
            )
            run = read_dida_run(cfg, man_path.parent)
        except (ModelError, KeyError, TypeError, ValueError, ConfigError):
            continue  # a damaged or foreign run is simply not shown
        t = man_path.stat().st_mtime
        if name not in found or t > found[name][0]:
            found[name] = (t, run)
    return {name: run for name, (_, run) in found.items()}


def dida_labels(expert: Expert, market: Market, config: DIDARunConfig) -> np.ndarray:
    """DIDA's labels on ``market``, ``(D, N, 3**n)``: the expert's action on the
    *labelled state*, for every history of previous actions.

    The labelled state is the undelayed state at each fill instant ``D_j + delay``: what
    the expert would do there, known in hindsight (:meth:`Expert.label_table`), priced
    by the run's label world (``config.label_world``, :mod:`fxdelay.market.label_worlds`:
    the bar's open, a bridge path, or the paper's hindsight line). This is the one place
    it is chosen; the training labels and the validation agreement both come from here.
    DIDA's inputs are the bar-close states in every world.
    """
    table = expert.label_table(market, config.delay_s, config.label_world)
    return expand_to_histories(table, config.n_pending)


@dataclass
class _Best:
    """The iteration selected so far (best validation return) and its model, kept in
    memory and, for an imitator refitted each iteration, in the checkpoint under
    ``prefix`` (its files ``names``)."""

    score: float = -np.inf
    iteration: int = 0
    model: Imitator | None = None
    prefix: str | None = None
    names: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {
            "score": self.score,
            "iteration": self.iteration,
            "prefix": self.prefix,
            "names": self.names,
        }


@dataclass
class _Run:
    """What a run has gathered after its finished iterations: each iteration's tables
    (``"train"`` and every other year), its score rows, the best iteration so far, the
    last model (a booster holds every iteration) and the state to continue from."""

    tables: dict[int | str, list[np.ndarray]]
    scores: list[dict[str, Any]] = field(default_factory=list)
    best: _Best = field(default_factory=_Best)
    last_model: Imitator | None = None
    state: DIDAState | None = None

    @property
    def elapsed_s(self) -> float:
        return float(self.scores[-1]["elapsed_s"]) if self.scores else 0.0


class _RunCheckpoint:
    """A trading DIDA run's checkpoint in the hidden folder beside its stage
    (:class:`fxdelay.common.checkpoint.Checkpoint`): per finished iteration its tables
    (``itKKK.npz``); after the last one the buffer's visit counts and training table
    (``stateKKK.npz``), the model to continue from (``modelKKK_*``) and the best
    iteration's model (``bestKKK_*``); the index names them with their hashes."""

    def __init__(self, config: DIDARunConfig, final: Path, years: list[int]) -> None:
        self.config = config
        self.years: list[int | str] = ["train", *years]
        self.ckpt = Checkpoint(resume_path(final), {"key": config.key()})

    @property
    def folder(self) -> Path:
        return self.ckpt.folder

    def _imitator(self, iteration: int, prefix: str) -> Imitator:
        c = self.config
        return load_imitator(
            c.dida.imitator, self.folder, c.dida.params, c.seed, c.n_pending, iteration, prefix
        )

    def resume(self, say: Progress) -> _Run | None:
        """The finished iterations a killed run left (every file checked against its
        hash), or None, with one line saying why, when there are none to trust."""
        try:
            run = self._read()
        except DamagedFileError as err:
            say(f"{err.summary}: not resuming from it, DIDA starts over")
            run = None
        except Exception as exc:  # numpy/XGBoost/sklearn raise many types on a bad file
            say(
                f"the DIDA checkpoint in {self.folder} is unreadable ({type(exc).__name__}): "
                "DIDA starts over"
            )
            run = None
        if run is None:
            shutil.rmtree(self.folder, ignore_errors=True)
            self.ckpt.files = {}
        else:
            c = self.config
            say(
                f"DIDA seed {c.seed} delay {c.delay_s:g}s: resuming after iteration "
                f"{len(run.scores)} from {self.folder}"
            )
        self.folder.mkdir(parents=True, exist_ok=True)
        return run

    def _read(self) -> _Run | None:
        prog = self.ckpt.read()
        if prog is None:
            return None
        refuse_pickled(self.folder, self.ckpt.files)
        done = int(prog["iteration"])
        tables: dict[int | str, list[np.ndarray]] = {y: [] for y in self.years}
        for k in range(1, done + 1):
            with np.load(self.ckpt.path(f"it{k:03d}.npz")) as z:
                for y in tables:
                    tables[y].append(z[f"t_{y}"])
        with np.load(self.ckpt.path(f"state{done:03d}.npz")) as z:
            weights, imitator = z["weights"], z["imitator"]
        model = self._imitator(done, prog["model_prefix"]) if prog.get("model_prefix") else None
        b = prog["best"]
        best = _Best(float(b["score"]), int(b["iteration"]), None, b.get("prefix"), b["names"])
        if best.prefix:
            best.model = self._imitator(best.iteration, best.prefix)
        state = DIDAState(done, weights, prog["rng_state"], imitator, model)
        return _Run(tables, upgrade_score_rows(prog["scores"]), best, model, state)

    def save(self, rec: DIDARecord, run: _Run) -> None:
        """Checkpoint iteration ``rec``: its files first, then the index naming them."""
        i, ckpt = rec.iteration, self.ckpt
        new = [f"it{i:03d}.npz", f"state{i:03d}.npz"]
        np.savez_compressed(
            ckpt.path(new[0]),
            allow_pickle=False,
            **{f"t_{y}": run.tables[y][-1] for y in self.years},
        )
        np.savez_compressed(ckpt.path(new[1]), weights=rec.state.weights, imitator=rec.table)
        prefix = None
        if rec.state.model is not None:
            prefix = f"model{i:03d}_"
            new += rec.state.model.save(self.folder, prefix)
        if run.best.prefix == f"best{i:03d}_":
            new += run.best.names
        stale = [n for n in ckpt.files if n.startswith(("state", "model", "best"))]
        stale = [n for n in stale if n not in new and n not in run.best.names]
        ckpt.commit(
            {
                "iteration": i,
                "rng_state": rec.state.rng_state,
                "model_prefix": prefix,
                "scores": run.scores,
                "best": run.best.to_json(),
            },
            written=new,
            drop=stale,
        )

    def discard(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


def _score_row(
    rec: DIDARecord,
    config: DIDARunConfig,
    train: Market,
    validation: Market,
    validation_table: np.ndarray,
    validation_labels: np.ndarray,
    elapsed_s: float,
) -> dict[str, Any]:
    """One iteration's row of ``scores.json``: the buffer, the timings, the validation
    year under the delay (return, trades, agreement with the expert's labels) and the
    training years' annualised return (names: :func:`fxdelay.backtest.stats.score_row`)."""
    delay = config.delay_s
    res = run_backtest(validation, validation_table, delay_s=delay)
    fit_res = run_backtest(train, rec.table, delay_s=delay)
    agreement = imitation_agreement(validation_table, validation_labels, config.n_pending)
    return {
        "iteration": rec.iteration,
        "beta": rec.beta,
        "buffer_rows": rec.rows,
        "buffer_visits": rec.weight,
        "fit_s": round(rec.fit_s, 2),
        "predict_s": round(rec.predict_s, 2),
        **score_row(res.stats, "validation", "return_pct", "trades_per_day"),
        **{f"validation_{k}": v for k, v in agreement.items()},
        **score_row(fit_res.stats, "train", "return_ann_pct"),
        "elapsed_s": round(elapsed_s, 1),
    }


def _progress_line(config: DIDARunConfig, row: dict[str, Any]) -> str:
    return (
        f"DIDA seed {config.seed} delay {config.delay_s:g}s: iteration {row['iteration']}/"
        f"{config.dida.iterations}: validation {row['validation_return_pct']:+.2f} %, "
        f"{row['validation_trades_per_day']:.1f} trades/day, "
        f"agreement {row['validation_agreement_expert_path']:.3f} (expert path) / "
        f"{row['validation_agreement_own_path']:.3f} (own path), {row['buffer_rows']:,} rows, "
        f"fit {row['fit_s']:.1f} s, tables {row['predict_s']:.1f} s ({row['elapsed_s']:.0f} s)"
    )


def train_dida_run(
    config: DIDARunConfig,
    expert: Expert,
    train: Market,
    validation: Market,
    others: list[Market],
    root: Path,
    keep_model: bool = True,
    progress: Progress | None = None,
) -> DIDARun:
    """Train DIDA for one expert; score each iteration under the delay on ``validation``;
    store the tables of every iteration on train, validation and ``others``.

    Each finished iteration is checkpointed beside the stage (:class:`_RunCheckpoint`):
    a run killed at any instant resumes after the last finished iteration and ends
    identical to an uninterrupted one. Callers hold the stage's lock.
    """
    say = progress or (lambda _m: None)
    for m in (train, validation, *others):
        refuse_other_pair(f"a DIDA run for {config.market.symbol}", config.market, m.config)
    markets = {validation.years[0]: validation, **{m.years[0]: m for m in others}}
    val_year = validation.years[0]
    saves_all = imitator_class(config.dida.imitator).saves_all_iterations
    final = config.folder(root)
    ckpt = _RunCheckpoint(config, final, list(markets))
    run = ckpt.resume(say) or _Run({y: [] for y in ckpt.years})
    dida = DIDA(
        train.agent_features(),
        dida_labels(expert, train, config),
        config.dida,
        config.n_pending,
        seed=config.seed,
        extra={str(y): m.agent_features() for y, m in markets.items()},
        resume=run.state,
    )
    val_labels = dida_labels(expert, validation, config)
    started, offset = time.perf_counter(), run.elapsed_s
    bar = ProgressBar(
        config.dida.iterations,
        f"DIDA seed {config.seed} delay {config.delay_s:g}s",
        say,
        initial=len(run.scores),
    )
    for rec in dida:
        run.tables["train"].append(rec.table)
        for y in markets:
            run.tables[y].append(rec.tables[str(y)])
        elapsed = offset + time.perf_counter() - started
        row = _score_row(
            rec, config, train, validation, rec.tables[str(val_year)], val_labels, elapsed
        )
        run.scores.append(row)
        run.last_model = rec.model
        if row["validation_return_pct"] > run.best.score:
            run.best = _Best(row["validation_return_pct"], rec.iteration)
            if keep_model:
                run.best.model = rec.model
                if not saves_all and rec.model is not None:  # refitted each iteration:
                    run.best.prefix = f"best{rec.iteration:03d}_"  # the checkpoint holds it
                    run.best.names = rec.model.save(ckpt.folder, run.best.prefix)
        ckpt.save(rec, run)
        bar.step(_progress_line(config, row))
    bar.close()
    with staged_dir(final) as tmp:
        for year, tables in run.tables.items():
            np.savez_compressed(tmp / f"tables_{year}.npz", tables=np.stack(tables))
        if saves_all and run.last_model is not None:
            run.last_model.save(tmp)  # holds every iteration
        elif keep_model and run.best.model is not None:
            run.best.model.save(tmp)  # the only forest a later command can need
        write_json_atomic(tmp / "scores.json", run.scores)
        write_manifest(
            tmp,
            kind="dida",
            config=config,
            key=config.key(),
            state=config.market.state_definition(),
            selected_iteration=run.best.iteration,
            years=sorted(markets),
            train_years=train.years,
            expert_iteration=expert.iteration,
            train_seconds=run.elapsed_s,
        )
    ckpt.discard()
    return read_dida_run(config, final)

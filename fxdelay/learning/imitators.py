"""DIDA's imitators behind one protocol, resolved by name in one registry.

An imitator learns the expert's action from the delayed agent's augmented state
(market features plus the pending actions). DIDA needs only this from it:

- ``fit(iteration, x, h, y, w)``: learn on the aggregated buffer (market features
  ``x``, history index ``h``, expert label ``y``, visit count ``w``), from scratch or
  continuing the previous iteration's model, as the imitator chooses;
- ``table(block)``: its action for every minute and every history of a
  :class:`FeatureBlock` (one period's features), ``(D, N, 3**n)`` int8;
- ``snapshot()``: the current iteration's model, unchanged by later fits;
- ``save(folder, prefix)`` / ``load(folder, params, seed, n_pending, iteration, prefix)``
  and ``files(prefix)``: what a later command (or a resumed run) needs;
- ``name``, ``Params`` (a frozen dataclass, part of the run's configuration),
  ``describe(params)``, and two facts a run stores by: ``continues`` (a fit builds on
  the previous model, so a checkpoint must hold it) and ``saves_all_iterations`` (the
  last model holds every iteration, as a booster's prefixes do; otherwise only the
  selected iteration's model is kept).

A new imitator is one class with those members (and ``help``, one phrase for
``--help``) and one line in :data:`IMITATORS` (or one :func:`register_imitator` call
for a class defined elsewhere).
Nothing outside this module tests an imitator's name.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
import xgboost as xgb
from sklearn.ensemble import ExtraTreesClassifier

from fxdelay.backtest.engine import n_histories
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.integrity import DamagedFileError, UnsafeFileError
from fxdelay.common.registry import Registry
from fxdelay.learning.forest_store import forest_description, load_forests, save_forests
from fxdelay.learning.fqi import hist_tree_params


def history_features(n_pending: int) -> np.ndarray:
    """``(3**n, n)`` the previous actions (newest first) encoded by each history index."""
    h = np.arange(n_histories(n_pending))
    cols = [(h // 3 ** (n_pending - 1 - i)) % 3 - 1 for i in range(n_pending)]
    return np.stack(cols, axis=1).astype(np.float32)


class FeatureBlock:
    """One period's market features ``(D, N, F)``, to be tabulated for every history.

    The joint rows (every minute x every history, ``(D * N * 3**n, F + n)``) are built
    only if an imitator asks for them (one model on the whole augmented state); a
    per-history imitator predicts on the ``D * N`` market rows once per history.
    ``cache`` holds an imitator's per-block state (the boosted margins).
    """

    def __init__(self, features: np.ndarray, n_pending: int) -> None:
        d, n, f = features.shape
        self.n_pending = n_pending
        self.shape = (d, n, n_histories(n_pending))
        self.flat = np.ascontiguousarray(features.reshape(-1, f), dtype=np.float32)
        self.hist = history_features(n_pending)
        self.cache: dict[object, Any] = {}
        self._joint: np.ndarray | None = None

    def joint(self) -> np.ndarray:
        if self._joint is None:
            m, f = self.flat.shape
            x = np.empty((m, len(self.hist), f + self.n_pending), dtype=np.float32)
            x[:, :, :f] = self.flat[:, None, :]
            x[:, :, f:] = self.hist[None]
            self._joint = x.reshape(-1, f + self.n_pending)
        return self._joint


def joint_rows(x: np.ndarray, h: np.ndarray, n_pending: int) -> np.ndarray:
    """Market rows ``x`` with the pending actions of history ``h`` appended."""
    return np.concatenate([x, history_features(n_pending)[h]], axis=1, dtype=np.float32)


@runtime_checkable
class Imitator(Protocol):
    name: ClassVar[str]
    help: ClassVar[str]  # one phrase for ``--help``
    # True: the last iteration's saved model holds every iteration (a booster's
    # prefixes); False: a run saves the selected iteration's model only
    saves_all_iterations: ClassVar[bool]
    # True: each fit continues the previous model (a checkpoint must hold it);
    # False: each fit starts from scratch on the buffer
    continues: ClassVar[bool]
    # the frozen dataclass of the imitator's own parameters (part of a run's configuration)
    Params: ClassVar[type[Any]]
    params: Any
    seed: int
    n_pending: int

    def __init__(self, params: Any, seed: int, n_pending: int) -> None: ...

    @staticmethod
    def describe(params: Any) -> str:
        """One line naming the imitator and its parameters, for reports."""
        ...

    @staticmethod
    def files(prefix: str = "") -> list[str]:
        """The names :meth:`save` writes."""
        ...

    @classmethod
    def load(
        cls,
        folder: Path,
        params: Any,
        seed: int,
        n_pending: int,
        iteration: int,
        prefix: str = "",
    ) -> Imitator:
        """The model of ``iteration`` that :meth:`save` wrote into ``folder``."""
        ...

    def fit(
        self, iteration: int, x: np.ndarray, h: np.ndarray, y: np.ndarray, w: np.ndarray
    ) -> None:
        """Learn iteration ``iteration`` (1-based) on the buffer."""

    def replay(self, iterations: int, blocks: list[FeatureBlock]) -> None:
        """Restore what the first ``iterations`` fits left in the blocks' caches, so that a
        resumed run's tables are bit-identical (nothing to do for a model without a cache)."""

    def table(self, block: FeatureBlock) -> np.ndarray:
        """``(D, N, 3**n)`` int8: the current model's action for every minute and history."""

    def snapshot(self) -> Imitator:
        """The current iteration's model, unchanged by later fits."""

    def save(self, folder: Path, prefix: str = "") -> list[str]:
        """Write what :meth:`load` needs into ``folder`` (file names start with
        ``prefix``); returns the names written."""


# -- the boosted imitator ----------------------------------------------------------------


@dataclass(frozen=True)
class BoostedParams:
    """The boosted imitator: ``rounds`` more XGBoost rounds per DIDA iteration."""

    rounds: int = 10
    max_depth: int = 6
    learning_rate: float = 0.2
    min_child_weight: float = 50.0
    subsample: float = 0.8
    colsample_bytree: float = 0.8
    threads: int = 2
    max_bin: int = 256

    def __post_init__(self) -> None:
        if self.rounds < 1:
            raise ConfigError("the boosted imitator needs at least one round per iteration")

    @property
    def nthread(self) -> int:  # hist_tree_params reads XGBoost's name
        return self.threads

    def booster_params(self, seed: int) -> dict[str, Any]:
        return {
            "objective": "multi:softprob",
            "num_class": 3,
            "base_score": 0.5,  # one constant for every class: margins of round ranges add up
            **hist_tree_params(self, seed),
        }


def _model_only(booster: xgb.Booster | None) -> xgb.Booster | None:
    """A copy of ``booster`` holding its trees only, not its training state.

    XGBoost continuing from the in-memory booster keeps drawing its subsamples from
    the process-wide generator where the last fit left it; continuing from the
    model alone reseeds from the parameters. Only the latter gives the same rounds
    whether the previous ones were fitted in this process or loaded from a
    checkpoint after a kill.
    """
    if booster is None:
        return None
    return xgb.Booster(model_file=bytearray(booster.save_raw("ubj")))


class BoostedImitator:
    """Gradient-boosted trees *continued* across DIDA iterations.

    Each iteration adds ``rounds`` rounds fitted on the grown buffer, so iteration i's
    policy is the first ``i * rounds`` rounds of the final booster: one small file
    holds every iteration. A block's class margins are kept between calls and only
    the new rounds are evaluated, so a table costs the same at iteration 30 as at 1.
    """

    name: ClassVar[str] = "xgboost"
    help: ClassVar[str] = "boosted trees continued across iterations"
    Params: ClassVar[type] = BoostedParams
    saves_all_iterations: ClassVar[bool] = True
    continues: ClassVar[bool] = True

    def __init__(
        self, params: BoostedParams, seed: int, n_pending: int, booster: xgb.Booster | None = None
    ) -> None:
        self.params = params
        self.seed = seed
        self.n_pending = n_pending
        self.booster = booster
        self.rounds = 0 if booster is None else booster.num_boosted_rounds()
        # every booster of one lineage extends the previous one, so a block's margins
        # for its first k rounds stay valid whichever of them asks
        self.lineage = object()

    @staticmethod
    def describe(p: BoostedParams) -> str:
        return f"boosted trees (XGBoost, {p.rounds} rounds added per iteration)"

    def fit(
        self, iteration: int, x: np.ndarray, h: np.ndarray, y: np.ndarray, w: np.ndarray
    ) -> None:
        if self.booster is not None and self.rounds != (iteration - 1) * self.params.rounds:
            raise ModelError(
                f"the boosted imitator holds {self.rounds} rounds, not iteration {iteration - 1}'s"
            )
        dm = xgb.DMatrix(joint_rows(x, h, self.n_pending), label=y.astype(np.int64) + 1, weight=w)
        self.booster = xgb.train(
            self.params.booster_params(self.seed),
            dm,
            num_boost_round=self.params.rounds,
            xgb_model=_model_only(self.booster),
        )
        self.rounds = iteration * self.params.rounds

    def at_iteration(self, iteration: int) -> BoostedImitator:
        """This booster's policy after ``iteration`` iterations (a prefix of its rounds)."""
        if (
            self.booster is None
            or iteration * self.params.rounds > self.booster.num_boosted_rounds()
        ):
            raise ModelError(f"the boosted imitator holds no iteration {iteration}")
        out = BoostedImitator(self.params, self.seed, self.n_pending, self.booster)
        out.rounds, out.lineage = iteration * self.params.rounds, self.lineage
        return out

    def replay(self, iterations: int, blocks: list[FeatureBlock]) -> None:
        """Sum each block's margins round range by round range, as iterations
        ``1..iterations`` did, so a resumed run's tables are bit-identical."""
        for k in range(1, iterations + 1):
            step = self.at_iteration(k)
            for b in blocks:
                step.table(b)

    def snapshot(self) -> BoostedImitator:
        return self.at_iteration(self.rounds // self.params.rounds)

    def table(self, block: FeatureBlock) -> np.ndarray:
        if self.booster is None:
            raise ModelError("the boosted imitator has not been fitted")
        key = ("boosted", self.lineage)
        done, margin = block.cache.get(key, (0, None))
        if self.rounds < done:  # an earlier prefix than the cached one: start again
            done, margin = 0, None
        if self.rounds > done or margin is None:
            inc = self.booster.inplace_predict(
                block.joint(), iteration_range=(done, self.rounds), predict_type="margin"
            )
            # each range carries the (class-independent) base score once: argmax unchanged
            margin = inc if margin is None else margin + inc
            block.cache[key] = (self.rounds, margin)
        out: np.ndarray = (np.argmax(margin, axis=1) - 1).astype(np.int8)
        return out.reshape(block.shape)

    @staticmethod
    def files(prefix: str = "") -> list[str]:
        return [f"{prefix}imitator.ubj"]

    def save(self, folder: Path, prefix: str = "") -> list[str]:
        names = self.files(prefix)
        if self.booster is None:
            raise ModelError("the boosted imitator has not been fitted")
        self.booster.save_model(Path(folder) / names[0])
        return names

    @classmethod
    def load(
        cls,
        folder: Path,
        params: BoostedParams,
        seed: int,
        n_pending: int,
        iteration: int,
        prefix: str = "",
    ) -> BoostedImitator:
        path = Path(folder) / cls.files(prefix)[0]
        if not path.exists():
            raise ModelError(f"DIDA run {folder} has no booster ({path.name})")
        booster = xgb.Booster()
        try:
            booster.load_model(path)
        except xgb.core.XGBoostError:
            raise DamagedFileError(path, "XGBoost cannot read it") from None
        booster.set_param({"nthread": params.threads})
        return cls(params, seed, n_pending, booster).at_iteration(iteration)


# -- Extra Trees -------------------------------------------------------------------------


@dataclass(frozen=True)
class ExtraTreesParams:
    """Extra Trees on the augmented state.

    ``per_history`` fits one forest per history of pending actions, each on the rows
    visited with that history; with ``False`` one forest sees the pending actions as
    features (the paper). ``max_samples`` is the rows each tree draws (with
    replacement): a fraction of the buffer (float), or a count (int, at most the
    buffer), which keeps a tree's size and time flat while the buffer grows.
    :meth:`paper` is the paper's setting; the defaults are this project's measured
    choice (README). 20 trees on bootstraps of 30,000 rows (issue 18; before: 30 trees
    on 50,000) halve an iteration's CPU time: a fully grown extra tree on these
    heavy-tailed returns is about 28 levels deep whatever its rows, so fitting and
    tabulating cost rows x depth x trees, and fewer, slightly larger trees keep the
    held-out agreement and the 2018 validation return within their noise
    (``benchmarks/bench_learning.py``, docs/results/bench/learning.json).
    """

    n_estimators: int = 20
    min_samples_split: int = 20
    min_samples_leaf: int = 1
    max_features: str | float | int = 1.0
    max_depth: int | None = None
    max_samples: float | int | None = 30_000
    per_history: bool = True
    threads: int = 2

    def __post_init__(self) -> None:
        if self.n_estimators < 1:
            raise ConfigError("Extra Trees need at least one tree")
        if self.min_samples_split < 2 or self.min_samples_leaf < 1:
            raise ConfigError("min_samples_split must be >= 2 and min_samples_leaf >= 1")
        ms = self.max_samples
        if ms is not None and (
            (isinstance(ms, float) and not 0 < ms <= 1) or (isinstance(ms, int) and ms < 1)
        ):
            raise ConfigError(f"max_samples must be a fraction in (0, 1] or a count >= 1, got {ms}")

    @classmethod
    def paper(cls) -> ExtraTreesParams:
        """The paper's setting: 200 trees, ``min_samples_split=100``, sqrt features,
        unlimited depth, one forest on the whole augmented state."""
        return cls(
            n_estimators=200,
            min_samples_split=100,
            max_features="sqrt",
            max_samples=None,
            per_history=False,
        )

    def make(self, seed: int, n_rows: int) -> ExtraTreesClassifier:
        ms = self.max_samples
        if isinstance(ms, int):
            ms = min(ms, n_rows)  # a count above the buffer draws as many rows as it has
        return ExtraTreesClassifier(
            n_estimators=self.n_estimators,
            min_samples_split=self.min_samples_split,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            max_depth=self.max_depth,
            bootstrap=self.max_samples is not None,
            max_samples=ms,
            n_jobs=self.threads,
            random_state=seed,
        )


def _forest_actions(forest: ExtraTreesClassifier, x: np.ndarray) -> np.ndarray:
    if len(forest.classes_) == 1:  # a history whose rows all carry one label
        return np.full(len(x), forest.classes_[0], dtype=np.int8)
    out: np.ndarray = forest.predict(x).astype(np.int8)
    return out


class ExtraTreesImitator:
    """Extra Trees refitted from scratch each iteration (the paper's DIDA).

    A forest is not a prefix of the next one, so a run keeps each iteration's
    *tables* and, on disk, only the forests a later command can need (the selected
    iteration's, to tabulate a year added to the store after training).
    """

    name: ClassVar[str] = "extra-trees"
    help: ClassVar[str] = "Extra Trees, refitted each iteration, as in the paper"
    Params: ClassVar[type] = ExtraTreesParams
    saves_all_iterations: ClassVar[bool] = False
    continues: ClassVar[bool] = False

    def __init__(self, params: ExtraTreesParams, seed: int, n_pending: int) -> None:
        self.params = params
        self.seed = seed
        self.n_pending = n_pending
        # one forest per history (per_history) or one for all, keyed None; a history
        # never visited maps to no forest and keeps its position (see table)
        self.forests: dict[int | None, ExtraTreesClassifier] = {}
        self.iteration = 0

    @staticmethod
    def describe(p: ExtraTreesParams) -> str:
        per = "one forest per pending-action history" if p.per_history else "one forest"
        return (
            f"Extra Trees ({p.n_estimators} trees, min_samples_split={p.min_samples_split}, "
            f"max_features={p.max_features}, max_samples={p.max_samples}, {per})"
        )

    def fit(
        self, iteration: int, x: np.ndarray, h: np.ndarray, y: np.ndarray, w: np.ndarray
    ) -> None:
        rs = self.seed * 1000 + iteration
        x = np.asarray(x, dtype=np.float32)
        if not self.params.per_history:
            forest = self.params.make(rs, len(x))
            forest.fit(joint_rows(x, h, self.n_pending), y, sample_weight=w)
            self.forests = {None: forest}
        else:
            self.forests = {}
            for k in np.unique(h):
                sel = h == k
                forest = self.params.make(rs * 10 + int(k), int(sel.sum()))
                forest.fit(x[sel], y[sel], sample_weight=w[sel])
                self.forests[int(k)] = forest
        self.iteration = iteration

    def snapshot(self) -> ExtraTreesImitator:
        out = ExtraTreesImitator(self.params, self.seed, self.n_pending)
        out.forests, out.iteration = (
            dict(self.forests),
            self.iteration,
        )  # fit replaces, never mutates
        return out

    def table(self, block: FeatureBlock) -> np.ndarray:
        if not self.forests:
            raise ModelError("the Extra Trees imitator has not been fitted")
        if None in self.forests:
            return _forest_actions(self.forests[None], block.joint()).reshape(block.shape)
        out = np.empty((block.flat.shape[0], block.shape[2]), dtype=np.int8)
        for k in range(block.shape[2]):
            if k in self.forests:
                out[:, k] = _forest_actions(self.forests[k], block.flat)
            else:  # never visited: no label says otherwise, keep the newest pending action
                out[:, k] = block.hist[k, 0]
        return out.reshape(block.shape)

    @staticmethod
    def files(prefix: str = "") -> list[str]:
        return [f"{prefix}forest.json", f"{prefix}forest.npz"]

    def save(self, folder: Path, prefix: str = "") -> list[str]:
        """The forests as plain arrays (:mod:`fxdelay.learning.forest_store`: no pickle)."""
        folder = Path(folder)
        meta, forest = self.files(prefix)
        description = save_forests(folder / forest, self.forests)
        (folder / meta).write_text(json.dumps({"iteration": self.iteration, **description}))
        return [meta, forest]

    def replay(self, iterations: int, blocks: list[FeatureBlock]) -> None:
        """Nothing to restore: each fit starts from scratch and tables cache nothing."""

    @classmethod
    def load(
        cls,
        folder: Path,
        params: ExtraTreesParams,
        seed: int,
        n_pending: int,
        iteration: int,
        prefix: str = "",
    ) -> ExtraTreesImitator:
        folder = Path(folder)
        meta, forest = (folder / n for n in cls.files(prefix))
        old = folder / f"{prefix}forest.joblib"
        if not forest.exists() and old.exists():
            raise UnsafeFileError(old)  # an older fxdelay's pickle: never unpickled
        description = forest_description(meta) if meta.exists() else {}
        kept = description.get("iteration")
        if kept != iteration:
            raise ModelError(
                f"DIDA run {folder} kept the forest of iteration {kept}, not {iteration} "
                "(Extra Trees keep only the selected iteration's forest; its tables hold the rest)"
            )
        out = cls(params, seed, n_pending)
        out.forests = load_forests(forest, description, params.threads)
        out.iteration = iteration
        return out


# -- the registry ------------------------------------------------------------------------

IMITATORS: Registry[type[Imitator]] = Registry("imitator")


def register_imitator(cls: type[Imitator]) -> type[Imitator]:
    """Add an imitator class to the registry (usable as a class decorator): for an
    imitator defined outside this module (a plug-in, a test)."""
    return IMITATORS.register(cls.name, cls)


def unregister_imitator(name: str) -> None:
    """Remove an imitator added by :func:`register_imitator`."""
    IMITATORS.unregister(name)


for _builtin in (ExtraTreesImitator, BoostedImitator):
    register_imitator(_builtin)
    IMITATORS.protect(_builtin.name, "built in")


def imitator_class(name: str) -> type[Imitator]:
    try:
        return IMITATORS[name]
    except KeyError:
        raise ConfigError(
            f"unknown imitator {name!r} (choose {' or '.join(sorted(IMITATORS))})"
        ) from None


def imitator_names() -> list[str]:
    return sorted(IMITATORS)


def imitator_help() -> str:
    """Every imitator with its one-phrase description, for ``--help``."""
    return "; ".join(f"'{n}' ({IMITATORS[n].help})" for n in imitator_names())


def default_params(name: str) -> Any:
    return imitator_class(name).Params()


def make_imitator(name: str, params: Any, seed: int, n_pending: int) -> Imitator:
    cls = imitator_class(name)
    if not isinstance(params, cls.Params):
        raise ConfigError(
            f"imitator {name!r} takes {cls.Params.__name__}, not {type(params).__name__}"
        )
    return cls(params, seed, n_pending)


def load_imitator(
    name: str,
    folder: Path,
    params: Any,
    seed: int,
    n_pending: int,
    iteration: int,
    prefix: str = "",
) -> Imitator:
    return imitator_class(name).load(folder, params, seed, n_pending, iteration, prefix)


def describe_imitator(name: str, params: Any) -> str:
    return imitator_class(name).describe(params)


def params_from_json(name: str, d: dict[str, Any]) -> Any:
    """Rebuild an imitator's params from a manifest's JSON."""
    cls = imitator_class(name).Params
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in d.items() if k in names})


__all__ = [
    "IMITATORS",
    "BoostedImitator",
    "BoostedParams",
    "ExtraTreesImitator",
    "ExtraTreesParams",
    "FeatureBlock",
    "Imitator",
    "default_params",
    "describe_imitator",
    "history_features",
    "imitator_class",
    "imitator_help",
    "imitator_names",
    "register_imitator",
    "unregister_imitator",
    "load_imitator",
    "make_imitator",
]

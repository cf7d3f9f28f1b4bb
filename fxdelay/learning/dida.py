"""DIDA for trading: DAgger-style imitation of the undelayed expert under the delay.

The market is exogenous, so no environment is stepped (DESIGN.md §3):

- the expert's label for every minute and every history of previous actions is one
  batched prediction (``Expert.label_table``);
- an iteration's imitator is predicted for all minutes and all histories at once,
  and its rollout over the years is a table look-up (``backtest.rollout``);
- the aggregated dataset holds each distinct (minute, history) row once, with the
  number of times the sampling policies visited it as its sample weight.

Iteration ``i`` samples with the expert with probability ``beta_i`` (the paper's
routine is ``1, 0, 0, ...``: the expert's own rollout first, the imitator's after),
adds the visits, fits the imitator on the whole buffer, and scores the new
imitator under the delay on the validation year.

Two imitators:

- ``extra-trees``: the paper's Extra Trees, refitted from scratch each iteration.
  On the real data it barely beats "keep the position" (it reaches 81-84 % agreement
  with the expert where the expert's own rule scores 91 %): random axis-aligned
  splits approximate the expert's additive mean-reversion rule poorly. A fit of the
  paper's forest also takes minutes per iteration on two cores.
- ``xgboost`` (default): gradient-boosted trees that *continue* from the previous
  iteration, adding a few rounds fitted on the grown buffer. Iteration i's model is
  the first ``i * rounds`` rounds of the final booster, so one small file holds
  every iteration's policy. 88 % agreement, seconds per iteration.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import xgboost as xgb
from sklearn.ensemble import ExtraTreesClassifier

from fxdelay.backtest.engine import n_histories, rollout
from fxdelay.common.errors import ConfigError
from fxdelay.learning.fqi import hist_tree_params


@dataclass(frozen=True)
class ExtraTreesParams:
    """The paper's forest is ``n_estimators=200, min_samples_split=100``; see
    :meth:`DIDAConfig.paper` and the README for what the faster default costs."""

    n_estimators: int = 200
    min_samples_split: int = 100
    min_samples_leaf: int = 1
    max_features: str | float | int = "sqrt"
    max_depth: int | None = None
    n_jobs: int = 2

    @classmethod
    def paper(cls) -> ExtraTreesParams:
        """The paper's setting: 200 trees, ``min_samples_split=100``, unlimited depth."""
        return cls(n_estimators=200, min_samples_split=100, min_samples_leaf=1, max_features="sqrt")

    def make(self, seed: int) -> ExtraTreesClassifier:
        return ExtraTreesClassifier(
            n_estimators=self.n_estimators,
            min_samples_split=self.min_samples_split,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            max_depth=self.max_depth,
            n_jobs=self.n_jobs,
            random_state=seed,
        )


@dataclass(frozen=True)
class BoostedParams:
    """The boosted imitator: ``rounds`` more XGBoost rounds per DIDA iteration."""

    rounds: int = 10
    max_depth: int = 6
    learning_rate: float = 0.2
    min_child_weight: float = 50.0
    subsample: float = 0.8
    colsample_bytree: float = 0.8
    nthread: int = 2
    max_bin: int = 256

    def booster_params(self, seed: int) -> dict:
        return {
            "objective": "multi:softprob",
            "num_class": 3,
            "base_score": 0.5,  # one constant for every class: margins of round ranges add up
            **hist_tree_params(self, seed),
        }


IMITATORS = ("xgboost", "extra-trees")


@dataclass(frozen=True)
class DIDAConfig:
    iterations: int = 30
    beta: str = "paper"  # "paper" (1, 0, 0, ...), "linear" (1 -> 0), "exponential"
    beta_decay: float = 0.5  # for "exponential": beta_i = decay ** (i - 1)
    imitator: str = "xgboost"
    boosted: BoostedParams = field(default_factory=BoostedParams)
    trees: ExtraTreesParams = field(default_factory=ExtraTreesParams)

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ConfigError("DIDA needs at least one iteration")
        if self.beta not in ("paper", "linear", "exponential"):
            raise ConfigError(f"unknown beta routine {self.beta!r} (paper, linear, exponential)")
        if self.imitator not in IMITATORS:
            raise ConfigError(
                f"unknown imitator {self.imitator!r} (choose {' or '.join(IMITATORS)})"
            )

    @classmethod
    def paper(cls, **changes) -> DIDAConfig:
        """The paper's trading setting: Extra Trees (200, min_samples_split=100), 30 iterations."""
        return cls(imitator="extra-trees", trees=ExtraTreesParams.paper(), **changes)

    def betas(self) -> np.ndarray:
        i = np.arange(1, self.iterations + 1)
        if self.beta == "paper":
            return (i == 1).astype(float)
        if self.beta == "linear":
            return 1.0 - (i - 1) / max(self.iterations - 1, 1)
        return self.beta_decay ** (i - 1)


def history_features(n_pending: int) -> np.ndarray:
    """``(3**n, n)`` the previous actions (newest first) encoded by each history index."""
    h = np.arange(n_histories(n_pending))
    cols = [(h // 3 ** (n_pending - 1 - i)) % 3 - 1 for i in range(n_pending)]
    return np.stack(cols, axis=1).astype(np.float32)


def expand_to_histories(table3: np.ndarray, n_pending: int) -> np.ndarray:
    """A ``(D, N, 3)`` table indexed by the last action to ``(D, N, 3**n)``."""
    if n_pending == 1:
        return table3
    last = np.arange(n_histories(n_pending)) // 3 ** (n_pending - 1)
    return table3[:, :, last]


class BoostedPolicy:
    """The first ``rounds`` rounds of a multi-class booster, as a classifier of actions."""

    def __init__(self, booster: xgb.Booster, rounds: int) -> None:
        self.booster = booster
        self.rounds = rounds

    def predict(self, x: np.ndarray) -> np.ndarray:
        p = self.booster.inplace_predict(x, iteration_range=(0, self.rounds))
        return (np.argmax(p, axis=1) - 1).astype(np.int8)


def _model_only(booster: xgb.Booster | None) -> xgb.Booster | None:
    """A copy of ``booster`` holding its trees only, not its training state.

    XGBoost continuing from the in-memory booster keeps drawing its subsamples from
    the process-wide generator where the last fit left it; continuing from the
    model alone reseeds from the parameters. Only the latter gives the same rounds
    whether the previous ones were fitted in this process or loaded from a
    checkpoint after a kill (:class:`DIDAState`).
    """
    if booster is None:
        return None
    return xgb.Booster(model_file=bytearray(booster.save_raw("ubj")))


class _Imitator:
    """Fits iteration after iteration; the boosted one continues its booster."""

    def __init__(self, config: DIDAConfig, seed: int) -> None:
        self.config = config
        self.seed = seed
        self.booster: xgb.Booster | None = None

    def fit(self, i: int, x: np.ndarray, y: np.ndarray, w: np.ndarray):
        if self.config.imitator == "extra-trees":
            model = self.config.trees.make(self.seed * 1000 + i)
            model.fit(x, y, sample_weight=w)
            return model
        b = self.config.boosted
        dm = xgb.DMatrix(x, label=(y.astype(np.int64) + 1), weight=w)
        self.booster = xgb.train(
            b.booster_params(self.seed),
            dm,
            num_boost_round=b.rounds,
            xgb_model=_model_only(self.booster),
        )
        return BoostedPolicy(self.booster, i * b.rounds)


def _history_rows(features: np.ndarray, n_pending: int) -> np.ndarray:
    """``(D * N * 3**n, F + n)`` every minute's features with every history, history-minor."""
    d, n, f = features.shape
    hist = history_features(n_pending)
    x = np.empty((d * n, len(hist), f + n_pending), dtype=np.float32)
    x[:, :, :f] = features.reshape(-1, 1, f)
    x[:, :, f:] = hist[None]
    return x.reshape(-1, f + n_pending)


def predict_table(model, features: np.ndarray, n_pending: int) -> np.ndarray:
    """``(D, N, 3**n)`` the imitator's action for every minute and every history."""
    return TablePredictor(features, n_pending)(model)


class TablePredictor:
    """An imitator's table on fixed features, iteration after iteration.

    The rows (every minute x every history) are built once. For the boosted imitator
    the class margins are kept and only the rounds added since the last call are
    evaluated, so an iteration's prediction costs the same at iteration 30 as at 1.
    """

    def __init__(self, features: np.ndarray, n_pending: int) -> None:
        self.shape = (*features.shape[:2], n_histories(n_pending))
        self.x = _history_rows(features, n_pending)
        self.margin: np.ndarray | None = None
        self.rounds = 0

    def __call__(self, model) -> np.ndarray:
        if isinstance(model, BoostedPolicy) and model.rounds >= self.rounds:
            if model.rounds > self.rounds or self.margin is None:
                inc = model.booster.inplace_predict(
                    self.x, iteration_range=(self.rounds, model.rounds), predict_type="margin"
                )
                # each range carries the (class-independent) base score once: argmax unchanged
                self.margin = inc if self.margin is None else self.margin + inc
                self.rounds = model.rounds
            return (np.argmax(self.margin, axis=1) - 1).astype(np.int8).reshape(self.shape)
        return model.predict(self.x).astype(np.int8).reshape(self.shape)


def sample_rollout(
    expert_table: np.ndarray,
    imitator_table: np.ndarray | None,
    beta: float,
    n_pending: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Roll out the mixture policy: each step the expert's action with probability
    ``beta``, else the imitator's. Returns actions and the visited history indices."""
    if imitator_table is None or beta >= 1.0:
        return rollout(expert_table, n_pending)
    if beta <= 0.0:
        return rollout(imitator_table, n_pending)
    use_expert = rng.random(expert_table.shape[:2]) < beta
    mixed = np.where(use_expert[..., None], expert_table, imitator_table)
    return rollout(mixed, n_pending)


@dataclass
class DIDAIteration:
    iteration: int
    beta: float
    rows: int  # distinct (minute, history) rows in the buffer
    weight: int  # visits in the buffer
    fit_s: float
    predict_s: float
    model: object  # ExtraTreesClassifier or BoostedPolicy


@dataclass
class DIDAState:
    """Everything iteration ``iteration + 1`` depends on, so a run can stop after any
    iteration and continue with identical results: the buffer's visit counts, the
    random generator's state, the last imitator's table on the training minutes, and
    the boosted imitator's booster (None for Extra Trees, refitted from scratch)."""

    iteration: int
    weights: np.ndarray
    rng_state: dict
    imitator: np.ndarray
    booster: xgb.Booster | None = None


def run_dida(
    features: np.ndarray,
    labels: np.ndarray,
    config: DIDAConfig,
    n_pending: int,
    seed: int = 0,
    on_iteration: Callable[[DIDAIteration, dict[str, np.ndarray]], None] | None = None,
    keep_tables: list[np.ndarray] | None = None,
    extra: dict[str, np.ndarray] | None = None,
    resume: DIDAState | None = None,
    on_state: Callable[[DIDAState], None] | None = None,
) -> list[DIDAIteration]:
    """Run DIDA on the training arrays.

    ``features`` ``(D, N, F)``: the delayed agent's market features at the bar closes;
    ``labels`` ``(D, N, 3**n)``: the expert's action on the undelayed state at each
    fill instant, for every history of previous actions. ``extra`` names other
    feature tables (validation, test years); ``on_iteration(it, tables)`` gets each
    iteration and its imitator's table on each of them. The model is dropped
    afterwards unless the callback keeps it. ``keep_tables`` collects each imitator's
    table on the training minutes.

    ``on_state(state)`` is called after ``on_iteration`` with what the next iteration
    needs (a checkpoint); ``resume`` continues after such a state. A resumed boosted
    run replays the margins of the finished iterations round range by round range,
    exactly as they were summed the first time, so its tables are bit-identical.
    """
    d, n, f = features.shape
    if labels.shape != (d, n, n_histories(n_pending)):
        raise ConfigError(
            f"labels must be (days, steps, {n_histories(n_pending)}), got {labels.shape}"
        )
    rng = np.random.default_rng(seed)
    weights = np.zeros(labels.shape, dtype=np.int32)
    hist_feat = history_features(n_pending)
    flat_feat = features.reshape(-1, f)
    imitator: np.ndarray | None = None
    learner = _Imitator(config, seed)
    train_pred = TablePredictor(features, n_pending)
    extra_pred = {k: TablePredictor(v, n_pending) for k, v in (extra or {}).items()}
    out: list[DIDAIteration] = []
    done = 0
    if resume is not None:
        if resume.weights.shape != labels.shape:
            raise ConfigError("the DIDA state to resume from describes other minutes")
        done = resume.iteration
        weights = resume.weights.astype(np.int32, copy=True)
        rng.bit_generator.state = resume.rng_state
        imitator = resume.imitator
        learner.booster = resume.booster
        if resume.booster is not None:
            for k in range(1, done + 1):
                policy = BoostedPolicy(resume.booster, k * config.boosted.rounds)
                imitator = train_pred(policy)
                for p in extra_pred.values():
                    p(policy)
    for i, beta in enumerate(config.betas(), start=1):
        if i <= done:
            continue
        _, visited = sample_rollout(labels, imitator, float(beta), n_pending, rng)
        dd, jj = np.indices((d, n))
        np.add.at(weights, (dd.ravel(), jj.ravel(), visited.ravel().astype(np.int64)), 1)
        idx = np.flatnonzero(weights.reshape(-1))
        minute, h = np.divmod(idx, labels.shape[2])
        x = np.empty((len(idx), f + n_pending), dtype=np.float32)
        x[:, :f] = flat_feat[minute]
        x[:, f:] = hist_feat[h]
        y = labels.reshape(-1)[idx]
        w = weights.reshape(-1)[idx].astype(np.float64)
        t0 = time.perf_counter()
        model = learner.fit(i, x, y, w)
        fit_s = time.perf_counter() - t0
        del x
        t0 = time.perf_counter()
        imitator = train_pred(model)
        tables = {k: p(model) for k, p in extra_pred.items()}
        pred_s = time.perf_counter() - t0
        if keep_tables is not None:
            keep_tables.append(imitator)
        it = DIDAIteration(i, float(beta), len(idx), int(w.sum()), fit_s, pred_s, model)
        if on_iteration is not None:
            on_iteration(it, tables)
        if on_state is not None:
            on_state(DIDAState(i, weights, rng.bit_generator.state, imitator, learner.booster))
        it.model = None  # type: ignore[assignment]  # the caller keeps what it needs
        out.append(it)
    return out


__all__ = [
    "BoostedParams",
    "BoostedPolicy",
    "DIDAConfig",
    "DIDAIteration",
    "DIDAState",
    "ExtraTreesParams",
    "expand_to_histories",
    "history_features",
    "TablePredictor",
    "predict_table",
    "run_dida",
]

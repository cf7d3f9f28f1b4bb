"""DIDA for trading: DAgger-style imitation of the undelayed expert under the delay.

The market is exogenous, so no environment is stepped (docs/design.md §3):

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

The imitator is any class of :mod:`fxdelay.learning.imitators` (Extra Trees, as in
the paper, or boosted trees continued across iterations), chosen by name there.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fxdelay.backtest.engine import n_histories, rollout
from fxdelay.common.errors import ConfigError
from fxdelay.learning.imitators import (
    BoostedParams,
    ExtraTreesParams,
    FeatureBlock,
    Imitator,
    describe_imitator,
    history_features,
    imitator_class,
    make_imitator,
)


@dataclass(frozen=True)
class DIDAConfig:
    """DIDA's settings. ``params`` are the imitator's own (its registry class's
    ``Params``); left out, that class's defaults."""

    iterations: int = 30
    beta: str = "paper"  # "paper" (1, 0, 0, ...), "linear" (1 -> 0), "exponential"
    beta_decay: float = 0.5  # for "exponential": beta_i = decay ** (i - 1)
    imitator: str = "xgboost"
    params: object = None

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ConfigError("DIDA needs at least one iteration")
        if self.beta not in ("paper", "linear", "exponential"):
            raise ConfigError(f"unknown beta routine {self.beta!r} (paper, linear, exponential)")
        cls = imitator_class(self.imitator)
        if self.params is None:
            object.__setattr__(self, "params", cls.Params())
        elif not isinstance(self.params, cls.Params):
            raise ConfigError(
                f"imitator {self.imitator!r} takes {cls.Params.__name__}, "
                f"not {type(self.params).__name__}"
            )

    @classmethod
    def paper(cls, **changes) -> DIDAConfig:
        """The paper's trading setting: Extra Trees (200 trees, min_samples_split=100,
        sqrt features, one forest), 30 iterations. The paper's state, the 60 raw
        one-minute changes, is the market's ``state="lags"`` (see ``RunConfig.paper``)."""
        return cls(imitator="extra-trees", params=ExtraTreesParams.paper(), **changes)

    def with_threads(self, threads: int) -> DIDAConfig:
        return dataclasses.replace(self, params=dataclasses.replace(self.params, threads=threads))

    def describe(self) -> str:
        return describe_imitator(self.imitator, self.params)

    def betas(self) -> np.ndarray:
        i = np.arange(1, self.iterations + 1)
        if self.beta == "paper":
            return (i == 1).astype(float)
        if self.beta == "linear":
            return 1.0 - (i - 1) / max(self.iterations - 1, 1)
        return self.beta_decay ** (i - 1)


def expand_to_histories(table3: np.ndarray, n_pending: int) -> np.ndarray:
    """A ``(D, N, 3)`` table indexed by the last action to ``(D, N, 3**n)``."""
    if n_pending == 1:
        return table3
    last = np.arange(n_histories(n_pending)) // 3 ** (n_pending - 1)
    return table3[:, :, last]


def predict_table(imitator: Imitator, features: np.ndarray, n_pending: int) -> np.ndarray:
    """``(D, N, 3**n)`` the imitator's action for every minute and every history."""
    return imitator.table(FeatureBlock(features, n_pending))


def imitation_agreement(table: np.ndarray, labels: np.ndarray, n_pending: int) -> dict:
    """How well an imitator's table matches the expert's labels ``(D, N, 3**n)``:
    along the expert's own trajectory (the rows DIDA's first iteration learns from),
    along the imitator's trajectory (the rows it will actually meet)."""
    e_acts, e_hist = rollout(labels, n_pending)
    e_hist = e_hist[..., None].astype(np.int64)
    on_expert = np.take_along_axis(table, e_hist, -1)[..., 0] == e_acts
    acts, hist = rollout(table, n_pending)
    own = acts == np.take_along_axis(labels, hist[..., None].astype(np.int64), -1)[..., 0]
    return {
        "agreement_expert_path": float(on_expert.mean()),
        "agreement_own_path": float(own.mean()),
    }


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
    model: Imitator  # this iteration's imitator (a snapshot, unchanged by later fits)


@dataclass
class DIDAState:
    """Everything iteration ``iteration + 1`` depends on, so a run can stop after any
    iteration and continue with identical results: the buffer's visit counts, the
    random generator's state, the last imitator's table on the training minutes, and
    the imitator to continue from (None for one refitted from scratch, Extra Trees)."""

    iteration: int
    weights: np.ndarray
    rng_state: dict
    imitator: np.ndarray
    model: Imitator | None = None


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
    flat_feat = features.reshape(-1, f)
    imitator: np.ndarray | None = None
    learner = make_imitator(config.imitator, config.params, seed, n_pending)
    train_block = FeatureBlock(features, n_pending)
    blocks = {k: FeatureBlock(v, n_pending) for k, v in (extra or {}).items()}
    out: list[DIDAIteration] = []
    done = 0
    if resume is not None:
        if resume.weights.shape != labels.shape:
            raise ConfigError("the DIDA state to resume from describes other minutes")
        done = resume.iteration
        weights = resume.weights.astype(np.int32, copy=True)
        rng.bit_generator.state = resume.rng_state
        imitator = resume.imitator
        if resume.model is not None:
            learner = resume.model
            learner.replay(done, [train_block, *blocks.values()])
    for i, beta in enumerate(config.betas(), start=1):
        if i <= done:
            continue
        _, visited = sample_rollout(labels, imitator, float(beta), n_pending, rng)
        dd, jj = np.indices((d, n))
        np.add.at(weights, (dd.ravel(), jj.ravel(), visited.ravel().astype(np.int64)), 1)
        idx = np.flatnonzero(weights.reshape(-1))
        minute, h = np.divmod(idx, labels.shape[2])
        x = np.ascontiguousarray(flat_feat[minute], dtype=np.float32)
        y = labels.reshape(-1)[idx]
        w = weights.reshape(-1)[idx].astype(np.float64)
        t0 = time.perf_counter()
        learner.fit(i, x, h, y, w)
        fit_s = time.perf_counter() - t0
        del x
        t0 = time.perf_counter()
        imitator = learner.table(train_block)
        tables = {k: learner.table(b) for k, b in blocks.items()}
        pred_s = time.perf_counter() - t0
        if keep_tables is not None:
            keep_tables.append(imitator)
        snap = learner.snapshot()
        it = DIDAIteration(i, float(beta), len(idx), int(w.sum()), fit_s, pred_s, snap)
        if on_iteration is not None:
            on_iteration(it, tables)
        if on_state is not None:
            model = snap if learner.continues else None
            on_state(DIDAState(i, weights, rng.bit_generator.state, imitator, model))
        it.model = None  # type: ignore[assignment]  # the caller keeps what it needs
        out.append(it)
    return out


__all__ = [
    "BoostedParams",
    "DIDAConfig",
    "DIDAIteration",
    "DIDAState",
    "ExtraTreesParams",
    "expand_to_histories",
    "history_features",
    "imitation_agreement",
    "predict_table",
    "run_dida",
]

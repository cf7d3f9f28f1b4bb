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
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import Any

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

#: DIDA's beta routines (the share of the expert's actions in iteration i's rollouts),
#: resolved in :meth:`DIDAConfig.betas`
BETAS: tuple[str, ...] = ("paper", "linear", "exponential")


@dataclass(frozen=True)
class DIDAConfig:
    """DIDA's settings. ``params`` are the imitator's own (its registry class's
    ``Params``); left out, that class's defaults. The imitator is Extra Trees, the
    paper's choice and the one the user asked for; ``"xgboost"`` is the boosted
    alternative."""

    iterations: int = 30
    beta: str = "paper"  # "paper" (1, 0, 0, ...), "linear" (1 -> 0), "exponential"
    beta_decay: float = 0.5  # for "exponential": beta_i = decay ** (i - 1)
    imitator: str = "extra-trees"
    params: object = None

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ConfigError("DIDA needs at least one iteration")
        if self.beta not in BETAS:
            raise ConfigError(f"unknown beta routine {self.beta!r} ({', '.join(BETAS)})")
        cls = imitator_class(self.imitator)
        if self.params is None:
            object.__setattr__(self, "params", cls.Params())
        elif not isinstance(self.params, cls.Params):
            raise ConfigError(
                f"imitator {self.imitator!r} takes {cls.Params.__name__}, "
                f"not {type(self.params).__name__}"
            )

    @classmethod
    def paper(cls, **changes: Any) -> DIDAConfig:
        """The paper's trading setting: Extra Trees (200 trees, min_samples_split=100,
        sqrt features, one forest), 30 iterations. The paper's state, the 60 raw
        one-minute changes, is the market's ``state="lags"`` (see ``RunConfig.paper``)."""
        return cls(imitator="extra-trees", params=ExtraTreesParams.paper(), **changes)

    @property
    def threads(self) -> int:
        """The imitator's worker threads (every imitator's ``Params`` has them)."""
        return int(getattr(self.params, "threads", 1))

    def with_threads(self, threads: int) -> DIDAConfig:
        params: Any = self.params
        return dataclasses.replace(self, params=dataclasses.replace(params, threads=threads))

    def describe(self) -> str:
        return describe_imitator(self.imitator, self.params)

    def betas(self) -> np.ndarray:
        i = np.arange(1, self.iterations + 1)
        if self.beta == "paper":
            return np.asarray((i == 1).astype(float))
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


def imitation_agreement(table: np.ndarray, labels: np.ndarray, n_pending: int) -> dict[str, Any]:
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


@dataclass(frozen=True)
class DIDAState:
    """Everything iteration ``iteration + 1`` depends on, so a run can stop after any
    iteration and continue with identical results: the buffer's visit counts, the
    random generator's state, the last imitator's table on the training minutes, and
    the imitator to continue from (None for one refitted from scratch, Extra Trees).
    A snapshot: later iterations do not change it."""

    iteration: int
    weights: np.ndarray
    rng_state: Mapping[str, Any]
    imitator: np.ndarray
    model: Imitator | None = None


@dataclass(frozen=True)
class DIDARecord:
    """One finished DIDA iteration: the one thing :class:`DIDA` reports (its ``step``).

    ``table`` is the new imitator's action table on the training minutes, ``tables`` its
    tables on each extra feature block (validation, test years), ``model`` the imitator
    itself (a snapshot, unchanged by later fits; None in :func:`run_dida`'s list),
    ``state`` what a checkpoint must hold to continue after this iteration.
    """

    iteration: int
    beta: float
    rows: int  # distinct (minute, history) rows in the buffer
    weight: int  # visits in the buffer
    fit_s: float
    predict_s: float
    model: Imitator | None
    table: np.ndarray
    tables: Mapping[str, np.ndarray]
    state: DIDAState


class DIDA:
    """DIDA on the training arrays, one iteration per :meth:`step` (iterating the object
    runs the remaining ones), as the control side's ``fxdelay.control.dida.DIDA``:
    a config, ``step()`` returning one typed record, a state to checkpoint and resume.

    ``features`` ``(D, N, F)``: the delayed agent's market features at the bar closes;
    ``labels`` ``(D, N, 3**n)``: the expert's action on the labelled state (the
    undelayed state at each fill instant), for every history of previous actions.
    ``extra`` names other feature tables (validation, test years) each record carries
    the imitator's table on. ``resume`` continues after a :class:`DIDAState`; a resumed
    boosted run replays the margins of the finished iterations round range by round
    range, exactly as they were summed the first time, so its tables are bit-identical.
    """

    def __init__(
        self,
        features: np.ndarray,
        labels: np.ndarray,
        config: DIDAConfig,
        n_pending: int,
        *,
        seed: int = 0,
        extra: Mapping[str, np.ndarray] | None = None,
        resume: DIDAState | None = None,
    ) -> None:
        d, n, f = features.shape
        if labels.shape != (d, n, n_histories(n_pending)):
            raise ConfigError(
                f"labels must be (days, steps, {n_histories(n_pending)}), got {labels.shape}"
            )
        self.config = config
        self.n_pending = n_pending
        self.labels = labels
        self.rng = np.random.default_rng(seed)
        self.weights = np.zeros(labels.shape, dtype=np.int32)
        self.flat_features = features.reshape(-1, f)
        self.imitator: np.ndarray | None = None  # the last imitator's training table
        self.learner: Imitator = make_imitator(config.imitator, config.params, seed, n_pending)
        self.train_block = FeatureBlock(features, n_pending)
        self.blocks = {k: FeatureBlock(v, n_pending) for k, v in (extra or {}).items()}
        self.betas = config.betas()
        self.iteration = 0  # iterations completed
        if resume is not None:
            if resume.weights.shape != labels.shape:
                raise ConfigError("the DIDA state to resume from describes other minutes")
            self.iteration = resume.iteration
            self.weights = resume.weights.astype(np.int32, copy=True)
            self.rng.bit_generator.state = resume.rng_state
            self.imitator = resume.imitator
            if resume.model is not None:
                self.learner = resume.model
                self.learner.replay(self.iteration, [self.train_block, *self.blocks.values()])

    @property
    def done(self) -> bool:
        return self.iteration >= self.config.iterations

    def __iter__(self) -> Iterator[DIDARecord]:
        while not self.done:
            yield self.step()

    def step(self) -> DIDARecord:
        """One iteration: roll out the beta-mixture, add its visits to the buffer, fit the
        imitator on the whole buffer, tabulate it on every block."""
        if self.done:
            raise ConfigError(f"DIDA has run all its {self.config.iterations} iterations")
        i = self.iteration + 1
        beta = float(self.betas[i - 1])
        labels, weights = self.labels, self.weights
        d, n, _ = labels.shape
        _, visited = sample_rollout(labels, self.imitator, beta, self.n_pending, self.rng)
        dd, jj = np.indices((d, n))
        np.add.at(weights, (dd.ravel(), jj.ravel(), visited.ravel().astype(np.int64)), 1)
        idx = np.flatnonzero(weights.reshape(-1))
        minute, h = np.divmod(idx, labels.shape[2])
        x = np.ascontiguousarray(self.flat_features[minute], dtype=np.float32)
        y = labels.reshape(-1)[idx]
        w = weights.reshape(-1)[idx].astype(np.float64)
        t0 = time.perf_counter()
        self.learner.fit(i, x, h, y, w)
        fit_s = time.perf_counter() - t0
        del x
        t0 = time.perf_counter()
        self.imitator = self.learner.table(self.train_block)
        tables = {k: self.learner.table(b) for k, b in self.blocks.items()}
        predict_s = time.perf_counter() - t0
        self.iteration = i
        snap = self.learner.snapshot()
        state = DIDAState(
            i,
            weights.copy(),
            self.rng.bit_generator.state,
            self.imitator,
            snap if self.learner.continues else None,
        )
        return DIDARecord(
            i, beta, len(idx), int(w.sum()), fit_s, predict_s, snap, self.imitator, tables, state
        )


def run_dida(
    features: np.ndarray,
    labels: np.ndarray,
    config: DIDAConfig,
    n_pending: int,
    seed: int = 0,
    extra: Mapping[str, np.ndarray] | None = None,
    resume: DIDAState | None = None,
) -> list[DIDARecord]:
    """Every remaining iteration of :class:`DIDA`, as a list of records with their tables
    and states but not their models (thirty forests would hold gigabytes): for tests and
    short runs. Iterate :class:`DIDA` itself to keep a model, as
    :func:`fxdelay.learning.dida_run.train_dida_run` does."""
    dida = DIDA(features, labels, config, n_pending, seed=seed, extra=extra, resume=resume)
    return [dataclasses.replace(r, model=None) for r in dida]


__all__ = [
    "BoostedParams",
    "DIDA",
    "DIDAConfig",
    "DIDARecord",
    "DIDAState",
    "ExtraTreesParams",
    "expand_to_histories",
    "history_features",
    "imitation_agreement",
    "predict_table",
    "run_dida",
]

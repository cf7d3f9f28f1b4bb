"""Fitted Q-Iteration with XGBoost, using the market's exogeneity.

Orders do not move the price, so one pass over history gives the transition of
every (position, action) pair, and ``Q(s, pos, a) = Q~(s, a) - |a - pos| cost(s)``
(docs/design.md §3): only ``Q~`` is learned, one regressor per action, each fitted on
every minute. The target of iteration k is

    y_a(s_j) = a * ret_j + gamma * max_a' [Q~_{k-1}(s_{j+1}, a') - |a' - a| cost_{j+1}]

and at the session's last step ``y_a = a * ret - |a| cost_N`` (the forced close).
Rewards are scaled to basis points so the regressor works on O(1) numbers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import xgboost as xgb

from fxdelay.common.errors import ConfigError

ACTION_VALUES = np.array([-1.0, 0.0, 1.0])


@dataclass(frozen=True)
class XGBParams:
    """Hard regularisation by default: shallow trees, large leaves (docs/design.md §6)."""

    n_estimators: int = 60
    max_depth: int = 4
    learning_rate: float = 0.1
    min_child_weight: float = 2000.0
    subsample: float = 0.5
    colsample_bytree: float = 0.5
    reg_lambda: float = 1.0
    nthread: int = 2
    max_bin: int = 256

    def booster_params(self, seed: int) -> dict[str, Any]:
        return {
            "objective": "reg:squarederror",
            "lambda": self.reg_lambda,
            **hist_tree_params(self, seed),
        }


def hist_tree_params(p: Any, seed: int) -> dict[str, Any]:
    """XGBoost ``hist`` parameters shared by the expert's regressors and DIDA's imitator."""
    return {
        "tree_method": "hist",
        "max_depth": p.max_depth,
        "eta": p.learning_rate,
        "min_child_weight": p.min_child_weight,
        "subsample": p.subsample,
        "colsample_bytree": p.colsample_bytree,
        "nthread": p.nthread,
        "seed": seed,
        "max_bin": p.max_bin,
        "verbosity": 0,
    }


@dataclass(frozen=True)
class FQIConfig:
    """FQI's settings. ``iterations=4`` was chosen by ``fxdelay expert search`` on the
    validation year 2018 only (2019 never read): with the cumulative-change state the
    2018 score falls as iterations are added (iterations 1-2 score best), and the mean of
    iterations 2-4 over two seeds (+13.5 %) beat every other setting scored on two seeds
    (docs/results/fqi_search/)."""

    gamma: float = 0.9
    iterations: int = 4
    reward_scale: float = 1e4  # rewards in basis points of the invested amount
    xgb: XGBParams = field(default_factory=XGBParams)

    def __post_init__(self) -> None:
        if not 0 <= self.gamma <= 1:
            raise ConfigError(f"gamma must lie in [0, 1], got {self.gamma}")
        if self.iterations < 1:
            raise ConfigError("FQI needs at least one iteration")


class QModel:
    """``Q~(s, a)`` for the three actions: one XGBoost booster per action."""

    def __init__(self, boosters: list[xgb.Booster], reward_scale: float) -> None:
        if len(boosters) != 3:
            raise ConfigError("a Q model needs one booster per action (3)")
        self.boosters = boosters
        self.reward_scale = reward_scale

    def q_tilde(self, features: np.ndarray) -> np.ndarray:
        """``(..., 3)`` Q~ in basis points for features of shape ``(..., F)``."""
        flat = features.reshape(-1, features.shape[-1])
        q = np.stack([b.inplace_predict(flat) for b in self.boosters], axis=1)
        return q.reshape(*features.shape[:-1], 3).astype(np.float64)

    def greedy_table(self, features: np.ndarray, cost: np.ndarray) -> np.ndarray:
        """``(D, N, 3)`` greedy action for each previous position (-1, 0, +1).

        ``cost`` is the half-spread cost per unit traded at each decision, ``(D, N)``.
        """
        return greedy_from_q(self.q_tilde(features), cost * self.reward_scale)


def greedy_from_q(q: np.ndarray, cost_scaled: np.ndarray) -> np.ndarray:
    """``argmax_a Q~(s, a) - |a - pos| cost`` for pos in (-1, 0, +1); ties go to the action
    that trades least, then to flat."""
    switch = np.abs(ACTION_VALUES[None, :] - ACTION_VALUES[:, None])  # [pos, a]
    full = q[..., None, :] - switch * cost_scaled[..., None, None]  # (..., pos, a)
    # tiny preference against trading, then for flat, so exact ties are deterministic
    full = full - 1e-9 * switch - 1e-12 * np.abs(ACTION_VALUES)
    return np.asarray(ACTION_VALUES[np.argmax(full, axis=-1)].astype(np.int8))


def fqi_targets(
    q_next: np.ndarray | None, ret: np.ndarray, cost: np.ndarray, gamma: float, scale: float
) -> np.ndarray:
    """Targets ``(D, N, 3)`` of one FQI iteration from ``Q~_{k-1}`` on the same rows.

    ``ret`` is ``(D, N)``, ``cost`` ``(D, N + 1)``; ``q_next`` is ``Q~_{k-1}`` ``(D, N, 3)``
    or None for the first iteration (``Q~_0 = 0``).
    """
    a = ACTION_VALUES
    y: np.ndarray = a[None, None, :] * (ret * scale)[..., None]
    c = cost * scale
    cont = np.zeros_like(y)
    if q_next is not None:
        switch = np.abs(a[:, None] - a[None, :])  # [a (this step), a' (next step)]
        nxt = q_next[:, 1:, None, :] - switch[None, None] * c[:, 1:-1, None, None]
        cont[:, :-1] = nxt.max(axis=-1)
    cont[:, -1] = -np.abs(a)[None, :] * c[:, -1:]  # forced close at the session end
    y[:, :-1] += gamma * cont[:, :-1]
    y[:, -1] += cont[:, -1]
    return y


@dataclass
class FQIResult:
    models: list[QModel]  # one per iteration
    scores: list[float]  # validation score per iteration (nan where none)

    @property
    def best_iteration(self) -> int:
        """1-based iteration with the best validation score (the last one if none)."""
        s = np.asarray(self.scores, dtype=float)
        if np.all(np.isnan(s)):
            return len(self.models)
        return int(np.nanargmax(s)) + 1


def fit_fqi(
    features: np.ndarray,
    ret: np.ndarray,
    cost: np.ndarray,
    config: FQIConfig,
    seed: int = 0,
    score: Callable[[int, QModel], float] | None = None,
    progress: Callable[[int, float], None] | None = None,
    start: FQIResult | None = None,
) -> FQIResult:
    """Run FQI on one period's arrays.

    ``features`` ``(D, N, F)`` are the states at the decisions, ``ret`` ``(D, N)`` the
    mid return of each step, ``cost`` ``(D, N + 1)`` the half-spread cost per unit
    traded at each fill. ``score(k, model)`` (e.g. a validation backtest) is called
    after every iteration, then ``progress(k, score)`` (where a checkpoint is saved).

    ``start`` resumes from finished iterations (models reloaded from a checkpoint):
    iteration k depends on the past only through ``Q~_{k-1}``, and each booster is
    seeded by its parameters alone, so a resumed run ends identical to an
    uninterrupted one.
    """
    d, n, f = features.shape
    if ret.shape != (d, n) or cost.shape != (d, n + 1):
        raise ConfigError("features, returns and costs do not describe the same minutes")
    x = np.ascontiguousarray(features.reshape(-1, f), dtype=np.float32)
    dm = xgb.QuantileDMatrix(x, label=np.zeros(len(x), np.float32), max_bin=config.xgb.max_bin)
    params = config.xgb.booster_params(seed)
    models: list[QModel] = list(start.models) if start else []
    scores: list[float] = list(start.scores) if start else []
    q_prev: np.ndarray | None = models[-1].q_tilde(x).reshape(d, n, 3) if models else None
    for k in range(len(models) + 1, config.iterations + 1):
        y = fqi_targets(q_prev, ret, cost, config.gamma, config.reward_scale)
        boosters = []
        for ai in range(3):
            dm.set_label(y[..., ai].reshape(-1).astype(np.float32))
            boosters.append(xgb.train(params, dm, num_boost_round=config.xgb.n_estimators))
        model = QModel(boosters, config.reward_scale)
        models.append(model)
        q_prev = model.q_tilde(x).reshape(d, n, 3)
        scores.append(float(score(k, model)) if score else float("nan"))
        if progress:
            progress(k, scores[-1])
    return FQIResult(models, scores)

"""DIDA for trading: the Bayes-optimal imitator as a known answer, the buffer, the betas."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import norm

from fxdelay.backtest import rollout
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.learning.dida import (
    BoostedParams,
    DIDAConfig,
    ExtraTreesParams,
    expand_to_histories,
    history_features,
    predict_table,
    run_dida,
)
from fxdelay.learning.imitators import (
    IMITATORS as REGISTRY,
)
from fxdelay.learning.imitators import (
    ExtraTreesImitator,
    FeatureBlock,
    make_imitator,
)

THETA, SIGMA = 0.5, 0.5
SMALL_TREES = ExtraTreesParams(n_estimators=30, min_samples_split=40, max_features=1.0, threads=1)


def expert(z: np.ndarray, pos: int) -> np.ndarray:
    """Hysteresis: long above theta, short below -theta, else hold the position."""
    return np.where(z > THETA, 1, np.where(z < -THETA, -1, pos)).astype(np.int8)


def bayes_action(x: np.ndarray, pos: int) -> np.ndarray:
    """Most probable expert action given the delayed observation x, where the undelayed
    state is z = x + N(0, sigma^2) (the part of the move the delay hides)."""
    p_long = norm.sf((THETA - x) / SIGMA)
    p_short = norm.cdf((-THETA - x) / SIGMA)
    p_hold = 1 - p_long - p_short
    probs = np.stack([p_short, np.zeros_like(x), p_long], axis=-1)
    probs[..., pos + 1] += p_hold
    return (np.argmax(probs, axis=-1) - 1).astype(np.int8)


def synthetic(days: int, steps: int, seed: int):
    rng = np.random.default_rng(seed)
    x = rng.normal(0, 1, (days, steps))
    z = x + rng.normal(0, SIGMA, (days, steps))
    noise = rng.normal(0, 1, (days, steps))  # an irrelevant feature
    feats = np.stack([x, noise], axis=-1).astype(np.float32)
    labels = np.stack([expert(z, p) for p in (-1, 0, 1)], axis=-1)
    return feats, labels, x


IMITATORS = {
    "extra-trees (paper-like, one forest)": DIDAConfig(
        iterations=3, imitator="extra-trees", params=SMALL_TREES
    ),
    "extra-trees (default)": DIDAConfig(
        iterations=3,
        imitator="extra-trees",
        params=dataclasses.replace(ExtraTreesParams(), n_estimators=30, threads=1),
    ),
    "xgboost": DIDAConfig(
        iterations=3,
        params=BoostedParams(
            rounds=10, learning_rate=0.3, min_child_weight=50, max_depth=3, threads=1
        ),
    ),
}


@pytest.mark.parametrize("imitator", sorted(IMITATORS))
def test_dida_learns_the_bayes_optimal_delayed_policy(imitator):
    feats, labels, _ = synthetic(200, 100, seed=0)
    cfg = IMITATORS[imitator]
    tf, tl, tx = synthetic(100, 100, seed=1)
    seen = []
    run_dida(
        feats,
        labels,
        cfg,
        n_pending=1,
        seed=0,
        extra={"test": tf},
        on_iteration=lambda it, t: seen.append(t),
    )
    table = seen[-1]["test"]
    bayes = np.stack([bayes_action(tx, p) for p in (-1, 0, 1)], axis=-1)
    agree = (table == bayes).mean()
    assert agree > 0.95, agree
    # along the imitator's own trajectory it is as accurate as the Bayes rule, not more
    acts, hist = rollout(table, 1)
    label_on_path = np.take_along_axis(tl, hist[..., None].astype(np.int64), axis=-1)[..., 0]
    bayes_on_path = np.take_along_axis(bayes, hist[..., None].astype(np.int64), axis=-1)[..., 0]
    acc, acc_star = (acts == label_on_path).mean(), (bayes_on_path == label_on_path).mean()
    assert acc == pytest.approx(acc_star, abs=0.02)
    assert acc < 0.97  # the delay hides something: no imitator can be perfect here


def test_buffer_keeps_each_minute_and_history_once_with_visit_counts():
    feats, labels, _ = synthetic(20, 50, seed=2)
    cfg = DIDAConfig(iterations=4, imitator="extra-trees", params=SMALL_TREES)
    its = run_dida(feats, labels, cfg, n_pending=1, seed=0)
    assert [it.weight for it in its] == [1000, 2000, 3000, 4000]
    assert its[0].rows == 1000  # the expert's own trajectory: one row per minute
    assert all(a.rows <= b.rows <= 3000 for a, b in zip(its, its[1:], strict=False))
    assert [it.beta for it in its] == [1.0, 0.0, 0.0, 0.0]


def test_first_iteration_follows_the_expert():
    feats, labels, _ = synthetic(10, 30, seed=3)
    kept: list[np.ndarray] = []
    run_dida(
        feats,
        labels,
        DIDAConfig(iterations=1, imitator="extra-trees", params=SMALL_TREES),
        1,
        keep_tables=kept,
    )
    assert kept[0].shape == labels.shape


@pytest.mark.parametrize(
    "routine, expected",
    [
        ("paper", [1, 0, 0, 0]),
        ("linear", [1, 2 / 3, 1 / 3, 0]),
        ("exponential", [1, 0.5, 0.25, 0.125]),
    ],
)
def test_beta_routines(routine, expected):
    np.testing.assert_allclose(DIDAConfig(iterations=4, beta=routine).betas(), expected)


def test_histories_for_two_pending_actions():
    hf = history_features(2)
    assert hf.shape == (9, 2)
    assert hf[4].tolist() == [0, 0]  # all flat
    assert hf[7].tolist() == [1, 0]  # a_{j-1} = +1, a_{j-2} = 0
    t3 = np.arange(3, dtype=np.int8)[None, None, :] - 1
    t9 = expand_to_histories(t3, 2)
    assert t9[0, 0].tolist() == hf[:, 0].tolist()  # indexed by the newest action


def test_feature_block_covers_every_history():
    feats = np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4)
    block = FeatureBlock(feats, 2)
    assert block.shape == (2, 3, 9)
    x = block.joint().reshape(2, 3, 9, 6)
    assert np.array_equal(x[..., :4], np.broadcast_to(feats[:, :, None, :], (2, 3, 9, 4)))
    assert np.array_equal(x[1, 2, :, 4:], history_features(2))


def test_registry_resolves_every_imitator_and_refuses_others():
    assert set(REGISTRY) == {"xgboost", "extra-trees"}
    for name, cls in REGISTRY.items():
        cfg = DIDAConfig(imitator=name)
        assert isinstance(cfg.params, cls.Params) and cfg.describe()
    with pytest.raises(ConfigError):
        DIDAConfig(imitator="random-forest")
    with pytest.raises(ConfigError):
        DIDAConfig(imitator="xgboost", params=ExtraTreesParams())
    paper = DIDAConfig.paper()
    assert paper.imitator == "extra-trees" and paper.params == ExtraTreesParams.paper()
    assert paper.params.n_estimators == 200 and paper.params.min_samples_split == 100


def test_per_history_forests_equal_one_forest_where_both_must_agree():
    """Discrete features and a noiseless rule of (feature, previous action): every
    leaf of a fully grown tree is pure in both layouts, so both give the rule itself."""
    rng = np.random.default_rng(5)
    x = rng.integers(0, 4, (40, 25, 2)).astype(np.float32)
    rule = np.stack(  # go long on x0 = 3, short on x0 = 0, else hold; flat when x1 = 2
        [
            np.where(
                x[..., 1] == 2, 0, np.where(x[..., 0] == 3, 1, np.where(x[..., 0] == 0, -1, p))
            )
            for p in (-1, 0, 1)
        ],
        axis=-1,
    ).astype(np.int8)
    m = x.shape[0] * x.shape[1]
    rows = np.repeat(x.reshape(m, 2), 3, axis=0)
    h = np.tile(np.arange(3), m)
    y = rule.reshape(-1)
    w = rng.integers(1, 4, len(y)).astype(float)
    block = FeatureBlock(rng.integers(0, 4, (10, 25, 2)).astype(np.float32), 1)
    tables = {}
    for per_history in (False, True):
        p = ExtraTreesParams(
            n_estimators=5,
            min_samples_split=2,
            max_features=1.0,
            per_history=per_history,
            threads=1,
        )
        imitator = make_imitator("extra-trees", p, seed=0, n_pending=1)
        imitator.fit(1, rows, h, y, w)
        assert len(imitator.forests) == (3 if per_history else 1)
        tables[per_history] = imitator.table(block)
    f = block.flat.reshape(10, 25, 2)
    want = np.stack(
        [
            np.where(
                f[..., 1] == 2, 0, np.where(f[..., 0] == 3, 1, np.where(f[..., 0] == 0, -1, p))
            )
            for p in (-1, 0, 1)
        ],
        axis=-1,
    )
    assert np.array_equal(tables[False], want) and np.array_equal(tables[True], want)


def test_saved_imitators_reload_to_identical_tables(tmp_path):
    feats, labels, _ = synthetic(30, 40, seed=6)
    block = FeatureBlock(feats, 1)
    for name, cfg in (
        ("xgboost", IMITATORS["xgboost"]),
        ("extra-trees", IMITATORS["extra-trees (default)"]),
    ):
        kept = []
        run_dida(
            feats, labels, cfg, 1, on_iteration=lambda it, _t, kept=kept: kept.append(it.model)
        )
        folder = tmp_path / name
        folder.mkdir()
        kept[1].save(folder)
        again = REGISTRY[name].load(folder, cfg.params, 0, 1, 2)
        assert np.array_equal(again.table(FeatureBlock(feats, 1)), kept[1].table(block))
        if name == "extra-trees":  # only the saved iteration's forest exists
            with pytest.raises(ModelError):
                REGISTRY[name].load(folder, cfg.params, 0, 1, 3)
    assert isinstance(again, ExtraTreesImitator)


def test_bad_dida_config():
    with pytest.raises(ConfigError):
        DIDAConfig(iterations=0)
    with pytest.raises(ConfigError):
        DIDAConfig(beta="cosine")
    with pytest.raises(ConfigError):
        run_dida(np.zeros((2, 3, 4), np.float32), np.zeros((2, 3, 2), np.int8), DIDAConfig(), 1)


def test_incremental_margins_equal_a_full_prediction():
    """The boosted imitator adds only new rounds to a block's margins; that must agree
    with predicting the booster's whole prefix on a fresh block."""
    feats, labels, _ = synthetic(30, 40, seed=4)
    cfg = DIDAConfig(iterations=3, params=BoostedParams(rounds=5, threads=1))
    got, models = [], []

    def keep(it, tables):
        got.append(tables["same"])
        models.append(it.model)

    its = run_dida(feats, labels, cfg, 1, extra={"same": feats}, on_iteration=keep)
    assert [m.rounds for m in models] == [5, 10, 15] and len(its) == 3
    assert its[-1].model is None  # dropped after the callback
    final = models[-1]
    for k, want in zip((1, 2, 3), got, strict=True):
        assert np.array_equal(predict_table(final.at_iteration(k), feats, 1), want)
    # one block asked for a shorter prefix after a longer one starts again, correctly
    block = FeatureBlock(feats, 1)
    final.table(block)
    assert np.array_equal(final.at_iteration(1).table(block), got[0])

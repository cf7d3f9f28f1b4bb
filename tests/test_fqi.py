"""FQI: the exact answer of dynamic programming, the Q decomposition, determinism."""

from __future__ import annotations

import numpy as np
import pytest
import xgboost as xgb
from market_helpers import exact_xgb

from fxdelay.learning.fqi import (
    ACTION_VALUES,
    FQIConfig,
    FQIResult,
    XGBParams,
    fit_fqi,
    greedy_from_q,
)

# Exact cell means: deep trees, step 1, no shrinkage or sampling; extra rounds fit what a
# greedy first tree could not split (interactions of position and action).
EXACT = exact_xgb(n_estimators=20, max_depth=12)

# A mean-reverting Markov chain on one-minute moves of -1, 0, +1 basis point.
MOVES = np.array([-1.0, 0.0, 1.0])
P = np.array([[0.2, 0.2, 0.6], [1 / 3, 1 / 3, 1 / 3], [0.6, 0.2, 0.2]])
UNIT, COST, GAMMA, STEPS = 1e-4, 0.1e-4, 0.9, 4


def dynamic_programming() -> np.ndarray:
    """Exact ``Q~[j, move, a]`` (basis points) of the chain with a forced close."""
    a = ACTION_VALUES
    q = np.zeros((STEPS, 3, 3))
    switch = np.abs(a[:, None] - a[None, :])  # [a, a']
    for j in reversed(range(STEPS)):
        for m in range(3):
            for ai in range(3):
                total = 0.0
                for m2 in range(3):
                    r = a[ai] * MOVES[m2]  # bp
                    if j == STEPS - 1:
                        cont = -abs(a[ai]) * COST / UNIT
                    else:
                        cont = GAMMA * np.max(q[j + 1, m2] - switch[ai] * COST / UNIT)
                    total += P[m, m2] * (r + cont)
                q[j, m, ai] = total
    return q


def simulate(episodes: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    moves = np.empty((episodes, STEPS + 1), dtype=np.int64)
    moves[:, 0] = rng.integers(0, 3, episodes)
    for t in range(STEPS):
        u = rng.random(episodes)
        moves[:, t + 1] = (u[:, None] > np.cumsum(P[moves[:, t]], axis=1)).sum(axis=1)
    feats = np.stack(
        [MOVES[moves[:, :-1]], np.broadcast_to(np.arange(STEPS), (episodes, STEPS))], axis=-1
    )
    ret = MOVES[moves[:, 1:]] * UNIT
    cost = np.full((episodes, STEPS + 1), COST)
    return feats.astype(np.float32), ret, cost


def test_fqi_reaches_the_dynamic_programming_answer():
    q_star = dynamic_programming()
    feats, ret, cost = simulate(60_000)
    res = fit_fqi(feats, ret, cost, FQIConfig(gamma=GAMMA, iterations=STEPS, xgb=EXACT))
    grid = np.stack(np.meshgrid(MOVES, np.arange(STEPS), indexing="ij"), axis=-1).astype(np.float32)
    q_hat = res.models[-1].q_tilde(grid).transpose(1, 0, 2)  # [j, move, a]
    np.testing.assert_allclose(q_hat, q_star, atol=0.03)  # bp; sampling error ~0.01
    switch_cost = np.full(q_star.shape[:2], COST / UNIT)
    # same greedy action wherever the exact answer has no (near-)tie
    switch = np.abs(ACTION_VALUES[None, :] - ACTION_VALUES[:, None])
    full = q_star[..., None, :] - switch * COST / UNIT  # [j, move, pos, a]
    top2 = np.sort(full, axis=-1)[..., -2:]
    clear = top2[..., 1] - top2[..., 0] > 0.06
    assert clear.mean() > 0.7
    g_hat, g_star = greedy_from_q(q_hat, switch_cost), greedy_from_q(q_star, switch_cost)
    assert np.array_equal(g_hat[clear], g_star[clear])
    # the optimal policy is not trivial: it fades the last move
    pol = greedy_from_q(q_star, switch_cost)
    assert pol[0, 0, 1] == 1 and pol[0, 2, 1] == -1


def _plain_nine_pair_fqi(feats, ret, cost, iterations):
    """Textbook FQI on (state, position, action): nine rows per minute, one model."""
    d, n, f = feats.shape
    a = ACTION_VALUES
    pos, act = np.meshgrid(a, a, indexing="ij")
    pairs = np.stack([pos.ravel(), act.ravel()], axis=1)  # 9 x 2
    x = np.concatenate(
        [np.repeat(feats.reshape(-1, f), 9, axis=0), np.tile(pairs, (d * n, 1))], axis=1
    ).astype(np.float32)
    booster = None
    r = (
        a[None, None, None, :] * ret[..., None, None]
        - np.abs(a[None, None, None, :] - a[None, None, :, None]) * cost[:, :-1, None, None]
    ) * 1e4
    for _ in range(iterations):
        y = r.copy()
        if booster is None:
            q = np.zeros((d, n, 3, 3))
        else:
            q = booster.inplace_predict(x).reshape(d, n, 3, 3)  # [pos, a]
        # next state's position is this action: max over a' of Q(s', pos=a, a')
        y[:, :-1] += 0.9 * q[:, 1:].max(axis=-1)[:, :, None, :]
        y[:, -1] -= np.abs(a)[None, None, :] * cost[:, -1, None, None] * 1e4
        dm = xgb.DMatrix(x, label=y.reshape(-1))
        booster = xgb.train(EXACT.booster_params(0), dm, num_boost_round=EXACT.n_estimators)
    return booster.inplace_predict(x).reshape(d, n, 3, 3)


def test_decomposition_matches_plain_fqi_on_real_data(eurusd_store):
    from fxdelay.market import MarketConfig, build_market

    # a 1-pip spread: the position term (~0.45 bp) dwarfs the learners' float32 noise
    cfg = MarketConfig(session_start="07:00", session_end="07:20", spread=1e-4, state="lags")
    m = build_market(cfg, 2019, data_dir=eurusd_store)
    f = m.agent_features()
    # a discrete state so that both learners are exact: signs of the last two moves, minute
    feats = np.stack(
        [
            np.sign(f[..., 59]),
            np.sign(f[..., 58]),
            np.broadcast_to(np.arange(m.steps), f.shape[:2]),
        ],
        axis=-1,
    )
    ret, cost = m.returns_and_costs(0.0)
    cost = np.full_like(
        cost, cost.mean()
    )  # the nine-pair model sees the cost only through the cell
    res = fit_fqi(
        feats.astype(np.float32), ret, cost, FQIConfig(gamma=0.9, iterations=3, xgb=EXACT)
    )
    q_tilde = res.models[-1].q_tilde(feats.astype(np.float32))
    decomposed = (
        q_tilde[..., None, :]
        - np.abs(ACTION_VALUES[None, :] - ACTION_VALUES[:, None]) * cost[:, :-1, None, None] * 1e4
    )
    plain = _plain_nine_pair_fqi(feats, ret, cost, 3)
    np.testing.assert_allclose(decomposed, plain, atol=0.02)
    top2 = np.sort(plain, axis=-1)[..., -2:]
    clear = top2[..., 1] - top2[..., 0] > 0.04
    assert clear.mean() > 0.9
    assert np.array_equal(decomposed.argmax(-1)[clear], plain.argmax(-1)[clear])
    assert len(np.unique(decomposed.argmax(-1))) == 3  # all three actions occur


def test_same_seed_and_threads_give_identical_models():
    feats, ret, cost = simulate(3000, seed=1)
    feats = feats + np.random.default_rng(0).normal(0, 1, feats.shape).astype(np.float32)
    cfg = FQIConfig(iterations=2, xgb=XGBParams(n_estimators=10, min_child_weight=5, nthread=2))
    a = fit_fqi(feats, ret, cost, cfg, seed=3)
    b = fit_fqi(feats, ret, cost, cfg, seed=3)
    c = fit_fqi(feats, ret, cost, cfg, seed=4)
    for ma, mb in zip(a.models, b.models, strict=True):
        for ba, bb in zip(ma.boosters, mb.boosters, strict=True):
            assert ba.save_raw() == bb.save_raw()
    assert any(
        ba.save_raw() != bc.save_raw()
        for ba, bc in zip(a.models[-1].boosters, c.models[-1].boosters, strict=True)
    )
    cost_dec = cost[:, :-1] * 1e4
    assert np.array_equal(
        greedy_from_q(a.models[-1].q_tilde(feats), cost_dec),
        greedy_from_q(b.models[-1].q_tilde(feats), cost_dec),
    )


def test_bad_fqi_config():
    from fxdelay.common.errors import ConfigError

    with pytest.raises(ConfigError):
        FQIConfig(gamma=1.5)
    with pytest.raises(ConfigError):
        FQIConfig(iterations=0)


# -- mutation survivors (issue 14): settings reach XGBoost, scores, resuming, errors ---------

SMALL = XGBParams(
    n_estimators=3,
    max_depth=3,
    learning_rate=0.3,
    min_child_weight=1.0,
    subsample=0.7,
    colsample_bytree=0.6,
    nthread=1,
    max_bin=16,
)


def _train_param(booster: xgb.Booster) -> tuple[dict, dict, str]:
    import json

    learner = json.loads(booster.save_config())["learner"]
    gb = learner["gradient_booster"]
    return gb["tree_train_param"], learner["generic_param"], gb["gbtree_train_param"]["tree_method"]


def test_fit_fqi_hands_its_settings_to_xgboost():
    """What XGBoost records it trained with: the XGBParams, and seed 0 by default."""
    feats, ret, cost = simulate(300, seed=2)
    res = fit_fqi(feats, ret, cost, FQIConfig(iterations=1, xgb=SMALL))
    for b in res.models[0].boosters:
        tree, generic, method = _train_param(b)
        assert float(tree["subsample"]) == pytest.approx(0.7)
        assert float(tree["colsample_bytree"]) == pytest.approx(0.6)
        assert float(tree["eta"]) == pytest.approx(0.3)
        assert int(tree["max_depth"]) == 3 and int(tree["max_bin"]) == 16
        assert int(generic["nthread"]) == 1 and int(generic["seed"]) == 0
        assert method == "hist"
        assert b.num_boosted_rounds() == 3


def test_fit_fqi_reports_each_score_and_resumes_identically():
    feats, ret, cost = simulate(400, seed=3)
    cfg = FQIConfig(iterations=3, xgb=SMALL)
    calls = []

    def score(k, model):
        return 10.0 * k + 0.5

    full = fit_fqi(
        feats, ret, cost, cfg, seed=1, score=score, progress=lambda k, s: calls.append((k, s))
    )
    assert full.scores == [10.5, 20.5, 30.5]
    assert calls == [(1, 10.5), (2, 20.5), (3, 30.5)]
    assert full.best_iteration == 3
    assert all(
        np.isnan(s) for s in fit_fqi(feats, ret, cost, FQIConfig(iterations=1, xgb=SMALL)).scores
    )
    # the Q model applies the configured scale: greedy on Q~ minus the cost in basis points
    m = full.models[0]
    assert m.reward_scale == 1e4
    want = greedy_from_q(m.q_tilde(feats), cost[:, :-1] * 1e4)
    assert np.array_equal(m.greedy_table(feats, cost[:, :-1]), want)
    # resumed after iteration 1: the same scores, byte-identical boosters
    calls.clear()
    again = fit_fqi(
        feats,
        ret,
        cost,
        cfg,
        seed=1,
        score=score,
        progress=lambda k, s: calls.append((k, s)),
        start=FQIResult(full.models[:1], full.scores[:1]),
    )
    assert again.scores == full.scores and calls == [(2, 20.5), (3, 30.5)]
    for ma, mb in zip(full.models, again.models, strict=True):
        assert [b.save_raw() for b in ma.boosters] == [b.save_raw() for b in mb.boosters]


def test_greedy_from_q_by_hand():
    """Q~ = (1, 0, 2) bp, cost 0.6 bp per unit traded: from short, hold (1 > 0.8 > -0.6);
    from flat, long (1.4); from long, hold (2). Q~ = (0, 0, 1), cost 0.5: from short, -1 and
    +1 tie at 0: the one that trades least (hold). All equal, no cost: hold, flat, hold."""
    q = np.array([[1.0, 0.0, 2.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    got = greedy_from_q(q, np.array([0.6, 0.5, 0.0]))
    assert got.dtype == np.int8
    assert got.tolist() == [[-1, 1, 1], [-1, 1, 1], [-1, 0, 1]]


def test_fqi_errors_say_what_is_wrong():
    from fxdelay.common.errors import ConfigError
    from fxdelay.learning.fqi import QModel

    assert FQIConfig(gamma=1.0).gamma == 1.0 and FQIConfig(gamma=0.0).gamma == 0.0
    with pytest.raises(ConfigError, match=r"^gamma must lie in \[0, 1\], got 1.5$"):
        FQIConfig(gamma=1.5)
    with pytest.raises(ConfigError, match=r"^FQI needs at least one iteration$"):
        FQIConfig(iterations=0)
    with pytest.raises(ConfigError, match=r"^a Q model needs one booster per action \(3\)$"):
        QModel([], 1e4)
    feats, ret, cost = simulate(10)
    for r, c in ((ret, cost[:, :-1]), (ret[:, :-1], cost)):
        with pytest.raises(
            ConfigError, match=r"^features, returns and costs do not describe the same minutes$"
        ):
            fit_fqi(feats, r, c, FQIConfig(iterations=1, xgb=SMALL))

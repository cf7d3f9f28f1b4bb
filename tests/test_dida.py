"""DIDA for trading: the Bayes-optimal imitator as a known answer, the buffer, the betas."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.stats import norm

from fxdelay.backtest import rollout
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.learning.dida import (
    DIDA,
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
        imitator="xgboost",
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
    seen = [r.tables for r in run_dida(feats, labels, cfg, n_pending=1, seed=0, extra={"test": tf})]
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


def plain_path(table: np.ndarray) -> list[tuple[int, int, int]]:
    """The (day, minute, history) cells a one-pending-action table visits, by a plain loop:
    each day starts flat (history 1 = previous action 0), history = previous action + 1."""
    cells = []
    for d in range(table.shape[0]):
        h = 1
        for j in range(table.shape[1]):
            cells.append((d, j, h))
            h = int(table[d, j, h]) + 1
    return cells


def test_buffer_keeps_each_minute_and_history_once_with_visit_counts():
    feats, labels, _ = synthetic(20, 50, seed=2)
    cfg = DIDAConfig(iterations=4, imitator="extra-trees", params=SMALL_TREES)
    its = run_dida(feats, labels, cfg, n_pending=1, seed=0)
    kept = [it.table for it in its]
    states = [it.state.weights for it in its]
    assert [it.weight for it in its] == [1000, 2000, 3000, 4000]
    assert [it.beta for it in its] == [1.0, 0.0, 0.0, 0.0]
    # the oracle: iteration 1 visits the expert's path, iteration i > 1 the path of
    # iteration i - 1's imitator; the buffer counts every visit of every cell
    counts = np.zeros(labels.shape, dtype=np.int64)
    for i, it in enumerate(its):
        for cell in plain_path(labels if i == 0 else kept[i - 1]):
            counts[cell] += 1
        np.testing.assert_array_equal(states[i], counts)
        assert it.rows == int((counts > 0).sum())
    assert its[0].rows == 1000  # the expert's own trajectory: one row per minute
    # the imitators leave the expert's path, so the buffer grows every iteration
    assert all(a.rows < b.rows <= 3000 for a, b in zip(its, its[1:], strict=False))


def test_first_iteration_follows_the_expert():
    """Iteration 1 learns on the expert's own trajectory, once per minute; a fully grown
    imitator on discrete features and a noiseless rule of (features, previous action)
    then reproduces the rule wherever the buffer showed it that (features, history)."""
    rng = np.random.default_rng(3)
    x = rng.integers(0, 4, (10, 30, 2)).astype(np.float32)

    def rule(pos):  # long on x0 = 3, short on x0 = 0, else hold; flat when x1 = 2
        return np.where(
            x[..., 1] == 2, 0, np.where(x[..., 0] == 3, 1, np.where(x[..., 0] == 0, -1, pos))
        )

    labels = np.stack([rule(p) for p in (-1, 0, 1)], axis=-1).astype(np.int8)
    exact = ExtraTreesParams(
        n_estimators=3, min_samples_split=2, max_features=1.0, max_samples=None, threads=1
    )
    kept: list[np.ndarray] = []
    states = []
    its = run_dida(
        x,
        labels,
        DIDAConfig(iterations=1, imitator="extra-trees", params=exact),
        1,
    )
    kept = [it.table for it in its]
    states = [it.state.weights for it in its]
    path = plain_path(labels)
    want = np.zeros(labels.shape, dtype=np.int64)
    for cell in path:
        want[cell] = 1
    np.testing.assert_array_equal(states[0], want)  # exactly the expert's cells, once each
    assert its[0].rows == its[0].weight == 300
    table = kept[0]
    seen = {(tuple(x[d, j]), h) for d, j, h in path}
    checked = 0
    for d in range(10):
        for j in range(30):
            for h in range(3):
                if (tuple(x[d, j]), h) in seen:
                    assert table[d, j, h] == labels[d, j, h], (d, j, h)
                    checked += 1
                elif h not in {c[2] for c in path}:
                    assert table[d, j, h] == h - 1  # never visited: hold the position
    assert table[tuple(np.array(path).T)].tolist() == labels[tuple(np.array(path).T)].tolist()
    assert checked > 300  # the rule is recovered beyond the visited cells


# -- a hand-worked DIDA run with a scripted imitator -------------------------------------


@dataclasses.dataclass(frozen=True)
class ScriptedParams:
    tables: tuple = ()  # the table each iteration's imitator returns, (D, N, 3) each


class ScriptedImitator:
    """An imitator whose iteration-i table is given in advance, and which records the
    buffer each fit receives: the data DIDA gathers can then be worked by hand."""

    name = "scripted"
    Params = ScriptedParams
    saves_all_iterations = False
    continues = False
    fits: list = []

    def __init__(self, params, seed, n_pending):
        self.params, self.seed, self.n_pending = params, seed, n_pending
        self.iteration = 0

    @staticmethod
    def describe(params):
        return "scripted"

    def fit(self, iteration, x, h, y, w):
        ScriptedImitator.fits.append((iteration, x.copy(), h.copy(), y.copy(), w.copy()))
        self.iteration = iteration

    def table(self, block):
        return np.asarray(self.params.tables[self.iteration - 1], dtype=np.int8)

    def snapshot(self):
        out = ScriptedImitator(self.params, self.seed, self.n_pending)
        out.iteration = self.iteration
        return out


# one day, five minutes; labels[j, h] with h = previous action + 1 (short, flat, long)
HAND_LABELS = np.array([[[-1, 1, 1], [-1, 1, 1], [0, 0, 1], [-1, -1, 0], [-1, 0, 0]]], np.int8)
ALWAYS_SHORT = np.full((1, 5, 3), -1, np.int8)
FLAT_BUT_LONG_AT_2 = np.zeros((1, 5, 3), np.int8)
FLAT_BUT_LONG_AT_2[0, 2, :] = 1


def test_dida_gathers_its_data_on_the_imitators_path(monkeypatch):
    """Worked by hand. The expert (HAND_LABELS) from flat: j0 h1 -> +1, j1 h2 -> +1,
    j2 h2 -> +1, j3 h2 -> 0, j4 h1 -> 0. Iteration 1's imitator is always short: from
    flat j0 h1, then h0 for j1..j4. Iteration 2's is flat but long at j2: j0 h1, j1 h1,
    j2 h1, j3 h2, j4 h1. The buffer (minute, history): visits
      it 1: (0,1) (1,2) (2,2) (3,2) (4,1)                         5 rows,  5 visits
      it 2: + (0,1) (1,0) (2,0) (3,0) (4,0)                       9 rows, 10 visits
      it 3: + (0,1) (1,1) (2,1) (3,2) (4,1)                      11 rows, 15 visits
    each row labelled with the expert's action in that cell."""
    from fxdelay.learning import imitators

    monkeypatch.setitem(imitators.IMITATORS, "scripted", ScriptedImitator)
    monkeypatch.setattr(ScriptedImitator, "fits", [])
    feats = (10.0 * np.arange(5) + 1.0).reshape(1, 5, 1).astype(np.float32)  # x = 10 j + 1
    params = ScriptedParams((ALWAYS_SHORT, FLAT_BUT_LONG_AT_2, ALWAYS_SHORT))
    cfg = DIDAConfig(iterations=3, imitator="scripted", params=params)
    its = run_dida(feats, HAND_LABELS, cfg, n_pending=1, seed=0)
    assert [(it.rows, it.weight) for it in its] == [(5, 5), (9, 10), (11, 15)]
    hand = {
        1: {(0, 1): 1, (1, 2): 1, (2, 2): 1, (3, 2): 1, (4, 1): 1},
        2: {(0, 1): 2, (1, 2): 1, (2, 2): 1, (3, 2): 1, (4, 1): 1}
        | {(1, 0): 1, (2, 0): 1, (3, 0): 1, (4, 0): 1},
        3: {(0, 1): 3, (1, 2): 1, (2, 2): 1, (3, 2): 2, (4, 1): 2}
        | {(1, 0): 1, (2, 0): 1, (3, 0): 1, (4, 0): 1, (1, 1): 1, (2, 1): 1},
    }
    assert [f[0] for f in ScriptedImitator.fits] == [1, 2, 3]
    for i, x, h, y, w in ScriptedImitator.fits:
        minute = ((x[:, 0] - 1.0) / 10.0).round().astype(int)
        got = {(int(j), int(k)): int(v) for j, k, v in zip(minute, h, w, strict=True)}
        assert got == hand[i], i
        # every row carries the expert's label of its own cell
        assert [int(v) for v in y] == [
            int(HAND_LABELS[0, j, k]) for j, k in zip(minute, h, strict=True)
        ]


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
        kept = [it.model for it in DIDA(feats, labels, cfg, 1)]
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
    cfg = DIDAConfig(iterations=3, imitator="xgboost", params=BoostedParams(rounds=5, threads=1))
    got, models = [], []
    for it in DIDA(feats, labels, cfg, 1, extra={"same": feats}):
        got.append(it.tables["same"])
        models.append(it.model)
    its = run_dida(feats, labels, cfg, 1, extra={"same": feats})
    assert [m.rounds for m in models] == [5, 10, 15] and len(its) == 3
    assert its[-1].model is None  # dropped after the callback
    final = models[-1]
    for k, want in zip((1, 2, 3), got, strict=True):
        assert np.array_equal(predict_table(final.at_iteration(k), feats, 1), want)
    # one block asked for a shorter prefix after a longer one starts again, correctly
    block = FeatureBlock(feats, 1)
    final.table(block)
    assert np.array_equal(final.at_iteration(1).table(block), got[0])


# -- mutation survivors (issue 14): histories, the mixture, agreement, resuming, config -------


def plain_mixture_path(expert_t, imitator_t, use_expert, n_pending):
    """(day, minute, history) cells visited when each step follows the expert where
    ``use_expert[d, j]`` else the imitator. The history of the last actions
    (a_{j-1}, ..., a_{j-n}) is the base-3 number of (a + 1), a_{j-1} most significant."""
    cells = []
    for d in range(expert_t.shape[0]):
        last = [0] * n_pending  # a session starts flat
        for j in range(expert_t.shape[1]):
            h = sum((a + 1) * 3 ** (n_pending - 1 - i) for i, a in enumerate(last))
            cells.append((d, j, h))
            table = expert_t if use_expert[d, j] else imitator_t
            last = [int(table[d, j, h]), *last[:-1]]
    return cells


def _counts(cells, shape):
    out = np.zeros(shape, dtype=np.int64)
    for c in cells:
        out[c] += 1
    return out


def test_histories_for_three_pending_actions():
    t3 = np.array([-1, 0, 1], np.int8)[None, None, :]
    t27 = expand_to_histories(t3, 3)
    assert t27.shape == (1, 1, 27)
    assert t27[0, 0].tolist() == [-1] * 9 + [0] * 9 + [1] * 9  # the newest action: h // 9


def test_imitation_agreement_by_hand():
    """The expert from flat: j0 h1 -> +1, j1 h2 -> +1, j2 h2 -> 0; the table agrees at j1
    and j2 of that path (2/3). The table's own path: j0 h1 -> -1, j1 h0 -> -1, j2 h0 -> -1;
    the expert agrees only at j2 (1/3)."""
    from fxdelay.learning.dida import imitation_agreement

    labels = np.array([[[-1, 1, 1], [0, 1, 1], [-1, -1, 0]]], np.int8)
    table = np.array([[[-1, -1, 1], [-1, 0, 1], [-1, 0, 0]]], np.int8)
    got = imitation_agreement(table, labels, 1)
    assert got == {"agreement_expert_path": pytest.approx(2 / 3), "agreement_own_path": 1 / 3}


def test_sample_rollout_mixes_the_policies_step_by_step():
    from fxdelay.learning.dida import sample_rollout

    rng = np.random.default_rng(11)
    expert_t = rng.integers(-1, 2, (3, 8, 9)).astype(np.int8)
    imitator_t = rng.integers(-1, 2, (3, 8, 9)).astype(np.int8)
    use = np.random.default_rng(7).random((3, 8)) < 0.4  # one draw per (day, minute)
    acts, hist = sample_rollout(expert_t, imitator_t, 0.4, 2, np.random.default_rng(7))
    cells = plain_mixture_path(expert_t, imitator_t, use, 2)
    assert [(d, j, int(hist[d, j])) for d in range(3) for j in range(8)] == cells
    want = [int((expert_t if use[d, j] else imitator_t)[d, j, h]) for d, j, h in cells]
    assert acts.ravel().tolist() == want
    assert 0 < use.sum() < use.size  # both policies were followed somewhere


def test_sample_rollout_pure_policies_draw_nothing():
    """beta = 1 (or no imitator yet) is the expert's rollout, beta = 0 the imitator's;
    neither consumes the generator, whose state DIDA's checkpoints carry."""
    from fxdelay.learning.dida import sample_rollout

    rng = np.random.default_rng(12)
    expert_t = rng.integers(-1, 2, (2, 10, 3)).astype(np.int8)
    imitator_t = rng.integers(-1, 2, (2, 10, 3)).astype(np.int8)
    ones, zeros = np.ones((2, 10), bool), np.zeros((2, 10), bool)
    for imit, beta, use in (
        (imitator_t, 1.0, ones),
        (imitator_t, 1.5, ones),
        (None, 0.5, ones),
        (imitator_t, 0.0, zeros),
    ):
        g = np.random.default_rng(3)
        before = g.bit_generator.state
        _, hist = sample_rollout(expert_t, imit, beta, 1, g)
        cells = plain_mixture_path(expert_t, imitator_t, use, 1)
        assert [(d, j, int(hist[d, j])) for d in range(2) for j in range(10)] == cells, beta
        assert g.bit_generator.state == before, beta


def _copy_state(s):
    import copy

    from fxdelay.learning.dida import DIDAState

    return DIDAState(s.iteration, s.weights.copy(), copy.deepcopy(s.rng_state), s.imitator, s.model)


def test_dida_mixture_iteration_is_seeded_and_a_resumed_run_continues_it(monkeypatch):
    """Linear betas (1, 0.5, 0) with scripted imitator tables T1, T2, T3. By a plain loop:
    iteration 1 visits the expert's path, iteration 2 the path that follows the expert where
    default_rng(seed).random((D, N)) < 0.5 (the first draw of the run) else T1, iteration 3
    T2's path. A run resumed from iteration 1's state repeats iterations 2 and 3 exactly."""
    from fxdelay.learning import imitators
    from fxdelay.learning.dida import DIDAState

    monkeypatch.setitem(imitators.IMITATORS, "scripted", ScriptedImitator)
    monkeypatch.setattr(ScriptedImitator, "fits", [])
    rng = np.random.default_rng(13)
    d, n = 4, 30
    labels = rng.integers(-1, 2, (d, n, 3)).astype(np.int8)
    tables = tuple(rng.integers(-1, 2, (d, n, 3)).astype(np.int8) for _ in range(3))
    feats = rng.normal(size=(d, n, 2)).astype(np.float32)
    cfg = DIDAConfig(
        iterations=3, beta="linear", imitator="scripted", params=ScriptedParams(tables)
    )
    its = run_dida(feats, labels, cfg, 1, seed=5)
    states = [_copy_state(it.state) for it in its]
    use = np.random.default_rng(5).random((d, n)) < 0.5
    paths = [
        plain_mixture_path(labels, labels, np.ones((d, n), bool), 1),
        plain_mixture_path(labels, tables[0], use, 1),
        plain_mixture_path(labels, tables[1], np.zeros((d, n), bool), 1),
    ]
    total = np.zeros(labels.shape, np.int64)
    for i in range(3):
        total += _counts(paths[i], labels.shape)
        np.testing.assert_array_equal(states[i].weights, total)
        assert its[i].rows == int((total > 0).sum()) and its[i].weight == (i + 1) * d * n
        assert np.array_equal(states[i].imitator, tables[i])  # the table, not the model
        assert states[i].model is None  # refitted from scratch: nothing to continue
        assert states[i].iteration == i + 1
    full_fits = [(f[0], f[2].tolist(), f[4].tolist()) for f in ScriptedImitator.fits]
    ScriptedImitator.fits.clear()
    resumed = run_dida(feats, labels, cfg, 1, seed=5, resume=states[0])
    again = [it.state for it in resumed]
    assert [(it.iteration, it.rows, it.weight) for it in resumed] == [
        (it.iteration, it.rows, it.weight) for it in its[1:]
    ]
    assert [(f[0], f[2].tolist(), f[4].tolist()) for f in ScriptedImitator.fits] == full_fits[1:]
    np.testing.assert_array_equal(again[-1].weights, total)
    bad = DIDAState(1, np.zeros((d, n - 1, 3), np.int32), states[0].rng_state, tables[0])
    with pytest.raises(
        ConfigError, match=r"^the DIDA state to resume from describes other minutes$"
    ):
        run_dida(feats, labels, cfg, 1, seed=5, resume=bad)


def test_boosted_dida_resumes_from_its_model_to_identical_tables():
    feats, labels, _ = synthetic(20, 30, seed=7)
    cfg = DIDAConfig(
        iterations=3,
        imitator="xgboost",
        params=BoostedParams(rounds=3, max_depth=3, min_child_weight=5, threads=1),
    )
    its = run_dida(feats, labels, cfg, 1)
    kept = [it.table for it in its]
    states = [_copy_state(it.state) for it in its]
    assert [s.model.rounds for s in states] == [3, 6, 9]  # the booster to continue from
    again = [it.table for it in run_dida(feats, labels, cfg, 1, resume=states[0])]
    assert len(again) == 2
    for a, b in zip(kept[1:], again, strict=True):
        assert np.array_equal(a, b)


def test_dida_config_threads_and_messages():
    for name in ("xgboost", "extra-trees"):
        cfg = DIDAConfig(imitator=name)
        threaded = cfg.with_threads(3)
        assert threaded.params.threads == 3
        assert threaded.params == dataclasses.replace(cfg.params, threads=3)
        assert threaded.imitator == name and threaded.iterations == cfg.iterations
    with pytest.raises(ConfigError, match=r"^DIDA needs at least one iteration$"):
        DIDAConfig(iterations=0)

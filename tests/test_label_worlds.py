"""Label worlds: the state DIDA's expert labels, worked by hand on tiny grids, and the
honesty of DIDA's inputs and evaluation in the hindsight world ``line``.

On continuous bars (each bar opens where the previous one closed) the agent's state at
the bar close ``D_j`` and the expert's state at ``D_j + 10 s`` differ only by the price
motion inside bar ``j``'s first 10 s (and inside bar ``j - m``'s, for the change over
``m`` minutes). Each world says what that motion is:

- ``bars``: none (the price known inside a bar is its open, the previous close);
- ``line``: a sixth of the bar's move, ``(close - open) / 6``;
- ``bridge``: that plus the bridge's own excursion, ``sigma * z``, with ``sigma`` the
  bar's Parkinson deviation and ``z`` the seeded standard bridge at the 10-s knot.
"""

from __future__ import annotations

import numpy as np
import pytest
from market_helpers import bars_frame

from fxdelay.common.errors import ConfigError
from fxdelay.learning.dida import DIDAConfig, ExtraTreesParams
from fxdelay.learning.dida_run import DIDARunConfig, train_dida_run
from fxdelay.learning.expert import Expert, ExpertConfig
from fxdelay.learning.fqi import QModel
from fxdelay.market import MarketConfig, build_market
from fxdelay.market.label_worlds import check_trainable, parse_label_world
from fxdelay.market.prices import standard_bridges

PIP = 1e-4
RETURNS = (1, 2, 3)


def continuous_market(moves_pips, ranges_pips=None, delay_s=10.0):
    """Bars from 06:55 that move ``moves_pips`` open to close, each opening at the previous
    close; high/low widened by ``ranges_pips`` so the bridge has a variance."""
    moves = np.asarray(moves_pips, dtype=float) * PIP
    closes = 1.1 + np.cumsum(moves)
    opens = closes - moves
    bars = bars_frame(opens, closes)
    if ranges_pips is not None:
        r = np.asarray(ranges_pips, dtype=float) * PIP
        bars["high"] = np.maximum(opens, closes) + r
        bars["low"] = np.minimum(opens, closes) - r / 2
    cfg = MarketConfig(
        spread=1e-5,
        delay_s=delay_s,
        session_start="07:00",
        session_end="07:06",
        state="returns",
        returns_minutes=RETURNS,
    )
    return build_market(cfg, bars=bars), bars


MOVES = [1.0, -2.0, 3.0, 0.5, -1.5, 2.5, -3.0, 1.0, 2.0, -0.5, 1.5, -2.0, 0.0, 1.0, -1.0]
RANGES = [0.8, 1.2, 0.4, 2.0, 1.0, 0.6, 1.6, 0.3, 0.9, 1.1, 0.7, 1.3, 0.5, 0.2, 1.0]


@pytest.mark.parametrize("world", ["bars", "line", "bridge"])
def test_expert_state_differs_from_agent_state_by_exactly_the_worlds_motion(world):
    m, bars = continuous_market(MOVES, RANGES)
    agent = m.agent_features()
    label = m.label_features(10.0, world, seed=3)
    t = m.decision_idx[:, :-1]  # grid minute of the bar that starts at each decision
    first = int(m.grid.index_of(bars.index[:1])[0])
    o, c = bars["open"].to_numpy(), bars["close"].to_numpy()
    h, lo = bars["high"].to_numpy(), bars["low"].to_numpy()
    motion = np.zeros(len(m.grid))
    if world in ("line", "bridge"):
        motion[first : first + len(o)] = (c - o) / 6.0
    if world == "bridge":
        z = standard_bridges(len(m.grid), 3)[:, 2].astype(np.float64)
        sigma = (h - lo) / np.sqrt(4 * np.log(2))
        motion[first : first + len(o)] += sigma * z[first : first + len(o)]
    motion /= PIP
    for i, mins in enumerate(RETURNS):
        expected = agent[..., i] + motion[t] - motion[t - mins]
        np.testing.assert_allclose(label[..., i], expected, atol=2e-4)
    np.testing.assert_array_equal(label[..., -1], agent[..., -1])  # the hour is the hour
    if world == "bars":
        np.testing.assert_array_equal(label, agent)
    else:  # the motion is there, and it is not small against the moves
        assert np.abs(label - agent)[..., :-1].max() > 0.2


def test_bridge_world_draws_the_run_seed_unless_named():
    m, _ = continuous_market(MOVES, RANGES)
    a = m.label_features(10.0, "bridge", seed=1)
    b = m.label_features(10.0, "bridge", seed=2)
    assert not np.allclose(a, b)
    np.testing.assert_array_equal(m.label_features(10.0, "bridge:2", seed=1), b)
    # at a bar boundary no path has moved: every world is the bars' state
    m60, _ = continuous_market(MOVES, RANGES, delay_s=60.0)
    for world in ("line", "bridge"):
        np.testing.assert_array_equal(m60.label_features(60.0, world), m60.undelayed_features(60.0))


def test_label_world_refusals():
    with pytest.raises(ConfigError, match="unknown label world 'tick'"):
        parse_label_world("tick")
    with pytest.raises(ConfigError, match="takes no seed"):
        parse_label_world("line:2")
    with pytest.raises(ConfigError, match="not an integer"):
        parse_label_world("bridge:x")
    with pytest.raises(ConfigError, match="only on the tick days"):
        check_trainable("fine")
    m, _ = continuous_market(MOVES)
    with pytest.raises(ConfigError, match="needs the real ticks"):
        m.label_features(10.0, "fine")


class LastChange(QModel):
    """``Q~(s, a) = a * (last one-minute change)``: a trend follower on the first feature."""

    def __init__(self) -> None:
        self.reward_scale = 1e4
        self.boosters = []

    def q_tilde(self, features):
        return features[..., :1].astype(np.float64) * np.array([-1.0, 0.0, 1.0])


def random_walk_market(seed: int, days: int = 6, scramble_after: int | None = None):
    """Sessions 07:00-07:12 of a seeded random walk; with ``scramble_after`` (a bar index
    of the day, 06:55 = 0), every bar of the last day from it on is redrawn: the future
    changes, the past does not."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    frames = []
    for d in range(days):
        moves = rng.normal(0, 1.5, 20) * PIP
        if scramble_after is not None and d == days - 1:
            alt = np.random.default_rng(seed + 99).normal(0, 1.5, 20) * PIP
            moves[scramble_after:] = alt[scramble_after:]
        closes = 1.1 + np.cumsum(moves)
        frames.append(bars_frame(closes - moves, closes, start=f"2019-01-{2 + d:02d} 06:55"))
    cfg = MarketConfig(
        spread=1e-5,
        delay_s=10.0,
        session_start="07:00",
        session_end="07:12",
        state="returns",
        returns_minutes=(1, 2),
    )
    return build_market(cfg, bars=pd.concat(frames))


def test_line_world_leaks_into_labels_only(tmp_path, monkeypatch):
    """In the hindsight world the labels read each bar's close. DIDA's inputs must still
    be the bar-close states, and the trained policy's decisions and P&L before an
    instant must not change when every price after it changes."""
    from fxdelay.backtest import run_backtest
    from fxdelay.learning import imitators

    train = random_walk_market(4)
    expert = Expert(LastChange(), ExpertConfig(market=train.config), seed=0, iteration=1)
    fitted: list[np.ndarray] = []
    fit = imitators.ExtraTreesImitator.fit

    def record(self, iteration, x, h, y, w):
        fitted.append(np.array(x))
        return fit(self, iteration, x, h, y, w)

    monkeypatch.setattr(imitators.ExtraTreesImitator, "fit", record)
    cfg = DIDARunConfig(
        expert=ExpertConfig(market=train.config),
        dida=DIDAConfig(
            iterations=2,
            imitator="extra-trees",
            params=ExtraTreesParams(n_estimators=5, max_samples=None, threads=1),
        ),
        delay_s=10.0,
        seed=0,
        label_world="line",
    )
    run = train_dida_run(cfg, expert, train, train, [], tmp_path)
    agent = {tuple(r) for r in train.agent_features().reshape(-1, 3)}
    line = train.label_features(10.0, "line")
    leaked = {tuple(r) for r in line.reshape(-1, 3)} - agent
    assert leaked  # the line's states differ from the agent's (the labels see them)
    assert len(fitted) == 2
    for x in fitted:  # every row DIDA learned from is a bar-close state, none a line state
        rows = set(map(tuple, x))
        assert rows <= agent and not rows & leaked
    # the labels are the line world's: from flat, the rule on the line's last change
    # (a change below the half spread's cost keeps the position)
    big = np.abs(line[..., 0]) > 0.1
    labels = expert.label_table(train, 10.0, "line")[..., 1]
    np.testing.assert_array_equal(labels[big], np.sign(line[..., 0][big]).astype(np.int8))

    # evaluation: a test market whose last day is redrawn from bar 07:06 on
    cut = 11
    test, redrawn = (
        random_walk_market(7, scramble_after=None),
        random_walk_market(7, scramble_after=cut),
    )
    model = run.model()
    ta = model.table(imitators.FeatureBlock(test.agent_features(), 1))
    tb = model.table(imitators.FeatureBlock(redrawn.agent_features(), 1))
    known = cut - 5 + 1  # decisions 07:00..07:06 know closes up to bar 07:05 only
    np.testing.assert_array_equal(ta[:-1], tb[:-1])
    np.testing.assert_array_equal(ta[-1, :known], tb[-1, :known])
    ra = run_backtest(test, ta, delay_s=10.0)
    rb = run_backtest(redrawn, tb, delay_s=10.0)
    np.testing.assert_array_equal(ra.daily.to_numpy()[:-1], rb.daily.to_numpy()[:-1])
    # fills of steps 07:00..07:04 (at +10 s into bars 07:00..07:05) are all before the cut
    pa = ra.actions.reshape(test.n_days, test.steps)
    pb = rb.actions.reshape(test.n_days, test.steps)
    np.testing.assert_array_equal(pa[-1, :known], pb[-1, :known])
    ret_a, _ = test.returns_and_costs(10.0)
    ret_b, _ = redrawn.returns_and_costs(10.0)
    np.testing.assert_array_equal(ret_a[-1, : known - 2], ret_b[-1, : known - 2])
    assert not np.array_equal(ret_a[-1], ret_b[-1])  # the redrawn bars do move the fills


class MeanReversion(QModel):
    """``Q~(s, a) = a * (0.3 * 5-min change - 1-min change)`` in bp: a fixed rule of the
    shape the FQI expert learns (minute-scale mean reversion)."""

    def __init__(self) -> None:
        self.reward_scale = 1e4
        self.boosters = []

    def q_tilde(self, features):
        f = features.astype(np.float64)
        score = 0.3 * f[..., 3] - f[..., 0]  # ret_5m, ret_1m (returns state)
        return score[..., None] * np.array([-1.0, 0.0, 1.0]) * 0.1


def test_bars_world_labels_are_the_naive_actions_except_where_the_gap_flips_them(eurusd_store):
    """On real 2019 bars, the expert's label (its action on the state at D_j + 10 s in the
    bars world) equals its naive action (on the state at D_j) wherever the two states are
    equal, and differs only on the few decisions where the close-to-open gap moves a
    feature across the rule's threshold."""
    m = build_market(MarketConfig(), 2019, data_dir=eurusd_store)
    assert m.feature_names()[0] == "ret_1m" and m.feature_names()[3] == "ret_5m"
    expert = Expert(MeanReversion(), ExpertConfig(market=m.config), seed=0, iteration=1)
    naive = expert.table(m)
    labels = expert.label_table(m, 10.0, "bars")
    gap = np.abs(m.label_features(10.0, "bars") - m.agent_features())[..., :-1]
    same = np.all(gap == 0, axis=-1)
    assert same.any() and not same.all()
    np.testing.assert_array_equal(labels[same], naive[same])
    flips = labels != naive
    assert 0 < flips.mean() < 0.05  # a gap of ~0.1 pip against features of 0.9-6.6 pips
    # a flip needs the rule's score to cross one of its thresholds, a = +-1 against flat
    # at 0.1 * score = -+cost (in bp), between the agent's state and the labelled state
    score = lambda f: 0.3 * f[..., 3].astype(np.float64) - f[..., 0]  # noqa: E731
    s_agent, s_label = score(m.agent_features()), score(m.label_features(10.0, "bars"))
    lo, hi = np.minimum(s_agent, s_label), np.maximum(s_agent, s_label)
    cost = m.returns_and_costs(0.0)[1][:, :-1] * 1e4 / 0.1
    tol = 1e-3 * cost  # the label prices the trade at the fill, the naive action at the close
    crossed = ((lo <= cost + tol) & (hi >= cost - tol)) | (
        (lo <= -cost + tol) & (hi >= -cost - tol)
    )
    assert crossed[flips.any(axis=-1)].all()
    assert 0.05 < float(gap.mean()) < 0.2  # the measured ~0.106 pip per feature
    # the library's measurement (docs/results/learning_2019/gap.json) is this one
    from fxdelay.learning.construction import label_flips, state_gap

    assert label_flips(expert, m, 10.0)["label_differs_share"] == pytest.approx(flips.mean())
    g = state_gap(m, 10.0)
    assert g["mean_abs_gap"] == pytest.approx(float(gap.mean()))
    assert g["gap_per_feature"]["ret_1m"] == pytest.approx(float(gap[..., 0].mean()))


def test_cli_label_world_option_and_refusals(tmp_path, capsys):
    """``--label-world`` is documented in ``--help`` with every trainable world; an
    unknown or tick-only world is one sentence and exit status 2, before any work."""
    from fxdelay.cli.main import build_parser, main

    text = build_parser().parse_args(["backtest", "--year", "2019"])
    assert text.label_world == "bars" and text.no_delayed_fqi is False
    args = [
        "backtest",
        "--year",
        "2019",
        "--data-dir",
        str(tmp_path),
        "--reports-dir",
        str(tmp_path),
    ]
    for world, sentence in (
        ("tick", "unknown label world 'tick'"),
        ("fine", "only on the tick days"),
    ):
        assert main([*args, "--label-world", world]) == 2
        err = capsys.readouterr().err
        assert sentence in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())  # nothing half-written

"""DIDA's labels: the expert's action on the undelayed state at the fill instant.

The label of decision ``j`` is what the expert would do at ``D_j + delay`` (known in
hindsight), not what it does at the bar close ``D_j`` (that is the naive expert).
A ramp market with gaps at some opens makes the two states differ at every
decision; a hand-defined expert (a threshold rule on the last one-minute change)
makes its action on each state known by hand.
"""

from __future__ import annotations

import numpy as np
import pytest
from market_helpers import bars_frame

from fxdelay.backtest import rollout
from fxdelay.learning.dida import DIDAConfig, ExtraTreesParams
from fxdelay.learning.dida_run import DIDARunConfig, train_dida_run
from fxdelay.learning.expert import Expert, ExpertConfig
from fxdelay.learning.fqi import QModel
from fxdelay.market import MarketConfig, build_market

PIP = 1e-4
# Bars from 06:55 (index 0), in pips above 1.1. Every bar rises 6 pips from open to
# close (a ramp); bars 5 (07:00) and 7 (07:02) open 10 pips below the previous close,
# bar 8 (07:03) 6 pips below it, the others where it closed.
GAPS = [0, 0, 0, 0, 0, -10, 0, -10, -6, 0, 0, 0]
OPENS, CLOSES = [], []
for k, g in enumerate(GAPS):
    OPENS.append(10 + g if k == 0 else CLOSES[-1] + g)
    CLOSES.append(OPENS[-1] + 6)


def ramp_with_gaps():
    bars = bars_frame(1.1 + np.array(OPENS) * PIP, 1.1 + np.array(CLOSES) * PIP)
    cfg = MarketConfig(
        spread=1e-5,
        delay_s=10.0,
        session_start="07:00",
        session_end="07:04",
        window=3,
        state="lags",
    )
    return build_market(cfg, bars=bars)


class LastChangeRule(QModel):
    """A hand-defined expert: ``Q~(s, a) = a * (last one-minute change in pips)``, so it
    goes long after an up-move, short after a down-move and holds after none (the
    spread's cost, a few hundredths of a basis point, breaks the tie). It records the
    states it is asked about."""

    def __init__(self) -> None:
        self.reward_scale = 1e4
        self.boosters = []
        self.seen: list[np.ndarray] = []

    def q_tilde(self, features: np.ndarray) -> np.ndarray:
        self.seen.append(np.array(features))
        last = features[..., 2].astype(np.float64)
        return last[..., None] * np.array([-1.0, 0.0, 1.0])


def hand_expert(market):
    return Expert(LastChangeRule(), ExpertConfig(market=market.config), seed=0, iteration=1)


# Worked by hand from OPENS / CLOSES:
#   opens  10 16 22 28 34 30 36 32 32 38 ...   closes 16 22 28 34 40 36 42 38 38 44 ...
# At the fill instant 07:0j:10 an observer knows the opens up to bar 5 + j: the window
# of the last three changes of the opens. At the bar close 07:0j:00, the closes up to
# bar 4 + j.
UNDELAYED = [[6, 6, -4], [6, -4, 6], [-4, 6, -4], [6, -4, 0]]
BAR_CLOSE = [[6, 6, 6], [6, 6, -4], [6, -4, 6], [-4, 6, -4]]
# the rule on the last change: short, long, short, hold (from short, flat, long)
LABELS = [[-1, -1, -1], [1, 1, 1], [-1, -1, -1], [-1, 0, 1]]
NAIVE = [[1, 1, 1], [-1, -1, -1], [1, 1, 1], [-1, -1, -1]]


def test_hand_states_of_the_ramp():
    assert OPENS[:10] == [10, 16, 22, 28, 34, 30, 36, 32, 32, 38]
    assert CLOSES[:10] == [16, 22, 28, 34, 40, 36, 42, 38, 38, 44]
    for j, k in enumerate(range(5, 9)):  # decision j is at the start of bar k
        assert UNDELAYED[j] == [OPENS[i] - OPENS[i - 1] for i in (k - 2, k - 1, k)]
        assert BAR_CLOSE[j] == [CLOSES[i] - CLOSES[i - 1] for i in (k - 3, k - 2, k - 1)]


def test_labels_are_the_experts_action_on_the_state_at_the_fill_instant():
    m = ramp_with_gaps()
    expert = hand_expert(m)
    labels = expert.label_table(m)
    (states,) = expert.model.seen  # the one state table the labels were computed on
    np.testing.assert_allclose(states[0, :, :3], UNDELAYED, atol=1e-4)
    np.testing.assert_allclose(states[0, :, 3], 7 + np.arange(4) / 60, atol=1e-6)
    assert labels.tolist() == [LABELS]
    # and not the bar-close ones: the naive expert's table differs at every decision
    naive = expert.table(m)
    np.testing.assert_allclose(expert.model.seen[-1][0, :, :3], BAR_CLOSE, atol=1e-4)
    assert naive.tolist() == [NAIVE]
    assert (labels[0, :3] != naive[0, :3]).all()
    # no delay: the state at the fill instant is the bar close's, so are the labels
    assert expert.label_table(m, delay_s=0.0).tolist() == [NAIVE]


@pytest.mark.parametrize(
    "delay_s, path",
    [
        # 07:0j:10 knows the opens up to bar 5 + j: last changes -4, +6, -4, 0
        (10.0, [-1, 1, -1, -1]),
        # no delay: the bar-close state, last changes +6, -4, +6, -4 (the naive path)
        (0.0, [1, -1, 1, -1]),
        # 07:0j + 70 s knows the opens up to bar 6 + j: +6, -4, 0 (hold), +6; two pending
        (70.0, [1, -1, -1, 1]),
    ],
)
def test_a_dida_run_learns_the_labels_on_the_undelayed_state(tmp_path, delay_s, path):
    """One DIDA iteration with a fully grown imitator follows the expert's labels along
    the expert's own path, on the state at the run's own delay (the market was built at
    10 s: a run at another delay labels on its own fill instants). From flat at 10 s:
    short, long, short, hold short; the naive path would be long, short, long, short."""
    m = ramp_with_gaps()
    expert = hand_expert(m)
    exact = ExtraTreesParams(
        n_estimators=1, min_samples_split=2, max_features=1.0, max_samples=None, threads=1
    )
    cfg = DIDARunConfig(
        expert=ExpertConfig(market=m.config),
        dida=DIDAConfig(iterations=1, imitator="extra-trees", params=exact),
        delay_s=delay_s,
        seed=0,
    )
    run = train_dida_run(cfg, expert, m, m, [], tmp_path)
    n_pending = m.config.with_delay(delay_s).n_pending
    assert n_pending == (2 if delay_s > 60 else 1)
    table = run.tables("train")[0]
    acts, _ = rollout(table, n_pending)
    assert acts.tolist() == [path]
    assert run.scores[0]["buffer_rows"] == 4
    assert run.scores[0]["validation_agreement_expert_path"] == pytest.approx(1.0)


class LongPreference(QModel):
    """``Q~(s, .) = (0, 0, 0.2)``: going long is worth 0.2 (in units of 1e-4 of the
    invested amount), whatever the state, so only the cost of trading decides."""

    def __init__(self) -> None:
        self.reward_scale = 1e4
        self.boosters = []

    def q_tilde(self, features: np.ndarray) -> np.ndarray:
        return np.broadcast_to(np.array([0.0, 0.0, 0.2]), (*features.shape[:-1], 3))


def test_labels_at_another_delay_pay_that_delays_spread():
    """Flat bid 1.1, a spread of 1 pip on even bars (06:55 = bar 0) and none on odd ones;
    the market is built at 10 s. At 70 s decision j (bar 5 + j) fills in bar 6 + j: a
    cost of 0.5 pip / 1.1 = 0.45 (scaled) at j = 0, 2, where long is worth 0.2 - 0.45
    from flat and 0.2 - 0.9 from short (so each holds), and no cost at j = 1, 3 (long)."""
    k = np.arange(12)
    bars = bars_frame(np.full(12, 1.1), np.full(12, 1.1), spread=np.where(k % 2 == 0, 1e-4, 0.0))
    cfg = MarketConfig(
        spread="data",
        delay_s=10.0,
        session_start="07:00",
        session_end="07:04",
        window=3,
        state="lags",
    )
    m = build_market(cfg, bars=bars)
    expert = Expert(LongPreference(), ExpertConfig(market=m.config), seed=0, iteration=1)
    hold, long = [-1, 0, 1], [1, 1, 1]
    assert expert.label_table(m, delay_s=70.0).tolist() == [[hold, long, hold, long]]
    # at the market's own 10 s the costs fall on the other decisions
    assert expert.label_table(m).tolist() == [[long, hold, long, hold]]

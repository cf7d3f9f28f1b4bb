"""The undelayed expert (fxdelay/learning/expert.py) on a hand-made market, fast.

Every session is three one-minute decisions (07:00-07:03 UTC) on a path worked by
hand: the bid falls 1.5 pips, then rises 1.5 pips twice; the spread is 2 pips, so a
unit of position change costs 1 pip. With gamma = 1 and trees that fit each cell's
mean exactly, FQI's iterations differ:

- iteration 1 (myopic) shorts the first minute (+1.5 - 1 > 0), then flips long:
  per session 1.5 + 1.5 + 1.5 - 1 (enter) - 2 (flip) - 1 (close) = +0.5 pip;
- iterations 2 and 3 see that the short does not pay for the flip: flat, then long:
  1.5 + 1.5 - 1 - 1 = +1.0 pip. Iteration 2 is selected (the first of the best).

Iteration 3's Q~ still differs from iteration 2's (the first minute's flat value sees
one more step), so the iteration that is loaded is visible in the Q-values.

The oracles are plain: the mid prices written out from the bars, a textbook FQI over
the three cells with exact cell means, a greedy rule and a roll-out written as loops.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil

import numpy as np
import pandas as pd
import pytest
import xgboost as xgb
from market_helpers import bars_frame, exact_xgb

from fxdelay.common.errors import ModelError
from fxdelay.common.integrity import DamagedFileError
from fxdelay.learning.expert import (
    Expert,
    ExpertConfig,
    _config_from_json,
    expert_dir,
    expert_scores,
    load_expert,
    train_expert,
)
from fxdelay.learning.fqi import FQIConfig, QModel, XGBParams, fit_fqi
from fxdelay.market import MarketConfig, build_market

PIP = 1e-4
SPREAD = 2e-4  # 2 pips: a unit of position change costs half of it, 1 pip
# bid at each bar open from 06:55 (pips above the day's base): flat before the session,
# 07:00 -> 07:01 -1.5, 07:01 -> 07:02 +1.5, 07:02 -> 07:03 +1.5, then flat
BID_PIPS = [0, 0, 0, 0, 0, 0, -1.5, 0, 1.5, 1.5, 1.5, 1.5, 1.5]
SESSION = BID_PIPS[5:9]  # bid at the four decision boundaries 07:00 ... 07:03
TRAIN_DAYS = {"2019-01-02": 1.10, "2019-01-03": 1.12, "2019-01-04": 1.13}
VALID_DAYS = {"2018-01-02": 1.20, "2018-01-03": 1.21, "2018-01-04": 1.19}

MARKET = MarketConfig(
    spread=SPREAD,
    delay_s=10.0,  # ignored by the expert, which decides and fills at the bar close
    session_start="07:00",
    session_end="07:03",
    window=3,
    state="lags",
)
# exact cell means: deep enough trees, step 1, no regularisation or sampling
XGB = exact_xgb(n_estimators=2, max_depth=3)
CONFIG = ExpertConfig(
    market=MARKET,
    fqi=FQIConfig(gamma=1.0, iterations=3, xgb=XGB),
    train_years=(2019,),
    validation_year=2018,
)
SEED = 0
A = (-1, 0, 1)
# the hand-worked roll-out from flat of each iteration (see the module docstring)
HAND_ACTIONS = {1: [-1, 1, 1], 2: [0, 1, 1], 3: [0, 1, 1]}
HAND_PIPS = {1: 0.5, 2: 1.0, 3: 1.0}  # per session, with the prices taken as constant


def _bars(days: dict[str, float]) -> pd.DataFrame:
    frames = []
    for date, base in days.items():
        bid = base + np.array(BID_PIPS) * PIP
        frames.append(bars_frame(bid[:-1], bid[1:], start=f"{date} 06:55"))
    return pd.concat(frames)


def _mids(days: dict[str, float]) -> np.ndarray:
    """``(D, 4)`` mid at each decision boundary: bid + half the spread, from the bars."""
    return np.array([[base + p * PIP + SPREAD / 2 for p in SESSION] for base in days.values()])


def plain_fqi(days: dict[str, float], iterations: int) -> list[np.ndarray]:
    """Textbook FQI on the three cells (one per minute; every session has the same
    states): ``Q~_k[j, a]`` in basis points is the mean over sessions of
    ``a r_j + max_a' (Q~_{k-1}[j + 1, a'] - |a' - a| c_{j+1})``, the session's last
    step closing instead."""
    p = _mids(days)
    q_prev = np.zeros((3, 3))
    out = []
    for _ in range(iterations):
        q = np.zeros((3, 3))
        for j in range(3):
            for ai, a in enumerate(A):
                ys = []
                for d in range(len(p)):
                    y = a * (p[d, j + 1] - p[d, j]) / p[d, j] * 1e4
                    if j == 2:
                        y -= abs(a) * (SPREAD / 2) / p[d, 3] * 1e4
                    else:
                        c = (SPREAD / 2) / p[d, j + 1] * 1e4
                        y += max(q_prev[j + 1, bi] - abs(b - a) * c for bi, b in enumerate(A))
                    ys.append(y)
                q[j, ai] = np.mean(ys)
        out.append(q)
        q_prev = q
    return out


def plain_greedy(q: np.ndarray, p_day: np.ndarray, j: int, pos: int) -> int:
    c = (SPREAD / 2) / p_day[j] * 1e4
    values = [q[j, ai] - abs(a - pos) * c for ai, a in enumerate(A)]
    return A[int(np.argmax(values))]


def plain_day_return_pct(actions: list[int], p_day: np.ndarray) -> float:
    """One session's return in % of the invested amount: holding P&L minus half a spread
    per unit traded, the forced close at the end included."""
    total, prev = 0.0, 0
    for j, a in enumerate(actions):
        total += a * (p_day[j + 1] - p_day[j]) / p_day[j]
        total -= abs(a - prev) * (SPREAD / 2) / p_day[j]
        prev = a
    total -= abs(prev) * (SPREAD / 2) / p_day[3]
    return total * 100.0


def plain_trades(actions: list[int]) -> int:
    """Runs of a constant non-flat position."""
    n, prev = 0, 0
    for a in actions:
        if a != 0 and a != prev:
            n += 1
        prev = a
    return n


def _market(days):
    return build_market(MARKET, bars=_bars(days))


@pytest.fixture
def trained(tmp_path_factory):
    # function scope (0.2 s a test): mutmut runs a mutant of train_expert only with the
    # tests that called it, and a module fixture calls it inside the first test alone
    root = tmp_path_factory.mktemp("expert")
    messages: list[str] = []
    expert = train_expert(
        CONFIG, SEED, _market(TRAIN_DAYS), _market(VALID_DAYS), root, progress=messages.append
    )
    return root, expert, messages


def _key_by_hand() -> dict:
    d = json.loads(json.dumps(dataclasses.asdict(CONFIG)))
    del d["market"]["delay_s"], d["fqi"]["xgb"]["nthread"]
    del d["fill_delay_s"]  # 0 s (an undelayed expert): left out, so old folders keep their names
    return d


def _q_of_folder(folder, k: int) -> np.ndarray:
    """``Q~_k`` (3 minutes x 3 actions) from the saved boosters of iteration ``k``."""
    feats = _market(VALID_DAYS).agent_features()[0]  # (3, F): the same in every session
    out = []
    for ai in range(3):
        b = xgb.Booster()
        b.load_model(folder / f"iter{k:02d}_a{ai}.ubj")
        out.append(b.inplace_predict(feats))
    return np.stack(out, axis=1).astype(np.float64)


# -- the hand-made market and its oracle ---------------------------------------------


def test_the_plain_oracle_gives_the_hand_worked_policies():
    qs = plain_fqi(TRAIN_DAYS, 3)
    p = _mids(VALID_DAYS)
    for k, q in enumerate(qs, start=1):
        for d in range(len(p)):
            pos, acts = 0, []
            for j in range(3):
                pos = plain_greedy(q, p[d], j, pos)
                acts.append(pos)
            assert acts == HAND_ACTIONS[k]
            # with the prices near 1.2 a pip is ~0.83 bp: the hand numbers, to 1 %
            pips = plain_day_return_pct(acts, p[d]) / 100 * p[d, 0] / PIP
            assert pips == pytest.approx(HAND_PIPS[k], rel=0.01)
    assert not np.allclose(qs[1], qs[2])  # iteration 3 differs from 2 in its values


# -- train_expert: the folder, the scores, the selection ------------------------------


def test_train_expert_writes_the_documented_folder(trained):
    root, expert, _ = trained
    digest = hashlib.sha256(json.dumps(_key_by_hand(), sort_keys=True).encode()).hexdigest()
    folder = root / "models" / f"expert-{digest[:12]}" / f"seed{SEED}"
    assert expert_dir(root, CONFIG, SEED) == folder
    boosters = {f"iter{k:02d}_a{ai}.ubj" for k in (1, 2, 3) for ai in range(3)}
    assert {p.name for p in folder.iterdir()} == boosters | {"scores.json", "manifest.json"}
    # nothing left beside it: no checkpoint, no temporary folder
    assert [p.name for p in folder.parent.iterdir()] == [f"seed{SEED}"]
    man = json.loads((folder / "manifest.json").read_text())
    assert man["kind"] == "fqi-expert"
    assert man["seed"] == SEED
    assert man["selected_iteration"] == 2
    assert man["key"] == _key_by_hand()
    assert man["train_days"] == ["2019-01-02", "2019-01-04"]
    assert man["validation_days"] == ["2018-01-02", "2018-01-04"]
    assert set(man["files"]) == boosters | {"scores.json"}
    assert man["config"] == json.loads(json.dumps(dataclasses.asdict(CONFIG)))
    rows = json.loads((folder / "scores.json").read_text())
    assert man["train_seconds"] == rows[-1]["elapsed_s"]
    # each iteration's boosters hold that iteration's Q~ (exact cell means)
    for k, q in enumerate(plain_fqi(TRAIN_DAYS, 3), start=1):
        np.testing.assert_allclose(_q_of_folder(folder, k), q, atol=2e-4)


def test_scores_are_the_validation_backtest_of_each_iteration(trained):
    root, expert, messages = trained
    folder = expert_dir(root, CONFIG, SEED)
    rows = json.loads((folder / "scores.json").read_text())
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    p = _mids(VALID_DAYS)
    span = 3  # 2018-01-02 ... 2018-01-04
    for r in rows:
        k = r["iteration"]
        daily = np.array([plain_day_return_pct(HAND_ACTIONS[k], p[d]) for d in range(3)])
        assert r["validation_return_pct"] == pytest.approx(daily.sum(), rel=1e-9, abs=1e-12)
        assert r["validation_trades_per_day"] == plain_trades(HAND_ACTIONS[k])
        sharpe = daily.mean() / daily.std(ddof=1) * np.sqrt(3 * 365.25 / span)
        assert r["validation_sharpe"] == pytest.approx(sharpe, rel=1e-6)
    elapsed = [r["elapsed_s"] for r in rows]
    assert elapsed == sorted(elapsed) and elapsed[0] >= 0
    scores = [r["validation_return_pct"] for r in rows]
    assert scores[0] < scores[1] == pytest.approx(scores[2])
    # one progress line per iteration, in order, with its score
    lines = [m for m in messages if "FQI iteration" in m]
    assert len(lines) == 3
    for k, (line, r) in enumerate(zip(lines, rows, strict=True), start=1):
        assert line.startswith(f"expert seed {SEED}: FQI iteration {k}/3: validation ")
        assert f"{r['validation_return_pct']:+.2f} %" in line
    # expert_scores reads back what was written
    assert expert_scores(folder) == rows
    assert expert.scores == rows


def test_the_returned_expert_is_the_selected_iteration(trained):
    root, expert, _ = trained
    assert (expert.iteration, expert.seed, expert.config) == (2, SEED, CONFIG)
    q2 = plain_fqi(TRAIN_DAYS, 2)[1]
    feats = _market(VALID_DAYS).agent_features()[0]
    np.testing.assert_allclose(expert.model.q_tilde(feats), q2, atol=2e-4)
    table = expert.table(_market(VALID_DAYS))
    assert table.shape == (3, 3, 3)
    p = _mids(VALID_DAYS)
    want = [[[plain_greedy(q2, p[d], j, pos) for pos in A] for j in range(3)] for d in range(3)]
    assert table.tolist() == want
    # by hand: at 07:00 it keeps whatever it holds (from flat: flat); at 07:01 it goes
    # long from anywhere; at 07:02 only a long is kept (1.5 pips pay a close, 1 pip, but
    # not an entry and the close, 2 pips)
    assert want[0] == [[-1, 0, 1], [1, 1, 1], [0, 0, 1]]


def test_the_boosters_are_fit_fqi_with_the_experts_seed(tmp_path):
    """With row sampling the seed matters: the saved boosters are fit_fqi's under the
    seed asked for (the same bytes), not under another."""
    cfg = dataclasses.replace(
        CONFIG, fqi=dataclasses.replace(CONFIG.fqi, xgb=dataclasses.replace(XGB, subsample=0.5))
    )
    train, val = _market(TRAIN_DAYS), _market(VALID_DAYS)
    train_expert(cfg, 1, train, val, tmp_path)
    ret, cost = train.returns_and_costs(0.0)
    saved = expert_dir(tmp_path, cfg, 1)
    for seed, same in ((1, True), (0, False)):
        res = fit_fqi(train.agent_features(), ret, cost, cfg.fqi, seed=seed)
        raw = [bytes(b.save_raw("ubj")) for m in res.models for b in m.boosters]
        names = [f"iter{k:02d}_a{ai}.ubj" for k in (1, 2, 3) for ai in range(3)]
        on_disk = [(saved / n).read_bytes() for n in names]
        assert (raw == on_disk) is same


# -- load_expert ------------------------------------------------------------------------


def test_load_expert_gives_back_the_trained_expert(trained):
    root, expert, _ = trained
    folder = expert_dir(root, CONFIG, SEED)
    val = _market(VALID_DAYS)
    loaded = load_expert(folder)
    assert (loaded.iteration, loaded.seed, loaded.config) == (2, SEED, CONFIG)
    assert np.array_equal(loaded.table(val), expert.table(val))
    assert loaded.scores == json.loads((folder / "scores.json").read_text())
    # a named iteration, each its own Q~
    feats = val.agent_features()[0]
    for k, q in enumerate(plain_fqi(TRAIN_DAYS, 3), start=1):
        e = load_expert(folder, iteration=k)
        assert e.iteration == k
        np.testing.assert_allclose(e.model.q_tilde(feats), q, atol=2e-4)
        assert e.table(val)[:, 0, 1].tolist() == [HAND_ACTIONS[k][0]] * 3
    # the same configuration under another delay or thread count is accepted
    same = dataclasses.replace(
        CONFIG,
        market=dataclasses.replace(MARKET, delay_s=0.5),
        fqi=dataclasses.replace(CONFIG.fqi, xgb=dataclasses.replace(XGB, nthread=2)),
    )
    assert load_expert(folder, expect=same).iteration == 2


def test_load_expert_refuses_a_wrong_config_or_iteration(trained, tmp_path):
    root, _, _ = trained
    folder = expert_dir(root, CONFIG, SEED)
    other = dataclasses.replace(CONFIG, validation_year=2017)
    with pytest.raises(ModelError) as err:
        load_expert(folder, expect=other)
    assert str(err.value) == f"the expert in {folder} was trained with a different configuration"
    for k in (4, -1):
        with pytest.raises(ModelError) as err:
            load_expert(folder, iteration=k)
        assert str(err.value) == f"the expert in {folder} has FQI iterations 1-3, not {k}"
    missing = tmp_path / "nothing"
    with pytest.raises(ModelError) as err:
        load_expert(missing)
    assert str(err.value) == f"no trained expert in {missing} (run `fxdelay expert train`)"
    man = json.loads((folder / "manifest.json").read_text())
    del man["config"]["fqi"]
    with pytest.raises(DamagedFileError) as err:
        load_expert(folder, manifest=man)
    assert str(err.value) == (
        f"{folder / 'manifest.json'} is damaged (its configuration is malformed)"
    )


def test_a_damaged_or_missing_file_is_one_sentence(trained, tmp_path):
    root, _, _ = trained
    folder = tmp_path / "copy"
    shutil.copytree(expert_dir(root, CONFIG, SEED), folder)
    booster = folder / "iter02_a1.ubj"
    body = bytearray(booster.read_bytes())
    body[len(body) // 2] ^= 0xFF
    booster.write_bytes(bytes(body))
    with pytest.raises(DamagedFileError) as err:
        load_expert(folder)
    assert str(err.value) == f"{booster} is damaged (its SHA-256 differs from the one written)"
    with pytest.raises(DamagedFileError):
        expert_scores(folder)
    shutil.rmtree(folder)
    shutil.copytree(expert_dir(root, CONFIG, SEED), folder)
    (folder / "scores.json").unlink()
    with pytest.raises(DamagedFileError) as err:
        load_expert(folder)
    assert str(err.value) == f"{folder / 'scores.json'} is damaged (missing)"
    with pytest.raises(DamagedFileError) as err:
        expert_scores(folder)
    assert str(err.value) == f"{folder / 'scores.json'} is damaged (missing)"
    # a booster XGBoost cannot read, passed a manifest that vouches for it
    shutil.rmtree(folder)
    shutil.copytree(expert_dir(root, CONFIG, SEED), folder)
    man = json.loads((folder / "manifest.json").read_text())
    (folder / "iter02_a0.ubj").write_bytes(b"not a model")
    with pytest.raises(DamagedFileError) as err:
        load_expert(folder, manifest=man)
    assert str(err.value) == f"{folder / 'iter02_a0.ubj'} is damaged (XGBoost cannot read it)"


# -- the checkpoint: a run stopped after an iteration resumes to the same boosters ---------


class Stop(Exception):
    """Stands for a kill: raised from the progress callback right after a checkpoint."""


def _stop_after(k: int, messages: list[str]):
    def say(msg: str) -> None:
        messages.append(msg)
        if f"FQI iteration {k}/3" in msg:
            raise Stop

    return say


def _same_folder(a, b):
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    for n in names:
        if n.endswith(".ubj"):
            assert (a / n).read_bytes() == (b / n).read_bytes(), n
    drop = lambda rows: [{k: v for k, v in r.items() if k != "elapsed_s"} for r in rows]  # noqa: E731
    assert drop(json.loads((a / "scores.json").read_text())) == drop(
        json.loads((b / "scores.json").read_text())
    )


def _stopped_run(root):
    first: list[str] = []
    with pytest.raises(Stop):
        train_expert(
            CONFIG, SEED, _market(TRAIN_DAYS), _market(VALID_DAYS), root, _stop_after(2, first)
        )
    final = expert_dir(root, CONFIG, SEED)
    ckpt = final.parent / f".{final.name}.resume"
    return final, ckpt


def test_a_stopped_run_resumes_after_its_last_iteration(trained, tmp_path):
    root, _, _ = trained
    final, ckpt = _stopped_run(tmp_path)
    assert not final.exists()
    prog = json.loads((ckpt / "progress.json").read_text())
    assert [r["iteration"] for r in prog["history"]] == [1, 2]
    assert prog["seed"] == SEED and prog["key"] == _key_by_hand()
    six = {f"iter{k:02d}_a{ai}.ubj" for k in (1, 2) for ai in range(3)}
    assert set(prog["files"]) == six
    assert {p.name for p in ckpt.iterdir()} == six | {"progress.json"}
    messages: list[str] = []
    resumed = train_expert(
        CONFIG, SEED, _market(TRAIN_DAYS), _market(VALID_DAYS), tmp_path, messages.append
    )
    assert messages[0] == f"expert seed {SEED}: resuming FQI after iteration 2 from {ckpt}"
    assert [m.split(":")[1].strip() for m in messages[1:]] == ["FQI iteration 3/3"]
    assert resumed.iteration == 2
    assert not ckpt.exists()
    _same_folder(final, expert_dir(root, CONFIG, SEED))
    rows = json.loads((final / "scores.json").read_text())
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    assert rows[:2] == prog["history"]  # the finished iterations' rows are kept as they were


def test_a_damaged_or_foreign_checkpoint_starts_over(trained, tmp_path):
    root, _, _ = trained
    final, ckpt = _stopped_run(tmp_path)
    booster = ckpt / "iter02_a0.ubj"
    body = bytearray(booster.read_bytes())
    body[len(body) // 2] ^= 0xFF
    booster.write_bytes(bytes(body))
    messages: list[str] = []
    train_expert(CONFIG, SEED, _market(TRAIN_DAYS), _market(VALID_DAYS), tmp_path, messages.append)
    assert messages[0] == (
        f"{booster} is damaged (its SHA-256 differs from the one written): "
        "not resuming from it, FQI starts over"
    )
    assert sum("FQI iteration" in m for m in messages) == 3
    _same_folder(final, expert_dir(root, CONFIG, SEED))
    # a progress file with a malformed row
    shutil.rmtree(final)
    final, ckpt = _stopped_run(tmp_path)
    prog = json.loads((ckpt / "progress.json").read_text())
    del prog["history"][1]["iteration"]
    (ckpt / "progress.json").write_text(json.dumps(prog))
    messages = []
    train_expert(CONFIG, SEED, _market(TRAIN_DAYS), _market(VALID_DAYS), tmp_path, messages.append)
    assert messages[0] == (
        f"{ckpt / 'progress.json'} is malformed: not resuming from it, FQI starts over"
    )
    assert sum("FQI iteration" in m for m in messages) == 3
    # a checkpoint written for another seed is not resumed (silently)
    shutil.rmtree(final)
    final, ckpt = _stopped_run(tmp_path)
    prog = json.loads((ckpt / "progress.json").read_text())
    prog["seed"] = SEED + 1
    (ckpt / "progress.json").write_text(json.dumps(prog))
    messages = []
    train_expert(CONFIG, SEED, _market(TRAIN_DAYS), _market(VALID_DAYS), tmp_path, messages.append)
    assert [m.split(":")[1].strip() for m in messages] == [
        f"FQI iteration {k}/3" for k in (1, 2, 3)
    ]
    _same_folder(final, expert_dir(root, CONFIG, SEED))


# -- the small pieces --------------------------------------------------------------------


def test_config_from_json_round_trips():
    cfg = ExpertConfig(
        market=dataclasses.replace(MARKET, spread="data", state="returns", window=7),
        fqi=FQIConfig(gamma=0.5, iterations=6, reward_scale=100.0, xgb=XGB),
        train_years=(2016, 2017, 2019),
        validation_year=2018,
    )
    back = _config_from_json(json.loads(json.dumps(dataclasses.asdict(cfg))))
    assert back == cfg
    assert isinstance(back.train_years, tuple)
    assert isinstance(back.fqi.xgb, XGBParams) and isinstance(back.market, MarketConfig)


class HandQ(QModel):
    """``Q~(s, a) = (s0 * a + s1)`` per action, by hand; reward scale 100."""

    def __init__(self) -> None:
        self.reward_scale = 100.0
        self.boosters = []

    def q_tilde(self, features: np.ndarray) -> np.ndarray:
        f = features.astype(np.float64)
        return f[..., :1] * np.array([-1.0, 0.0, 1.0]) + f[..., 1:2]


def test_q_values_subtract_the_cost_of_switching():
    e = Expert(HandQ(), CONFIG, seed=0, iteration=1)
    feats = np.array([[2.0, 0.5], [-1.0, 3.0]])
    cost = np.array([0.01, 0.02])  # x 100 = 1 and 2 per unit traded
    # row 0: Q~ = (-1.5, 0.5, 2.5); row 1: Q~ = (4, 3, 2)
    hand = {
        0: [[-2.5, 0.5, 1.5], [2.0, 3.0, 0.0]],
        1: [[-3.5, -0.5, 2.5], [0.0, 1.0, 2.0]],
        -1: [[-1.5, -0.5, 0.5], [4.0, 1.0, -2.0]],
    }
    for pos, want in hand.items():
        np.testing.assert_allclose(e.q_values(feats, cost, pos), want, atol=1e-12)

"""Extra Trees forests stored as arrays (no pickle) predict bit for bit what the fitted
forests do, on real EUR-USD features; a crafted tree is refused, not followed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fxdelay.common.integrity import DamagedFileError
from fxdelay.learning.forest_store import load_forests, save_forests
from fxdelay.learning.imitators import ExtraTreesImitator, ExtraTreesParams, FeatureBlock
from fxdelay.market import MarketConfig
from fxdelay.market.market import build_market

CFG = MarketConfig(session_start="07:00", session_end="08:00", delay_s=10.0)


@pytest.fixture(scope="module")
def real(eurusd_store):
    train = build_market(CFG, (2016,), data_dir=eurusd_store)
    test = build_market(CFG, (2018,), data_dir=eurusd_store)
    return train, test


def _fit(train, params: ExtraTreesParams) -> ExtraTreesImitator:
    """A forest on real features, labelled by the sign of the next minute's move (a real
    target; which one does not matter for storage), rows spread over three histories."""
    x = train.agent_features()
    ret, _ = train.returns_and_costs(0.0)
    d, n, f = x.shape
    y = np.sign(ret[:, :n]).astype(np.int8).ravel()
    h = np.random.default_rng(0).integers(0, 3, d * n)
    im = ExtraTreesImitator(params, 3, 1)
    im.fit(2, x.reshape(-1, f), h, y, np.ones(d * n))
    return im


@pytest.mark.parametrize("per_history", [True, False])
def test_stored_forests_predict_bit_for_bit_on_real_data(real, tmp_path, per_history):
    train, test = real
    params = ExtraTreesParams(n_estimators=8, max_samples=2_000, per_history=per_history)
    im = _fit(train, ExtraTreesParams(**{**params.__dict__, "threads": 1}))
    im.save(tmp_path)
    back = ExtraTreesImitator.load(tmp_path, im.params, 3, 1, 2)
    block = FeatureBlock(test.agent_features(), 1)
    for key, forest in im.forests.items():
        x = block.joint() if key is None else block.flat
        # one thread: the forest sums its trees' probabilities in a fixed order
        assert (back.forests[key].predict_proba(x) == forest.predict_proba(x)).all()
        assert (back.forests[key].predict(x) == forest.predict(x)).all()
        assert back.forests[key].get_params() == forest.get_params()
    assert (back.table(block) == im.table(block)).all()
    assert back.iteration == 2 and set(back.forests) == set(im.forests)


def test_a_tree_pointing_outside_itself_is_refused(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(300, 2)).astype(np.float32)
    im = ExtraTreesImitator(ExtraTreesParams(n_estimators=2, threads=1), 0, 1)
    im.fit(1, x, np.zeros(300, dtype=int), np.sign(x[:, 0]).astype(np.int8), np.ones(300))
    path = tmp_path / "forest.npz"
    desc = json.loads(json.dumps(save_forests(path, im.forests)))
    with np.load(path) as z:
        arrays = dict(z)
    for field, value in (("left_child", 10**6), ("feature", 7)):
        bad = {k: v.copy() for k, v in arrays.items()}
        split = np.flatnonzero(bad["f0_nodes"]["left_child"] != -1)[0]
        bad["f0_nodes"][field][split] = value
        np.savez(path, **bad)
        with pytest.raises(DamagedFileError, match="forest.npz is damaged .*outside its tree"):
            load_forests(path, desc, 1)
    with pytest.raises(DamagedFileError, match="not a forest"):
        load_forests(path, {"format": "joblib"}, 1)

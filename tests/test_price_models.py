"""Intra-bar price models: the registry, the calibrated fit on real ticks, the bridge."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame

from fxdelay.common.errors import ConfigError
from fxdelay.data import load_bars, load_ticks
from fxdelay.market import PRICE_MODELS, MarketConfig, Ticks, build_market
from fxdelay.market.grid import MinuteGrid
from fxdelay.market.prices import (
    BridgePriceModel,
    LinearPriceModel,
    calibrate,
    parse_price_model,
    session_minutes,
    tick_day_grid,
    tick_targets,
)

DAYS = ("2019-02-04", "2019-02-05")


@pytest.fixture(scope="module")
def tick_data(tick_store):
    return load_bars(data_dir=tick_store), Ticks.from_frame(load_ticks(data_dir=tick_store))


def test_registry_names_and_one_sentence_refusals():
    assert list(PRICE_MODELS) == ["linear", "fine", "calibrated", "bridge"]
    assert parse_price_model("bridge:7")[1] == 7
    for bad, match in [
        ("cubic", "unknown intra-bar price model 'cubic'"),
        ("bridge:x", "not an integer"),
        ("linear:2", "takes no seed"),
    ]:
        with pytest.raises(ConfigError, match=match):
            MarketConfig(price_model=bad)


def _rmse_at(grid, ticks, minutes, predict, frac=1 / 6) -> float:
    y, ok = tick_targets(grid, ticks, minutes, frac)
    m = minutes[ok]
    o, h, lo, c = grid.open[m], grid.high[m], grid.low[m], grid.close[m]
    return float(np.sqrt(np.mean((predict(m, o, h, lo, c) - y[ok]) ** 2)) / 1e-4)


def test_calibrated_beats_the_line_out_of_sample(tick_data):
    """Fit on one tick day, test on the other, both ways (07-17 UTC, +10 s)."""
    bars, ticks = tick_data
    grid = tick_day_grid(bars, ticks)
    for fit_day, test_day in (DAYS, DAYS[::-1]):
        model = calibrate(bars, ticks, 420, 1020, day=fit_day)
        assert model.fitted_on == (fit_day,)
        test = session_minutes(grid, ticks, 420, 1020, test_day)
        assert len(test) == 600
        line = _rmse_at(grid, ticks, test, lambda m, o, h, lo, c: o + (c - o) / 6)
        cal = _rmse_at(
            grid, ticks, test, lambda m, o, h, lo, c, model=model: model.predict(o, h, lo, c, 1 / 6)
        )
        assert 0.3 < line < 0.6  # the 0.45 pip
        assert cal < 0.9 * line, (fit_day, cal, line)
    # pinned at the bar's ends: the open at 0 s, the close at 60 s
    np.testing.assert_array_equal(model.coef[0], [0, 0])
    np.testing.assert_array_equal(model.coef[-1], [1, 0])


def test_fine_and_calibrated_from_the_store(tick_store, eurusd_store):
    cfg = MarketConfig(price_model="fine", session_start="07:00", session_end="17:00")
    m = build_market(cfg, 2019, data_dir=tick_store)
    ticks = load_ticks(data_dir=tick_store)
    d, j = 0, 150  # 2019-02-04 09:30, filled 09:30:10
    instant = pd.Timestamp("2019-02-04 09:30:10", tz="UTC")
    assert m.fill_bid()[d, j] == ticks["bid"][ticks.index <= instant].iloc[-1]
    cal = build_market(MarketConfig(price_model="calibrated"), 2019, data_dir=tick_store)
    assert cal.price_model.fitted_on == DAYS
    assert cal.price_model.describe()["minutes"] == 1200
    with pytest.raises(ConfigError, match="store holds none"):
        build_market(MarketConfig(price_model="calibrated"), 2019, data_dir=eurusd_store)
    bars2018 = bars_frame(np.full(20, 1.1), np.full(20, 1.1), start="2018-01-03 06:55")
    tiny = MarketConfig(price_model="fine", session_start="07:00", session_end="07:03", window=3)
    with pytest.raises(ConfigError, match="has none between 2017-12-29 and 2019-01-04"):
        build_market(tiny, bars=bars2018, data_dir=tick_store)  # the store's ticks are 2019's


def _walk_bars(n: int = 20_000, seed: int = 0):
    """A Gaussian random walk at 1-s steps cut into minute bars (about 1.1 pip/min)."""
    rng = np.random.default_rng(seed)
    p = 1.1 + np.cumsum(rng.normal(0, 0.14e-4, n * 60 + 1))
    paths = np.lib.stride_tricks.sliding_window_view(p, 61)[::60][:n]
    o, c = paths[:, 0], paths[:, 60]
    grid = MinuteGrid(0, o, paths.max(1), paths.min(1), c, None, np.ones(n, bool))
    return grid, paths


def _skill(x: np.ndarray, y: np.ndarray) -> float:
    """Out-of-sample R^2 of a boosted-tree learner predicting y from x."""
    from sklearn.ensemble import HistGradientBoostingRegressor
    from sklearn.metrics import r2_score

    half = len(x) // 2
    m = HistGradientBoostingRegressor(max_iter=60, random_state=0)
    m.fit(x[:half, None], y[:half])
    return float(r2_score(y[half:], m.predict(x[half:, None])))


def test_bridge_price_at_delta_does_not_predict_the_rest_of_its_bar():
    grid, paths = _walk_bars()
    o, c = grid.open, grid.close
    real = paths[:, 10]  # the walk's own price 10 s into each bar
    walk = _skill((real - o) / 1e-4, (c - real) / 1e-4)
    for seed in (0, 1):
        b = BridgePriceModel(seed=seed).bid_series(grid, 10.0, "fill")
        assert _skill((b - o) / 1e-4, (c - b) / 1e-4) < walk + 0.01
    line = LinearPriceModel().bid_series(grid, 10.0, "fill")
    assert _skill((line - o) / 1e-4, (c - line) / 1e-4) > 0.9  # the test can fail


def test_bridge_is_seeded_pinned_and_one_path_per_bar():
    grid, _ = _walk_bars(2000)
    a, b = BridgePriceModel(seed=4), BridgePriceModel(seed=4)
    at10 = a.bid_series(grid, 10.0, "fill")
    np.testing.assert_array_equal(at10, b.bid_series(grid, 10.0, "fill"))
    assert not np.array_equal(at10, BridgePriceModel(seed=5).bid_series(grid, 10.0, "fill"))
    np.testing.assert_allclose(a.bid_series(grid, 60.0 - 1e-12, "fill"), grid.close, atol=1e-9)
    np.testing.assert_array_equal(a.bid_series(grid, 0.0, "fill"), grid.open)
    np.testing.assert_array_equal(a.bid_series(grid, 10.0, "known"), grid.open)
    # the spread of outcomes the line hides: the bar's own variance at +10 s
    resid = (at10 - (grid.open + (grid.close - grid.open) / 6)) / 1e-4
    sigma = (grid.high - grid.low) / np.sqrt(4 * np.log(2)) / 1e-4
    assert np.std(resid) == pytest.approx(np.sqrt(np.mean(sigma**2) * 5 / 36), rel=0.05)
    # a later call at another offset continues the same paths
    a.bid_series(grid, 35.0, "fill")
    np.testing.assert_array_equal(a.bid_series(grid, 10.0, "fill"), at10)


def test_bridge_on_a_flat_market_is_flat():
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1))
    cfg = MarketConfig(
        price_model="bridge", session_start="07:00", session_end="07:03", window=3, spread=0.0
    )
    assert build_market(cfg, bars=bars).fill_bid()[0, 0] == pytest.approx(1.1)

"""Intra-bar price models: the registry, the calibrated fit on real ticks, the bridge."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame

from fxdelay.common.errors import ConfigError, DataError
from fxdelay.data import load_bars, load_ticks
from fxdelay.market import PRICE_MODELS, MarketConfig, Ticks, build_market
from fxdelay.market.grid import MinuteGrid
from fxdelay.market.prices import (
    KNOTS,
    BridgePriceModel,
    CalibratedPriceModel,
    FinePriceModel,
    LinearPriceModel,
    calibrate,
    make_price_model,
    parse_price_model,
    session_minutes,
    standard_bridges,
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
        model = calibrate(bars, ticks, 420, 1020, day=fit_day, pip=1e-4)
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


# ----------------------------------------------------------------- pinned by hand (issue 14)
# Each test below kills survivors of the mutation run (see /work/notes/s2/wt-d.md).


def test_ticks_accept_one_tick_duplicate_times_and_prices_below_one():
    one = Ticks(np.array([5], np.int64), np.array([1.1]))  # a single tick is data
    px, ok = one.at(np.array([4, 5, 6], np.int64))
    assert ok.tolist() == [False, True, True]  # none before the first tick; the first is used
    np.testing.assert_array_equal(px[1:], [1.1, 1.1])
    assert np.isnan(px[0])
    # two ticks in one nanosecond (a millisecond feed does that): the later one is the last
    dup = Ticks(np.array([0, 0, 10**9], np.int64), np.array([1.1, 1.2, 1.3]))
    assert dup.at(np.array([0], np.int64))[0].tolist() == [1.2]
    # EURGBP trades near 0.85: a positive price below one is a price
    assert Ticks(np.array([0], np.int64), np.array([0.85])).at(np.array([1], np.int64))[0] == 0.85


@pytest.mark.parametrize(
    "times, bids, message",
    [
        ([1, 0], [1.1, 1.1], "fine price data timestamps must be sorted ascending"),
        ([0, 1], [1.1, 0.0], "fine price data contain non-finite or non-positive prices"),
        ([0, 1], [1.1, np.nan], "fine price data contain non-finite or non-positive prices"),
        ([], [], "fine price data must be non-empty with one price per timestamp"),
    ],
)
def test_bad_ticks_are_one_clear_sentence(times, bids, message):
    with pytest.raises(DataError, match=f"^{message}$"):
        Ticks(np.array(times, np.int64), np.array(bids, np.float64))


def test_fine_model_never_reads_a_tick_after_the_fill_instant():
    grid = MinuteGrid(0, *(np.full(3, 1.0) for _ in range(4)), None, np.ones(3, bool))
    # a tick 5 ns after 00:00:10 is in the future of a fill at 00:00:10
    later = FinePriceModel(np.array([0, 10 * 10**9 + 5], np.int64), np.array([1.1, 1.2]))
    assert later.bid_series(grid, 10.0, "fill")[0] == 1.1
    at = FinePriceModel(np.array([0, 10 * 10**9], np.int64), np.array([1.1, 1.2]))
    assert at.bid_series(grid, 10.0, "fill")[0] == 1.2  # one exactly at the instant is known


def test_make_price_model_from_a_fine_model_and_its_refusals():
    fine = FinePriceModel(np.array([0, 10**9], np.int64), np.array([1.1, 1.2]))
    m = make_price_model("fine", fine)
    assert isinstance(m, FinePriceModel)
    assert m.times_ns.tolist() == [0, 10**9] and m.bids.tolist() == [1.1, 1.2]
    with pytest.raises(ConfigError, match="^price model 'fine' needs second or tick prices "):
        make_price_model("fine")
    with pytest.raises(
        ConfigError, match="^price model 'calibrated' is fitted on ticks, and the store holds none"
    ):
        make_price_model("calibrated")
    with pytest.raises(ConfigError, match=r"\(bridge:SEED for another bridge seed\)$"):
        parse_price_model("cubic")
    # "bridge" is "bridge:0"
    assert parse_price_model("bridge")[1] == 0
    assert make_price_model("bridge").seed == 0


def test_standard_bridges_are_float32_pinned_with_variance_f_one_minus_f():
    b = standard_bridges(20_000, seed=0)
    assert b.shape == (20_000, KNOTS + 1) and b.dtype == np.float32  # as documented
    assert not b[:, 0].any() and np.abs(b[:, -1]).max() < 1e-6  # zero at both ends
    f = np.arange(KNOTS + 1) / KNOTS
    np.testing.assert_allclose(b.var(axis=0)[1:-1], (f * (1 - f))[1:-1], rtol=0.05)


def _line_grid(n: int, seed: int = 0):
    """``n`` minutes of bars and one tick a second on each bar's straight line from its
    open to its close; highs and lows drawn independently (so both features vary)."""
    rng = np.random.default_rng(seed)
    o = 1.1 + rng.normal(0, 3e-4, n)
    c = o + rng.normal(0, 3e-4, n)
    h = np.maximum(o, c) + rng.uniform(0, 2e-4, n)
    lo = np.minimum(o, c) - rng.uniform(0, 2e-4, n)
    grid = MinuteGrid(0, o, h, lo, c, None, np.ones(n, bool))
    s = np.arange(60)
    times = (np.arange(n)[:, None] * 60 + s[None, :]) * 10**9
    bids = o[:, None] + (c - o)[:, None] * s[None, :] / 60
    return grid, Ticks(times.ravel().astype(np.int64), bids.ravel())


def test_calibration_on_ticks_along_the_line_finds_the_line_from_30_minutes():
    """Ticks on the open-close line: the fit at knot k must be (k / 12, 0) exactly; 30
    minutes with ticks are enough, 29 are not."""
    grid, ticks = _line_grid(30)
    model = CalibratedPriceModel.fit(grid, ticks, np.arange(30), pip=1e-4)
    np.testing.assert_allclose(model.coef[:, 0], np.arange(KNOTS + 1) / KNOTS, atol=1e-9)
    np.testing.assert_allclose(model.coef[:, 1], 0.0, atol=1e-9)
    assert model.minutes == 30
    with pytest.raises(DataError, match="^only 29 minutes with ticks to calibrate the fill"):
        CalibratedPriceModel.fit(grid, ticks, np.arange(29), pip=1e-4)


def test_calibrated_coefficients_between_knots_and_its_manifest():
    coef = np.stack([np.arange(KNOTS + 1) / KNOTS, np.zeros(KNOTS + 1)], axis=1)
    coef[1, 1], coef[2, 1] = 0.12346, 0.5
    model = CalibratedPriceModel(coef=coef, fitted_on=("2019-02-04",), minutes=600)
    # 7.5 s is half-way between the knots at 5 s and 10 s
    np.testing.assert_allclose(model.coef_at(7.5 / 60), [1.5 / 12, (0.12346 + 0.5) / 2])
    assert model.describe() == {
        "name": "calibrated",
        "fitted_on": ["2019-02-04"],
        "minutes": 600,
        "knots_s": [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0, 60.0],
        "coef_close_minus_open": [
            0.0,
            0.0833,
            0.1667,
            0.25,
            0.3333,
            0.4167,
            0.5,
            0.5833,
            0.6667,
            0.75,
            0.8333,
            0.9167,
            1.0,
        ],  # fmt: skip
        "coef_high_plus_low_minus_2open": [0.0, 0.1235, 0.5] + [0.0] * 10,
    }


def test_tick_days_and_their_session_minutes_from_midnight():
    """Ticks from 23:59:30 on 1 January 2019 to 2 January: the grid spans both UTC days;
    a session 00:00-00:05 of the tick days holds 2 January's first five minutes (its
    midnight minute included, also when 2 January is the first tick day)."""
    bars = bars_frame(np.full(10, 1.1), np.full(10, 1.1), start="2019-01-02 00:00")
    t = pd.DatetimeIndex(["2019-01-01 23:59:30", "2019-01-02 00:00:30", "2019-01-02 00:07"])
    ticks = Ticks(t.as_unit("ns").asi8, np.full(3, 1.1))
    grid = tick_day_grid(bars, ticks)
    assert grid.start_ns == pd.Timestamp("2019-01-01", tz="UTC").value and len(grid) == 2 * 1440
    assert session_minutes(grid, ticks, 0, 5).tolist() == [1440, 1441, 1442, 1443, 1444]
    # ticks on 2 January only: its grid starts at its midnight, which belongs to it
    jan2 = Ticks(t[1:].as_unit("ns").asi8, np.full(2, 1.1))
    grid = tick_day_grid(bars, jan2)
    assert grid.start_ns == pd.Timestamp("2019-01-02", tz="UTC").value
    assert session_minutes(grid, jan2, 0, 5).tolist() == [0, 1, 2, 3, 4]
    assert session_minutes(grid, jan2, 0, 5, day="2019-01-02").tolist() == [0, 1, 2, 3, 4]


def test_calibrate_refuses_a_session_without_bars():
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1))  # 06:55-07:14
    ticks = Ticks(np.array([pd.Timestamp("2019-01-02 12:00", tz="UTC").value]), np.array([1.1]))
    with pytest.raises(
        DataError, match="^no minute bars on the tick days to calibrate the fill model on$"
    ):
        calibrate(bars, ticks, 600, 660, pip=1e-4)

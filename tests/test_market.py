"""The market model on the real data: sessions, fills, features, no look-ahead, bad input."""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import pytest
from market_helpers import bars_frame

from fxdelay.common.errors import ConfigError, DataError
from fxdelay.data import load_bars
from fxdelay.market import FinePriceModel, MarketConfig, build_market


@pytest.fixture(scope="module")
def bars2019(eurusd_store):
    return load_bars("EURUSD", start="2018-12-28", end="2020-01-04", data_dir=eurusd_store)


@pytest.fixture(scope="module")
def market2019(eurusd_store):
    return build_market(MarketConfig(state="lags"), 2019, data_dir=eurusd_store)


def test_sessions_of_2019(market2019):
    m = market2019
    # 261 weekdays, less 1 January and 25 December (no bars in the session)
    assert m.n_days == 259
    assert m.steps == 600
    assert not (m.days.day_of_week >= 5).any()
    assert pd.Timestamp("2019-12-25", tz="UTC") not in m.days
    t = m.decision_times()
    assert t[0] == pd.Timestamp("2019-01-02 07:00", tz="UTC")
    assert t[599] == pd.Timestamp("2019-01-02 16:59", tz="UTC")


def test_fill_prices_match_the_bars(market2019, bars2019):
    m = market2019
    bid = m.fill_bid(10.0)
    t = pd.Timestamp("2019-03-05 09:30", tz="UTC")  # a decision; fills in the bar opening then
    d = m.days.get_loc(pd.Timestamp("2019-03-05", tz="UTC"))
    j = 150
    bar = bars2019.loc[t]
    assert bid[d, j] == pytest.approx(bar.open + (bar.close - bar.open) / 6, abs=1e-12)
    assert m.fill_bid(0.0)[d, j] == bar.open


def test_feature_tables_shape_dtype_and_content(market2019, bars2019):
    m = market2019
    f = m.agent_features()
    assert f.shape == (259, 600, 61) and f.dtype == np.float32
    d = m.days.get_loc(pd.Timestamp("2019-03-05", tz="UTC"))
    t = pd.Timestamp("2019-03-05 09:30", tz="UTC")
    closes = (
        bars2019["close"]
        .reindex(
            pd.date_range(t - pd.Timedelta(minutes=61), t - pd.Timedelta(minutes=1), freq="min")
        )
        .ffill()
    )
    expected = np.diff(closes.to_numpy()) / 1e-4
    np.testing.assert_allclose(f[d, 150, :60], expected, atol=2e-4)
    assert f[d, 150, 60] == pytest.approx(9.5)


def test_returns_state_is_the_change_over_each_horizon(bars2019, market2019):
    """The "returns" state: the bid change over the last 1, 2, ..., 60 minutes, i.e. sums
    of the lag window, plus the hour; "lags+returns" puts both side by side."""
    cfg = MarketConfig(state="returns")
    m = build_market(cfg, 2019, bars=bars2019)
    f = m.agent_features()
    assert f.shape == (259, 600, len(cfg.returns_minutes) + 1) and f.dtype == np.float32
    assert m.feature_names() == [f"ret_{k}m" for k in cfg.returns_minutes] + ["hour"]
    lags = market2019.agent_features()[..., :60].astype(np.float64)
    for i, k in enumerate(cfg.returns_minutes):
        np.testing.assert_allclose(f[..., i], lags[..., 60 - k :].sum(-1), atol=1e-4)
    np.testing.assert_array_equal(f[..., -1], market2019.agent_features()[..., -1])
    both = build_market(MarketConfig(state="lags+returns"), 2019, bars=bars2019).agent_features()
    np.testing.assert_array_equal(both[..., :60], market2019.agent_features()[..., :60])
    np.testing.assert_array_equal(both[..., 60:], f)
    with pytest.raises(ConfigError, match="state"):
        MarketConfig(state="candles")


@pytest.fixture(scope="module")
def ticks2019(tick_store):
    from fxdelay.data import load_ticks

    return load_ticks(data_dir=tick_store)


@pytest.mark.parametrize(
    "model, delay_s, state",
    [
        ("linear", 0.0, "lags"),
        ("linear", 10.0, "lags"),
        ("linear", 90.0, "lags"),
        ("linear", 10.0, "lags+returns"),
        ("calibrated", 10.0, "lags"),
        ("calibrated", 90.0, "lags"),
        ("bridge", 10.0, "lags"),
        ("bridge:3", 90.0, "lags"),
        ("fine", 10.0, "lags"),
        ("fine", 90.0, "lags+returns"),
    ],
)
def test_no_feature_or_decision_uses_the_future(bars2019, request, model, delay_s, state):
    """Scramble every price from an instant on; nothing known before it may change.

    For ``fine`` the instant lies inside the two tick days and the ticks after it are
    scrambled too; ``calibrated`` is fitted on the untouched tick days both times."""
    cfg = MarketConfig(delay_s=delay_s, price_model=model, state=state)
    fine_model = model == "fine"
    cut = pd.Timestamp("2019-02-05 11:17" if fine_model else "2019-06-12 11:17", tz="UTC")
    ticks = request.getfixturevalue("ticks2019") if model in ("fine", "calibrated") else None
    base = build_market(cfg, 2019, bars=bars2019, ticks=ticks)
    shifted = bars2019.copy()
    later = shifted.index >= cut
    rng = np.random.default_rng(0)
    noise = 1 + rng.normal(0, 1e-3, later.sum())
    for c in ("open", "high", "low", "close"):
        shifted.loc[later, c] = shifted.loc[later, c] * noise
    # the bar opening at the cut keeps its open (known at the cut) but not the rest
    shifted.loc[cut, "open"] = bars2019.loc[cut, "open"]
    other_ticks = ticks
    if fine_model:
        other_ticks = ticks.copy()
        after = other_ticks.index >= cut
        other_ticks.loc[after, "bid"] *= 1 + rng.normal(0, 1e-3, after.sum())
    elif model == "calibrated":
        other_ticks = ticks  # the calibration's own data are not what is scrambled here
    other = build_market(cfg, 2019, bars=shifted, ticks=other_ticks)
    if model == "calibrated":  # fitted on the same tick days both times
        np.testing.assert_array_equal(base.price_model.coef, other.price_model.coef)
    times = base.decision_times().tz_localize(None).to_numpy().reshape(base.n_days, base.steps)
    known = times < cut.tz_localize(None).to_datetime64()
    assert known.sum() > 0 and (~known).sum() > 0
    fa, fb = base.agent_features(), other.agent_features()
    np.testing.assert_array_equal(fa[known], fb[known])
    assert not np.array_equal(fa[~known], fb[~known])  # the test can see a change
    # the undelayed state at the fill instant D_j + delay uses nothing after that instant
    fill_known = (
        times + np.timedelta64(int(delay_s * 1e9), "ns") <= cut.tz_localize(None).to_datetime64()
    )
    ua, ub = base.undelayed_features(), other.undelayed_features()
    np.testing.assert_array_equal(ua[fill_known], ub[fill_known])
    # a decision rule on the features cannot change either
    rule = lambda f: np.sign(-f[..., 59]).astype(np.int8)  # noqa: E731
    np.testing.assert_array_equal(rule(fa)[known], rule(fb)[known])


def test_fine_price_model_uses_exact_prices():
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1))
    start = bars.index[0].value
    times = start + np.arange(20 * 60) * 1_000_000_000  # one price per second
    prices = 1.1 + np.arange(20 * 60) * 1e-6
    fine = FinePriceModel(times, prices)
    cfg = MarketConfig(
        delay_s=10,
        session_start="07:00",
        session_end="07:03",
        window=3,
        state="lags",
        price_model="fine",
        spread=0.0,
    )
    m = build_market(cfg, bars=bars, fine=fine)
    # 07:00:10 is second 5*60 + 10 after 06:55
    assert m.fill_bid()[0, 0] == pytest.approx(1.1 + 310e-6)
    assert m.undelayed_features()[0, 0, 2] == pytest.approx(60e-6 / 1e-4, abs=1e-4)


def test_spread_from_data_column():
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1), spread=np.linspace(1e-5, 2e-5, 20))
    cfg = MarketConfig(
        spread="data",
        delay_s=10,
        session_start="07:00",
        session_end="07:03",
        window=3,
        state="lags",
    )
    m = build_market(cfg, bars=bars)
    assert m.fill_spread()[0, 0] == pytest.approx(bars["spread"].iloc[5])
    no_spread = bars.drop(columns="spread")
    with pytest.raises(DataError, match="spread"):
        build_market(cfg, bars=no_spread).fill_spread()


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"spread": -1e-5}, "spread"),
        ({"delay_s": -1}, "delay"),
        ({"session_start": "07:00", "session_end": "07:00"}, "session"),
        ({"session_start": "7h"}, "HH:MM"),
        ({"spread": "wide"}, "spread"),
    ],
)
def test_bad_market_config_is_one_clear_error(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        MarketConfig(**kwargs)


def test_missing_year_and_empty_session(eurusd_store):
    held = re.escape(
        "no EURUSD bars for 2021 in the store (it holds 2016-2019); "  # the fixture's import
        "import them with `fxdelay data import PATH...`"
    )
    with pytest.raises(DataError, match=f"^{held}$"):
        build_market(MarketConfig(), 2021, data_dir=eurusd_store)
    weekend_only = bars_frame(
        np.full(30, 1.1), np.full(30, 1.1), start="2019-01-05 06:55"
    )  # a Saturday
    with pytest.raises(DataError, match="contains no bars"):
        build_market(MarketConfig(), bars=weekend_only)


# ----------------------------------------------------------------- pinned by hand (issue 14)
# Each test below kills survivors of the mutation run (see /work/notes/s2/wt-d.md).


def _tiny(**kw) -> MarketConfig:
    return MarketConfig(**{"session_start": "07:00", "session_end": "07:03", "window": 3, **kw})


def test_build_market_refusals_are_one_clear_sentence(tmp_path):
    with pytest.raises(
        ConfigError, match="^build_market needs years, or a bars frame to take them from$"
    ):
        build_market(MarketConfig())
    empty = "no EURUSD bars for 2019 in the store (it is empty); import them with `fxdelay data import PATH...`"
    with pytest.raises(DataError, match=f"^{re.escape(empty)}$"):
        build_market(MarketConfig(), 2019, data_dir=tmp_path)
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1))  # 2019-01-02
    with pytest.raises(DataError, match=r"^no EURUSD bars in \[2020\]$"):
        build_market(_tiny(), 2020, bars=bars)
    with pytest.raises(
        ConfigError,
        match="^price model 'fine' needs ticks and the store holds none for EURUSD: import "
        "Dukascopy .bi5 files",
    ):
        build_market(_tiny(price_model="fine"), bars=bars, data_dir=tmp_path)


def test_fine_ticks_come_from_the_markets_own_period(tick_store):
    """The store's ticks are from February 2019: a 2020 market's period, 29 December 2019 to
    4 January 2021, holds none of them, although it overlaps the year 2019."""
    bars2020 = bars_frame(np.full(20, 1.1), np.full(20, 1.1), start="2020-01-02 06:55")
    with pytest.raises(
        ConfigError,
        match=r"has none between 2019-12-29 and 2021-01-04 \(it holds ticks for 2019\)$",
    ):
        build_market(_tiny(price_model="fine"), bars=bars2020, data_dir=tick_store)


def test_calibrated_market_reads_the_bars_of_its_own_symbol(eurusd_ticks, tmp_path):
    """The tick files imported as GBPUSD (a store with no EURUSD at all): the calibrated
    model is fitted on GBPUSD's bars of the two tick days, 600 session minutes each."""
    import shutil

    from fxdelay.data import import_files

    shutil.copytree(eurusd_ticks / "EURUSD", tmp_path / "raw" / "GBPUSD")
    import_files([tmp_path / "raw"], symbol="GBPUSD", data_dir=tmp_path / "store")
    cfg = MarketConfig(symbol="GBPUSD", price_model="calibrated")
    m = build_market(cfg, 2019, data_dir=tmp_path / "store")
    assert m.price_model.fitted_on == ("2019-02-04", "2019-02-05")
    assert m.price_model.minutes == 1200


def test_bars_cover_ticks_from_the_first_tick_to_a_minute_before_the_last():
    from fxdelay.market.market import _covers
    from fxdelay.market.prices import Ticks

    def ticks(*hms):
        t = pd.DatetimeIndex([f"2019-01-02 {x}" for x in hms], tz="UTC").as_unit("ns")
        return Ticks(t.asi8, np.full(len(hms), 1.1))

    def bars(first, last):
        idx = pd.date_range(f"2019-01-02 {first}", f"2019-01-02 {last}", freq="min", tz="UTC")
        return pd.DataFrame({"close": 1.1}, index=idx)

    spread_out = ticks("07:00:30", "07:01:30", "07:10:00")
    assert _covers(bars("07:00", "07:09"), spread_out)  # the last bar holds 07:09-07:10
    assert not _covers(bars("07:01", "07:10"), spread_out)  # starts after the first tick
    assert not _covers(bars("07:00", "07:05"), spread_out)  # ends long before the last
    assert not _covers(bars("07:00", "07:08"), spread_out)
    assert not _covers(bars("07:00", "07:00").iloc[:0], spread_out)


def test_a_state_window_longer_than_the_context_is_refused():
    """The grid starts three days before the year, on 29 December 2018 at 00:00: the
    decision at 07:00 on 2 January 2019 is its minute 4 * 1440 + 420 = 6180, so a
    6181-minute window (minutes 0-6180) fits and a 6182-minute one would reach before
    the grid's start (and wrap around to its end)."""
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1))
    fits = build_market(_tiny(window=6181, state="lags"), bars=bars)
    assert fits.decision_idx[0, 0] == 6180
    assert fits.agent_features().shape == (1, 3, 6182)
    m = build_market(_tiny(window=6182, state="lags"), bars=bars)
    with pytest.raises(DataError, match="^the minute grid starts too late for the state window$"):
        m.agent_features()


def test_fills_and_costs_at_another_delay_take_that_delays_spread():
    """Flat bid 1.1, spread column (1 + k) * 0.1 pip on bar k (06:55 = bar 0); built at a
    10-s delay. At 70 s the decision of 07:00 (bar 5) fills in bar 6: spread 0.7 pip."""
    bars = bars_frame(np.full(20, 1.1), np.full(20, 1.1), spread=(1 + np.arange(20)) * 1e-5)
    m = build_market(_tiny(spread="data", delay_s=10.0), bars=bars)
    assert m.fill_mid()[0, 0] == pytest.approx(1.1 + 6e-5 / 2, abs=1e-12)
    assert m.fill_mid(70.0)[0, 0] == pytest.approx(1.1 + 7e-5 / 2, abs=1e-12)
    _, cost = m.returns_and_costs(70.0)
    assert cost[0, 0] == pytest.approx((7e-5 / 2) / (1.1 + 7e-5 / 2), rel=1e-12)
    _, cost10 = m.returns_and_costs()
    assert cost10[0, 0] == pytest.approx((6e-5 / 2) / (1.1 + 6e-5 / 2), rel=1e-12)

"""A period of the market under one configuration: session days, fills and feature tables.

Everything is a ``(days, steps)`` array built once for the whole period. Decision
``j`` of a day is taken at the bar boundary ``D_j = session start + j min`` with the
close of the bar that ends there known; its order fills at ``D_j + delay``.
Index ``j = N`` (the session end) is the forced close.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from fxdelay.common.errors import ConfigError, DataError
from fxdelay.market.config import MarketConfig
from fxdelay.market.grid import MinuteGrid, grid_from_bars
from fxdelay.market.prices import (
    FinePriceModel,
    PriceModel,
    Ticks,
    _split_offset,
    calibrate,
    make_price_model,
    parse_price_model,
)


@dataclass
class Market:
    config: MarketConfig
    grid: MinuteGrid
    price_model: PriceModel
    days: pd.DatetimeIndex
    decision_idx: np.ndarray  # (D, N + 1) grid minute of each decision boundary
    _cache: dict[tuple[Any, ...], Any] = field(default_factory=dict, repr=False)

    # -- shape -------------------------------------------------------------------------
    @property
    def n_days(self) -> int:
        return len(self.days)

    @property
    def steps(self) -> int:
        return int(self.decision_idx.shape[1] - 1)

    @property
    def years(self) -> list[int]:
        return sorted(set(self.days.year))

    def decision_times(self) -> pd.DatetimeIndex:
        """UTC instant of every decision, flattened day-major: ``D * N`` timestamps."""
        ns = self.grid.start_ns + self.decision_idx[:, :-1].astype(np.int64) * 60_000_000_000
        return pd.DatetimeIndex(ns.ravel(), tz="UTC")

    # -- prices ------------------------------------------------------------------------
    def _series(self, offset_s: float, side: str) -> np.ndarray:
        key = ("series", round(offset_s, 9), side)
        if key not in self._cache:
            self._cache[key] = self.price_model.bid_series(self.grid, offset_s, side)  # type: ignore[arg-type]
        return np.asarray(self._cache[key])

    def _spread_at(self, offset_s: float) -> np.ndarray | float:
        if self.config.spread != "data":
            return float(self.config.spread)
        if self.grid.spread is None:
            raise DataError(
                "spread='data' was asked for but the store has no spread column for "
                f"{self.config.symbol} in {self.years}"
            )
        whole, _ = _split_offset(offset_s)
        sp = self.grid.spread
        idx = np.clip(self.decision_idx + whole, 0, len(sp) - 1)
        return np.asarray(sp[idx])

    def fill_bid(self, delay_s: float | None = None) -> np.ndarray:
        """``(D, N + 1)`` bid at every fill instant ``D_j + delay``."""
        delay = self.config.delay_s if delay_s is None else delay_s
        return np.asarray(self._series(delay, "fill")[self.decision_idx])

    def fill_spread(self, delay_s: float | None = None) -> np.ndarray:
        delay = self.config.delay_s if delay_s is None else delay_s
        return np.broadcast_to(self._spread_at(delay), self.decision_idx.shape).astype(np.float64)

    def fill_mid(self, delay_s: float | None = None) -> np.ndarray:
        """``(D, N + 1)`` mid price (bid + spread / 2) at every fill instant."""
        mid: np.ndarray = self.fill_bid(delay_s) + self.fill_spread(delay_s) / 2.0
        return mid

    def returns_and_costs(self, delay_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-step mid return ``(p_{j+1} - p_j) / p_j`` ``(D, N)`` and half-spread cost
        per unit of position change ``(spread_j / 2) / p_j`` ``(D, N + 1)``."""
        delay = self.config.delay_s if delay_s is None else delay_s
        key = ("rc", round(delay, 9))
        if key not in self._cache:
            p = self.fill_mid(delay)
            ret = (p[:, 1:] - p[:, :-1]) / p[:, :-1]
            cost = (self.fill_spread(delay) / 2.0) / p
            self._cache[key] = (ret, cost)
        rc: tuple[np.ndarray, np.ndarray] = self._cache[key]
        return rc

    # -- features ----------------------------------------------------------------------
    def _window_features(self, offset_s: float) -> np.ndarray:
        key = ("feat", round(offset_s, 9))
        if key not in self._cache:
            self._cache[key] = self._features_of(self._series(offset_s, "known"))
        return np.asarray(self._cache[key])

    def _features_of(self, series: np.ndarray) -> np.ndarray:
        """The state at every decision from a bid ``series`` sampled at ``minute + offset``
        (``series[m]`` is the price at grid minute ``m`` plus the offset)."""
        cfg = self.config
        k = cfg.window
        diff = np.empty_like(series)
        diff[0] = 0.0
        np.subtract(series[1:], series[:-1], out=diff[1:])
        diff /= cfg.pip  # in the pair's own pips (the symbol table)
        end = self.decision_idx[:, :-1]  # the window ends at the decision minute
        if (end - cfg.lookback + 1).min() < 0:
            raise DataError("the minute grid starts too late for the state window")
        d, n = end.shape
        parts = []
        if cfg.state in ("lags", "lags+returns"):
            windows = np.lib.stride_tricks.sliding_window_view(diff.astype(np.float32), k)
            parts.append(windows[(end - k + 1).ravel()].reshape(d, n, k))
        if cfg.state in ("returns", "lags+returns"):
            cs = np.concatenate([[0.0], np.cumsum(diff)])  # cs[i + 1] = sum of diff[: i + 1]
            parts += [(cs[end + 1] - cs[end + 1 - m])[..., None] for m in cfg.returns_minutes]
        tod = (cfg.session_start_min + np.arange(n)) / 60.0
        parts.append(np.broadcast_to(tod[None, :, None], (d, n, 1)))
        return np.concatenate(parts, axis=-1, dtype=np.float32)

    def agent_features(self) -> np.ndarray:
        """``(D, N, F)`` what the delayed agent knows at the bar close ``D_j``: the state
        of ``config.state`` (the last K one-minute bid changes in the pair's pips, oldest first,
        and/or the bid change over each of ``returns_minutes``) and the hour of day."""
        return self._window_features(0.0)

    def undelayed_features(self, offset_s: float | None = None) -> np.ndarray:
        """``(D, N, F)`` the undelayed state at ``D_j + offset`` (the fill instant by
        default): the same window sampled at the fill instants, with the prices the
        intra-bar model says are known there (the bar's open with minute bars, the
        exact price with finer data). DIDA's labels are the expert's actions on it."""
        return self._window_features(self.config.delay_s if offset_s is None else offset_s)

    def label_features(
        self, offset_s: float | None = None, world: str = "bars", seed: int = 0
    ) -> np.ndarray:
        """``(D, N, F)`` the state DIDA's expert labels at ``D_j + offset`` (the fill
        instant by default) in label world ``world`` (see
        :mod:`fxdelay.market.label_worlds`; ``seed`` is the bridge path's unless the
        name gives one). ``"bars"`` is :meth:`undelayed_features`. Only labels read
        this: DIDA's inputs are :meth:`agent_features` in every world."""
        from fxdelay.market.label_worlds import parse_label_world

        offset = self.config.delay_s if offset_s is None else offset_s
        spec, path_seed = parse_label_world(world, seed)
        if spec.name == "bars":
            return self.undelayed_features(offset)
        key = ("label", spec.name, path_seed, round(offset, 9))
        if key not in self._cache:
            self._cache[key] = self._features_of(spec.series(self, offset, path_seed))
        return np.asarray(self._cache[key])

    def feature_names(self) -> list[str]:
        cfg = self.config
        names = []
        if cfg.state in ("lags", "lags+returns"):
            names += [f"dp_{cfg.window - i}" for i in range(cfg.window)]
        if cfg.state in ("returns", "lags+returns"):
            names += [f"ret_{m}m" for m in cfg.returns_minutes]
        return names + ["hour"]


def _session_days(grid: MinuteGrid, config: MarketConfig, years: list[int]) -> pd.DatetimeIndex:
    start = pd.Timestamp(f"{years[0]}-01-01", tz="UTC")
    end = pd.Timestamp(f"{years[-1] + 1}-01-01", tz="UTC")
    dates = pd.date_range(start, end, freq="D", inclusive="left")
    dates = dates[dates.year.isin(years)]
    first = grid.index_of(dates) + config.session_start_min
    n = config.steps_per_day
    ok = (first >= 0) & (first + n <= len(grid))
    dates, first = dates[ok], first[ok]
    real = np.concatenate([[0], np.cumsum(grid.real)])
    coverage = (real[first + n] - real[first]) / n
    return dates[coverage >= max(config.min_session_coverage, 1e-9)]


def build_market(
    config: MarketConfig,
    years: int | Iterable[int] | None = None,
    *,
    bars: pd.DataFrame | None = None,
    data_dir: str | None = None,
    fine: FinePriceModel | None = None,
    ticks: Ticks | pd.DataFrame | None = None,
) -> Market:
    """The market of ``years`` (UTC calendar years) under ``config``.

    Bars come from the store (``data_dir``) unless a ``bars`` frame is given. Two days
    of context on each side feed the state window before the first session and the
    fills after the last. Price models that need ticks (``fine``, ``calibrated``) take
    ``ticks`` (a :class:`Ticks` or a ``load_ticks`` frame) or ``fine``, else the
    store's ticks; ``calibrated`` is fitted on the session minutes of the tick days.
    """
    if years is None:
        if bars is None:
            raise ConfigError("build_market needs years, or a bars frame to take them from")
        years = sorted(set(pd.DatetimeIndex(bars.index).year))
    years = sorted({int(years)} if isinstance(years, int | np.integer) else {int(y) for y in years})
    if not years:
        raise ConfigError("no years given")
    if bars is None:
        from fxdelay.data import available_years, load_bars

        have = available_years(config.symbol, data_dir=data_dir)
        missing = [y for y in years if y not in have]
        if missing:
            held = f"it holds {have[0]}-{have[-1]}" if have else "it is empty"
            raise DataError(
                f"no {config.symbol} bars for {', '.join(map(str, missing))} in the store ({held}); "
                "import them with `fxdelay data import PATH...`"
            )
        bars = load_bars(
            config.symbol,
            start=pd.Timestamp(f"{years[0]}-01-01", tz="UTC") - pd.Timedelta(days=3),
            end=pd.Timestamp(f"{years[-1] + 1}-01-01", tz="UTC") + pd.Timedelta(days=3),
            data_dir=data_dir,
        )
    start = pd.Timestamp(f"{years[0]}-01-01", tz="UTC") - pd.Timedelta(days=3)
    end = pd.Timestamp(f"{years[-1] + 1}-01-01", tz="UTC") + pd.Timedelta(days=3)
    in_years = pd.DatetimeIndex(bars.index).year.isin(years)
    if not in_years.any():
        raise DataError(f"no {config.symbol} bars in {years}")
    grid = grid_from_bars(bars, start, end)
    days = _session_days(grid, config, years)
    if len(days) == 0:
        raise DataError(
            f"the session {config.session_start}-{config.session_end} UTC contains no bars in "
            f"{', '.join(map(str, years))}"
        )
    first = grid.index_of(days) + config.session_start_min
    decision_idx = first[:, None] + np.arange(config.steps_per_day + 1)[None, :]
    model = _price_model(config, bars, data_dir, fine, ticks, start, end)
    return Market(config, grid, model, days, decision_idx.astype(np.int64))


def _price_model(
    config: MarketConfig,
    bars: pd.DataFrame,
    data_dir: str | None,
    fine: FinePriceModel | None,
    ticks: Ticks | pd.DataFrame | None,
    start: pd.Timestamp,
    end: pd.Timestamp,
) -> PriceModel:
    """Resolve ``config.price_model`` with the data it needs (see PRICE_MODELS)."""
    spec, _ = parse_price_model(config.price_model)
    if spec.needs is None:
        return make_price_model(config.price_model)
    if isinstance(ticks, pd.DataFrame):
        ticks = Ticks.from_frame(ticks)
    if ticks is None and fine is not None:
        ticks = Ticks(fine.times_ns, fine.bids)
    from_store = ticks is None
    if from_store:
        ticks = _store_ticks(
            config, data_dir, None if spec.needs == "calibration" else (start, end)
        )
    assert ticks is not None  # given, converted from the fine model, or read from the store
    if spec.needs == "ticks":
        return make_price_model(config.price_model, ticks=ticks)
    if from_store or not _covers(bars, ticks):
        from fxdelay.data import load_bars

        day = pd.Timedelta(days=1)
        first = pd.Timestamp(int(ticks.times_ns[0]), tz="UTC").floor("D")
        last = pd.Timestamp(int(ticks.times_ns[-1]), tz="UTC").floor("D") + day
        bars = load_bars(config.symbol, start=first, end=last, data_dir=data_dir)
    model = calibrate(bars, ticks, config.session_start_min, config.session_end_min, pip=config.pip)
    return make_price_model(config.price_model, calibration=model)


def _covers(bars: pd.DataFrame, ticks: Ticks) -> bool:
    idx = pd.DatetimeIndex(bars.index).as_unit("ns").asi8
    return len(idx) > 0 and idx[0] <= ticks.times_ns[0] and idx[-1] >= ticks.times_ns[-1] - 60e9


def _store_ticks(
    config: MarketConfig, data_dir: str | None, period: tuple[pd.Timestamp, pd.Timestamp] | None
) -> Ticks:
    from fxdelay.data import available_years, load_ticks

    have = available_years(config.symbol, data_dir=data_dir, dataset="ticks")
    what = f"price model {config.price_model!r} needs ticks"
    if not have:
        raise ConfigError(
            f"{what} and the store holds none for {config.symbol}: import Dukascopy .bi5 files "
            "with `fxdelay data import` (or `fxdelay data download --source dukascopy`)"
        )
    if period is None:
        return Ticks.from_frame(load_ticks(config.symbol, data_dir=data_dir, columns=["bid"]))
    start, end = period
    years = [y for y in have if start.year <= y <= (end - pd.Timedelta(1, "ns")).year]
    frame = (
        load_ticks(config.symbol, start=start, end=end, data_dir=data_dir, columns=["bid"])
        if years
        else None
    )
    if frame is None or frame.empty:
        raise ConfigError(
            f"{what} but the store has none between {start:%Y-%m-%d} and {end:%Y-%m-%d} "
            f"(it holds ticks for {', '.join(map(str, have))})"
        )
    return Ticks.from_frame(frame)

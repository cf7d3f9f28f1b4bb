"""Intra-bar price models: the bid price at any instant, from minute bars or finer data.

Minute bars do not say where the price was 10 s into a bar, so the fill price comes
from an explicit model (docs/design.md §2). Each model answers two questions for the
instants ``minute m + offset`` on a whole grid at once:

- ``known``: the latest price an observer at that instant can know. At a bar
  boundary this is the previous bar's close; it never uses a later price when the
  data allow it.
- ``fill``: the price an order reaching the market at that instant gets. At a
  boundary this is the next bar's open (the first price after the instant).

Inside a bar every bar-based model *fills* somewhere between open and close, but the
price it lets an observer *know* there is the bar's open: the fill uses the bar's
close, a later price, and a state built on it would let a learner read the next 50
seconds off the first 10 (a straight line continues). On the real data the FQI
expert fed such interpolated states loses about 44 %/yr under a 10-s delay where it
gains 5 % on honest ones, so no state, live or hindsight, is built from a fill.

The models, resolved by name in :data:`PRICE_MODELS` and nowhere else (a new model is
one class and one :func:`register_price_model` call with its :class:`PriceModelSpec`,
whose flags tell callers what they need to know: which model is the line, which draws
seeded paths, which is the real ticks):

- ``linear``: the straight line from open to close (the default);
- ``fine``: exact prices from ticks (the store's, or given), the bars' known price
  where no tick is at hand;
- ``calibrated``: the fill at a fraction ``f`` of the bar is
  ``open + a(f) (close - open) + b(f) (high + low - 2 open)``, the two coefficients
  fitted by least squares on ticks at 5-s knots and interpolated between them (the
  second term is the bar's skew: a bar that spent its range above the open has
  usually got there early);
- ``bridge`` / ``bridge:SEED``: a seeded Brownian bridge through each bar's open and
  close, with the variance the bar's range implies (Parkinson: ``sigma^2 =
  (high - low)^2 / (4 ln 2)`` per minute), sampled at 5-s knots. It shows the spread
  of outcomes the line hides: under it, as on a real random walk, the price at
  ``+delta`` says nothing about the rest of the bar.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, Protocol

import numpy as np

from fxdelay.common.errors import ConfigError, DataError
from fxdelay.common.registry import Registry

if TYPE_CHECKING:
    import pandas as pd

    from fxdelay.market.grid import MinuteGrid

Side = Literal["known", "fill"]
_MIN_NS = 60_000_000_000
KNOTS = 12  # 5-s knots of the calibrated and bridge models


class PriceModel(Protocol):
    @property
    def name(self) -> str:
        """The model's registry name."""
        ...

    def bid_series(self, grid: MinuteGrid, offset_s: float, side: Side) -> np.ndarray:
        """Bid at ``grid minute m + offset_s`` for every minute m of the grid."""
        ...

    def describe(self) -> dict[str, Any]:
        """What a manifest records about the model (its name and fitted parameters)."""
        ...


def _split_offset(offset_s: float) -> tuple[int, float]:
    whole = int(offset_s // 60)
    frac = (offset_s - 60 * whole) / 60.0
    if frac < 1e-9:  # guard float noise at boundaries
        frac = 0.0
    return whole, frac


def shift_bars(x: np.ndarray, k: int) -> np.ndarray:
    """``y[m] = x[m + k]``, the last value repeated past the end, the first before the start."""
    if k == 0:
        return x
    out = np.empty_like(x)
    if k > 0:
        out[:-k] = x[k:]
        out[-k:] = x[-1]
    else:
        out[-k:] = x[:k]
        out[:-k] = x[0]
    return out


class BarPriceModel:
    """A model that knows what minute bars reveal (the bar's open inside a bar) and
    fills at ``inside_fill(grid, whole, frac)`` strictly inside a bar: the bid at
    fraction ``0 < frac < 1`` of bar ``m + whole`` for every grid minute ``m`` (build it
    from the bars with :func:`shift_bars`). A new bar model subclasses this and
    overrides ``inside_fill``."""

    name = "bar"

    def bid_series(self, grid: MinuteGrid, offset_s: float, side: Side) -> np.ndarray:
        whole, frac = _split_offset(offset_s)
        if frac == 0.0:
            if side == "known":
                return shift_bars(grid.close, whole - 1)
            return shift_bars(grid.open, whole)
        if side == "known":
            return shift_bars(grid.open, whole)
        return self.inside_fill(grid, whole, frac)

    def inside_fill(self, grid: MinuteGrid, whole: int, frac: float) -> np.ndarray:
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        return {"name": self.name}


@dataclass(frozen=True)
class LinearPriceModel(BarPriceModel):
    """Fills on the straight line from a bar's open to its close (the default); the
    price known inside a bar is its open, the last price a minute bar reveals by then."""

    name: str = "linear"

    def inside_fill(self, grid: MinuteGrid, whole: int, frac: float) -> np.ndarray:
        o = shift_bars(grid.open, whole)
        c = shift_bars(grid.close, whole)
        return np.asarray(o + frac * (c - o))


@dataclass(frozen=True)
class Ticks:
    """Tick bids: int64 UTC ns ``times_ns`` (sorted) and ``bids`` (price units)."""

    times_ns: np.ndarray
    bids: np.ndarray

    def __post_init__(self) -> None:
        if len(self.times_ns) != len(self.bids) or len(self.bids) == 0:
            raise DataError("fine price data must be non-empty with one price per timestamp")
        if np.any(np.diff(self.times_ns) < 0):
            raise DataError("fine price data timestamps must be sorted ascending")
        if not np.all(np.isfinite(self.bids)) or np.any(self.bids <= 0):
            raise DataError("fine price data contain non-finite or non-positive prices")

    @classmethod
    def from_frame(cls, ticks: pd.DataFrame) -> Ticks:
        """From ``load_ticks`` (UTC index, ``bid`` column)."""
        return cls(np.asarray(ticks.index.asi8, np.int64), ticks["bid"].to_numpy(np.float64))

    def at(
        self, instants_ns: np.ndarray, max_age_ns: int = _MIN_NS
    ) -> tuple[np.ndarray, np.ndarray]:
        """(last bid at or before each instant, whether one no older than ``max_age_ns``
        exists)."""
        idx = np.searchsorted(self.times_ns, instants_ns, side="right") - 1
        have = idx >= 0
        ok = have.copy()
        ok[have] = self.times_ns[idx[have]] >= instants_ns[have] - max_age_ns
        out = np.full(len(instants_ns), np.nan)
        out[ok] = self.bids[idx[ok]]
        return out, ok


@dataclass(frozen=True)
class FinePriceModel:
    """Exact prices from second or tick data: the last price at or before the instant.

    ``times_ns`` are int64 UTC nanoseconds, sorted; ``bids`` the bid prices. Where the
    finer data hold no price at or before an instant of the grid (or only one older
    than a minute, which says less than the bars do), the minute bars' ``known``
    price is used, so a partial tick file still gives a complete series.
    """

    times_ns: np.ndarray
    bids: np.ndarray
    name: str = "fine"

    def __post_init__(self) -> None:
        Ticks(self.times_ns, self.bids)  # the same checks

    def bid_series(self, grid: MinuteGrid, offset_s: float, side: Side) -> np.ndarray:
        instants = grid.minute_ns + np.int64(round(offset_s * 1e9))
        px, ok = Ticks(self.times_ns, self.bids).at(instants)
        out = LinearPriceModel().bid_series(grid, offset_s, "known").copy()
        out[ok] = px[ok]
        return out

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "ticks": int(len(self.times_ns)),
            "first_ns": int(self.times_ns[0]),
            "last_ns": int(self.times_ns[-1]),
        }


# --------------------------------------------------------------------------- calibrated


def _features(o: np.ndarray, h: np.ndarray, lo: np.ndarray, c: np.ndarray) -> np.ndarray:
    return np.stack([c - o, h + lo - 2 * o], axis=-1)


def tick_targets(
    grid: MinuteGrid, ticks: Ticks, minutes: np.ndarray, frac: float
) -> tuple[np.ndarray, np.ndarray]:
    """(bid at ``minute + frac * 60 s`` from the ticks, whether a tick of that bar or
    the minute before it is at hand) for grid minutes ``minutes``."""
    instants = grid.minute_ns[minutes] + np.int64(round(frac * 60e9))
    return ticks.at(instants)


@dataclass(frozen=True)
class CalibratedPriceModel(BarPriceModel):
    """Fill at fraction ``f`` of a bar: ``open + coef(f) . (close - open, high + low - 2 open)``.

    ``coef`` is ``(KNOTS + 1, 2)``: the least-squares fit at ``f = k / KNOTS`` (pinned
    to (0, 0) at the open and (1, 0) at the close), linear in between.
    """

    coef: np.ndarray
    fitted_on: tuple[str, ...] = ()
    minutes: int = 0
    name: str = "calibrated"

    @classmethod
    def fit(
        cls,
        grid: MinuteGrid,
        ticks: Ticks,
        minutes: np.ndarray,
        label: tuple[str, ...] = (),
        *,
        pip: float,
    ) -> CalibratedPriceModel:
        """Fit on grid ``minutes`` (real bars) against the tick bid at each knot, in the
        pair's ``pip`` (the coefficients are ratios of price moves, so the unit changes
        only the conditioning: moves of order one, not 1e-4 or 1e-2)."""
        minutes = np.asarray(minutes)[grid.real[np.asarray(minutes)]]
        o, h, lo, c = grid.open[minutes], grid.high[minutes], grid.low[minutes], grid.close[minutes]
        x = _features(o, h, lo, c) / pip
        coef = np.zeros((KNOTS + 1, 2))
        coef[KNOTS] = (1.0, 0.0)
        for k in range(1, KNOTS):
            y, ok = tick_targets(grid, ticks, minutes, k / KNOTS)
            if ok.sum() < 30:
                raise DataError(
                    f"only {int(ok.sum())} minutes with ticks to calibrate the fill model on; "
                    "import more Dukascopy ticks (`fxdelay data import` or `data download`)"
                )
            coef[k] = np.linalg.lstsq(x[ok], (y[ok] - o[ok]) / pip, rcond=None)[0]
        return cls(coef=coef, fitted_on=label, minutes=int(len(minutes)))

    def coef_at(self, frac: float) -> np.ndarray:
        pos = frac * KNOTS
        k = min(int(pos), KNOTS - 1)
        w = pos - k
        return np.asarray((1 - w) * self.coef[k] + w * self.coef[k + 1])

    def predict(
        self, o: np.ndarray, h: np.ndarray, lo: np.ndarray, c: np.ndarray, frac: float
    ) -> np.ndarray:
        return np.asarray(o + _features(o, h, lo, c) @ self.coef_at(frac))

    def inside_fill(self, grid: MinuteGrid, whole: int, frac: float) -> np.ndarray:
        o, h, lo, c = (shift_bars(a, whole) for a in (grid.open, grid.high, grid.low, grid.close))
        return self.predict(o, h, lo, c, frac)

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "fitted_on": list(self.fitted_on),
            "minutes": self.minutes,
            "knots_s": [60 * k / KNOTS for k in range(KNOTS + 1)],
            "coef_close_minus_open": self.coef[:, 0].round(4).tolist(),
            "coef_high_plus_low_minus_2open": self.coef[:, 1].round(4).tolist(),
        }


# --------------------------------------------------------------------------- bridge


def standard_bridges(n: int, seed: int) -> np.ndarray:
    """``(n, KNOTS + 1)`` float32 standard Brownian bridges on [0, 1] at the knots
    (zero at both ends, variance ``f (1 - f)``), one per bar, from ``seed``."""
    rng = np.random.default_rng(seed)
    steps = rng.standard_normal((n, KNOTS), dtype=np.float32) * np.float32(np.sqrt(1.0 / KNOTS))
    w = np.concatenate([np.zeros((n, 1), np.float32), np.cumsum(steps, axis=1)], axis=1)
    f = (np.arange(KNOTS + 1) / KNOTS).astype(np.float32)
    return np.asarray(w - f[None, :] * w[:, -1:])


def bar_sigma(h: np.ndarray, lo: np.ndarray) -> np.ndarray:
    """Per-minute standard deviation a bar's range implies (Parkinson)."""
    return np.asarray((h - lo) / np.sqrt(4.0 * np.log(2.0)))


@dataclass
class BridgePriceModel(BarPriceModel):
    """A seeded Brownian bridge per bar, through its open and close, with the bar's own
    variance; the paths of a grid are drawn once and reused for every offset, so the
    fills at 5 s and at 10 s lie on one path."""

    seed: int = 0
    name: str = "bridge"
    _paths: dict[int, np.ndarray] = field(default_factory=dict, repr=False, compare=False)

    def _bridges(self, n: int) -> np.ndarray:
        if n not in self._paths:
            self._paths.clear()
            self._paths[n] = standard_bridges(n, self.seed)
        return self._paths[n]

    def inside_fill(self, grid: MinuteGrid, whole: int, frac: float) -> np.ndarray:
        b = self._bridges(len(grid))
        pos = frac * KNOTS
        k = min(int(pos), KNOTS - 1)
        w = pos - k
        z = (1 - w) * b[:, k].astype(np.float64) + w * b[:, k + 1]
        o, h, lo, c = (shift_bars(a, whole) for a in (grid.open, grid.high, grid.low, grid.close))
        return np.asarray(o + frac * (c - o) + bar_sigma(h, lo) * shift_bars(z, whole))

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "seed": self.seed, "knots_s": 60 / KNOTS}


# --------------------------------------------------------------------------- registry


@dataclass(frozen=True)
class PriceModelSpec:
    """How to build one named model, and the facts callers need about it, so that no
    caller tests a model's name.

    :param needs: what data it takes beyond the grid (``"ticks"``: ticks over the
        market's period; ``"calibration"``: bars and ticks of the tick days to fit on).
    :param line: the reference model: stages train under it, and every other model is
        measured against it (exactly one model is the line).
    :param seeded: it draws random paths and takes a seed (``NAME:SEED``); a study shows
        its spread over several seeds.
    :param real: its prices are the real ticks: on the days that have them, it is the
        truth the bar models are compared with (exactly one model is real).
    """

    name: str
    help: str
    needs: str | None
    build: Callable[..., PriceModel]
    line: bool = False
    seeded: bool = False
    real: bool = False

    def with_seed(self, seed: int) -> str:
        """The model's name with a path seed (``bridge:3``); only a seeded model has one."""
        if not self.seeded:
            raise ConfigError(f"price model {self.name!r} takes no seed")
        return f"{self.name}:{int(seed)}"


def _build_fine(seed: int, ticks: Ticks | None = None, **_: Any) -> PriceModel:
    if ticks is None:
        raise ConfigError(
            "price model 'fine' needs second or tick prices (none were given, and the store "
            "holds no ticks: import Dukascopy .bi5 files with `fxdelay data import`)"
        )
    return FinePriceModel(ticks.times_ns, ticks.bids)


def _build_calibrated(
    seed: int, calibration: CalibratedPriceModel | None = None, **_: Any
) -> PriceModel:
    if calibration is None:
        raise ConfigError(
            "price model 'calibrated' is fitted on ticks, and the store holds none: import "
            "Dukascopy .bi5 files with `fxdelay data import` (or `fxdelay data download "
            "--source dukascopy`)"
        )
    return calibration


PRICE_MODELS: Registry[PriceModelSpec] = Registry("price model")


def register_price_model(spec: PriceModelSpec) -> PriceModelSpec:
    """Add a model to the registry (a new model is one class and one call here)."""
    return PRICE_MODELS.register(spec.name, spec)


def unregister_price_model(name: str) -> None:
    """Remove a model registered by :func:`register_price_model` (tests, plug-ins)."""
    PRICE_MODELS.unregister(name)


register_price_model(
    PriceModelSpec(
        "linear",
        "straight line from open to close",
        None,
        lambda seed, **_: LinearPriceModel(),
        line=True,
    )
)
register_price_model(
    PriceModelSpec(
        "fine",
        "the store's ticks where they exist, else the bars",
        "ticks",
        _build_fine,
        real=True,
    )
)
register_price_model(
    PriceModelSpec(
        "calibrated",
        "fill as a function of the bar's OHLC, fitted on ticks",
        "calibration",
        _build_calibrated,
    )
)
register_price_model(
    PriceModelSpec(
        "bridge",
        "seeded Brownian bridge through open and close (bridge:SEED)",
        None,
        lambda seed, **_: BridgePriceModel(seed=seed),
        seeded=True,
    )
)
#: the reference model's name (stages train under it) and the real ticks' name
LINE: str = next(s.name for s in PRICE_MODELS.values() if s.line)
REAL: str = next(s.name for s in PRICE_MODELS.values() if s.real)
for _ref in (LINE, REAL):
    PRICE_MODELS.protect(_ref, "a reference")


def parse_price_model(name: str) -> tuple[PriceModelSpec, int]:
    """``"bridge:3"`` -> (the bridge's spec, seed 3); ConfigError for an unknown name."""
    base, _, seed_text = str(name).partition(":")
    spec = PRICE_MODELS.get(base)
    if spec is None:
        raise ConfigError(
            f"unknown intra-bar price model {name!r}; choose one of {', '.join(PRICE_MODELS)} "
            "(bridge:SEED for another bridge seed)"
        )
    if seed_text and not spec.seeded:
        seeded = [f"{n}:SEED" for n, s in PRICE_MODELS.items() if s.seeded]
        raise ConfigError(f"price model {base!r} takes no seed (a seed is for {', '.join(seeded)})")
    try:
        seed = int(seed_text) if seed_text else 0
    except ValueError as exc:
        raise ConfigError(f"bridge seed {seed_text!r} in {name!r} is not an integer") from exc
    return spec, seed


def make_price_model(
    name: str,
    fine: FinePriceModel | None = None,
    *,
    ticks: Ticks | None = None,
    calibration: CalibratedPriceModel | None = None,
) -> PriceModel:
    """The model called ``name``, from what it needs (see :class:`PriceModelSpec`)."""
    spec, seed = parse_price_model(name)
    if fine is not None and ticks is None:
        ticks = Ticks(fine.times_ns, fine.bids)
    return spec.build(seed, ticks=ticks, calibration=calibration)


# --------------------------------------------------------------------------- fitting


def tick_day_grid(bars: pd.DataFrame, ticks: Ticks) -> MinuteGrid:
    """The minute grid over the UTC days the ticks cover (from ``bars``, a frame)."""
    import pandas as pd

    from fxdelay.market.grid import grid_from_bars

    day = 86_400_000_000_000
    start = pd.Timestamp(int(ticks.times_ns[0] // day * day), tz="UTC")
    end = pd.Timestamp(int(ticks.times_ns[-1] // day * day + day), tz="UTC")
    return grid_from_bars(bars.loc[(bars.index >= start) & (bars.index < end)], start, end)


def session_minutes(
    grid: MinuteGrid, ticks: Ticks, start_min: int, end_min: int, day: str | None = None
) -> np.ndarray:
    """Grid minutes inside the daily session ``[start_min, end_min)`` (an overnight
    session when ``start_min > end_min``) of the UTC days that hold ticks (one ``day``,
    a date string, if given), with a real bar."""
    import pandas as pd

    t = grid.minute_ns
    tod = (t // _MIN_NS) % 1440
    days = t // 86_400_000_000_000
    tick_days = np.unique(ticks.times_ns // 86_400_000_000_000)
    if start_min < end_min:
        inside = (tod >= start_min) & (tod < end_min)
    else:
        inside = (tod >= start_min) | (tod < end_min)
    keep = inside & np.isin(days, tick_days) & grid.real
    if day is not None:
        keep &= days == pd.Timestamp(day).value // 86_400_000_000_000
    return np.flatnonzero(keep)


def calibrate(
    bars: pd.DataFrame,
    ticks: Ticks,
    start_min: int,
    end_min: int,
    day: str | None = None,
    *,
    pip: float,
) -> CalibratedPriceModel:
    """Fit the calibrated model on the session minutes of the tick days (or one day),
    price moves counted in ``pip`` (the pair's, ``MarketConfig.pip``)."""
    import pandas as pd

    grid = tick_day_grid(bars, ticks)
    minutes = session_minutes(grid, ticks, start_min, end_min, day)
    if len(minutes) == 0:
        raise DataError("no minute bars on the tick days to calibrate the fill model on")
    days = sorted({f"{pd.Timestamp(int(t), tz='UTC'):%Y-%m-%d}" for t in grid.minute_ns[minutes]})
    return CalibratedPriceModel.fit(grid, ticks, minutes, label=tuple(days), pip=pip)

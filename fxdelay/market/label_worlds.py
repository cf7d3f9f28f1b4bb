"""Label worlds: which sub-minute price the expert sees when it labels DIDA's data.

DIDA's label for decision ``j`` is the undelayed expert's action on the state at the
fill instant ``D_j + delay``. Minute bars do not say what the price was there, so the
label's state needs an explicit answer, and the answer decides what DIDA can learn:

- ``bars`` (the default): the price known inside a bar is its open, the last price a
  minute bar reveals (the same rule as every price model's ``known`` side). The
  expert's ``+delta`` state is then the agent's state at ``D_j`` with each previous
  close replaced by the next open: on 2019 they differ by about a tenth of a pip per
  feature against features of 0.9-6.6 pips (docs/results/learning_2019/), so DIDA's
  labels are the naive expert's actions up to that gap and DIDA can win back almost
  nothing *by construction*.
- ``bridge`` / ``bridge:SEED``: the seeded Brownian bridge through each bar's open and
  close (:class:`~fxdelay.market.prices.BridgePriceModel`, the path a ``bridge`` fill
  model fills on). The expert's ``+delta`` state includes ``delta`` seconds of motion
  the delayed agent cannot see and cannot predict (the bridge's increments before and
  after ``+delta`` are uncorrelated, as on a random walk). Without a seed the path's
  seed is the run's seed, so each seed of a study draws its own path.
- ``line``: the straight line from open to close, the paper's construction. Its price
  at ``+delta`` is ``open + delta/60 (close - open)``: hindsight, a sixth of the bar's
  close leaks into the label. It is a *label* world only: DIDA's inputs stay the
  agent's bar-close state and every evaluation fills honestly (tests hold both).
- ``fine``: the real ticks (the market's price model must be ``fine``): the reference
  the other worlds are held against on the tick days; no training year has ticks.

In every world DIDA's *inputs* are the agent's state at ``D_j``
(``Market.agent_features``); only the labelled state changes. Names are resolved here
and nowhere else.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from fxdelay.common.errors import ConfigError
from fxdelay.market.prices import (
    BridgePriceModel,
    FinePriceModel,
    LinearPriceModel,
    PriceModel,
    _split_offset,
)

if TYPE_CHECKING:
    from fxdelay.market.market import Market


@dataclass(frozen=True)
class LabelWorld:
    """One way of pricing the instant the expert labels. ``series(market, offset_s,
    seed)`` is the bid at ``grid minute m + offset_s`` for every grid minute ``m``;
    ``hindsight`` says the price uses the rest of its bar (a label-only world);
    ``trainable`` says the world exists on bar-only years (``fine`` needs ticks)."""

    name: str
    help: str
    series: Callable[[Market, float, int], np.ndarray]
    hindsight: bool = False
    trainable: bool = True
    seeded: bool = False  # takes a path seed (NAME:SEED), as PriceModelSpec.seeded


def _known(market: Market, offset_s: float, seed: int) -> np.ndarray:
    return market.price_model.bid_series(market.grid, offset_s, "known")


def _on_path(
    model_of_seed: Callable[[int], PriceModel],
) -> Callable[[Market, float, int], np.ndarray]:
    """The price *on* a path at the instant (its fill side) inside a bar; at a bar
    boundary no path has moved yet, so the known price (the previous close)."""

    def series(market: Market, offset_s: float, seed: int) -> np.ndarray:
        _, frac = _split_offset(offset_s)
        if frac == 0.0:
            return _known(market, offset_s, seed)
        return model_of_seed(seed).bid_series(market.grid, offset_s, "fill")

    return series


def _fine(market: Market, offset_s: float, seed: int) -> np.ndarray:
    if not isinstance(market.price_model, FinePriceModel):
        raise ConfigError(
            "label world 'fine' needs the real ticks: build the market with "
            "price_model='fine' over days the store holds ticks for"
        )
    return _known(market, offset_s, seed)


LABEL_WORLDS: dict[str, LabelWorld] = {
    w.name: w
    for w in (
        LabelWorld("bars", "the bar's open is the price known inside a bar", _known),
        LabelWorld(
            "bridge",
            "a seeded Brownian bridge through open and close (bridge:SEED; "
            "default seed: the run's)",
            _on_path(lambda seed: BridgePriceModel(seed=seed)),
            seeded=True,
        ),
        LabelWorld(
            "line",
            "the straight line from open to close (the paper's; hindsight, labels only)",
            _on_path(lambda seed: LinearPriceModel()),
            hindsight=True,
        ),
        LabelWorld("fine", "the real ticks (tick days only)", _fine, trainable=False),
    )
}


def parse_label_world(name: str, seed: int = 0) -> tuple[LabelWorld, int]:
    """``"bridge:3"`` -> (the bridge world, path seed 3); ``"bridge"`` -> (it, ``seed``).
    One clear sentence for an unknown name or a seed where none is taken."""
    base, _, seed_text = str(name).partition(":")
    world = LABEL_WORLDS.get(base)
    if world is None:
        raise ConfigError(
            f"unknown label world {name!r}; choose one of {', '.join(LABEL_WORLDS)} "
            "(bridge:SEED for a fixed bridge path)"
        )
    if seed_text and not world.seeded:
        seeded = ", ".join(f"{n}:SEED" for n, w in LABEL_WORLDS.items() if w.seeded)
        raise ConfigError(f"label world {base!r} takes no seed (only {seeded} does)")
    try:
        path_seed = int(seed_text) if seed_text else int(seed)
    except ValueError as exc:
        raise ConfigError(
            f"bridge seed {seed_text!r} in label world {name!r} is not an integer"
        ) from exc
    return world, path_seed


def check_trainable(name: str) -> LabelWorld:
    """The world called ``name`` if DIDA can train in it (on bar-only years), else one
    sentence saying why not."""
    world, _ = parse_label_world(name)
    if not world.trainable:
        raise ConfigError(
            f"label world {name!r} exists only on the tick days; DIDA trains on bar-only "
            f"years (use {', '.join(label_world_names())})"
        )
    return world


def label_world_names(trainable_only: bool = True) -> list[str]:
    return [n for n, w in LABEL_WORLDS.items() if w.trainable or not trainable_only]


__all__ = [
    "LABEL_WORLDS",
    "LabelWorld",
    "check_trainable",
    "label_world_names",
    "parse_label_world",
]

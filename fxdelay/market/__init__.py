"""The FX market model: minute grid, intra-bar prices, the execution delay and feature tables."""

from fxdelay.market.config import MarketConfig
from fxdelay.market.market import Market, build_market
from fxdelay.market.prices import (
    PRICE_MODELS,
    BridgePriceModel,
    CalibratedPriceModel,
    FinePriceModel,
    LinearPriceModel,
    PriceModel,
    Ticks,
)

__all__ = [
    "PRICE_MODELS",
    "BridgePriceModel",
    "CalibratedPriceModel",
    "FinePriceModel",
    "LinearPriceModel",
    "Market",
    "MarketConfig",
    "PriceModel",
    "Ticks",
    "build_market",
]

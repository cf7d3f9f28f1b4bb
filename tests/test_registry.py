"""The one registry shape behind price models, imitators and the symbol table."""

import pytest

from fxdelay.common.errors import ConfigError
from fxdelay.common.registry import Registry
from fxdelay.data.symbols import SYMBOLS
from fxdelay.learning.imitators import IMITATORS
from fxdelay.market.prices import PRICE_MODELS


def test_register_keeps_order_and_refuses_a_taken_name():
    reg: Registry[int] = Registry("widget")
    assert reg.register("a", 1) == 1
    reg.register("b", 2)
    assert list(reg.items()) == [("a", 1), ("b", 2)]
    with pytest.raises(ConfigError, match=r"^widget 'a' is already registered$"):
        reg.register("a", 3)
    assert reg["a"] == 1  # nothing overwritten


def test_unregister_removes_plug_ins_but_not_protected_entries():
    reg: Registry[int] = Registry("widget")
    reg.register("core", 1)
    reg.register("plugin", 2)
    reg.protect("core", "the default")
    reg.unregister("plugin")
    reg.unregister("never-there")  # absent names are ignored
    assert list(reg) == ["core"]
    with pytest.raises(ConfigError, match=r"^widget 'core' is the default and cannot be removed$"):
        reg.unregister("core")
    assert list(reg) == ["core"]


@pytest.mark.parametrize(
    ("registry", "protected", "reason"),
    [
        (SYMBOLS, "EURUSD", "the default"),
        (PRICE_MODELS, "linear", "a reference"),
        (PRICE_MODELS, "fine", "a reference"),
        (IMITATORS, "extra-trees", "built in"),
        (IMITATORS, "xgboost", "built in"),
    ],
)
def test_the_products_registries_protect_what_it_relies_on(registry, protected, reason):
    assert protected in registry
    with pytest.raises(ConfigError, match=f"is {reason} and cannot be removed"):
        registry.unregister(protected)
    assert protected in registry

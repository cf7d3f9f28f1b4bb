"""One shape for every named extension point's registry.

Each extension point (a price model, an imitator, a currency pair, ...) is one new class
or spec plus one registration, and a string choice is resolved in exactly one registry.
This class makes those registries behave alike, so a plug-in author meets the same rules
everywhere: registering a name twice is an error (a silent overwrite would change what
an existing cache key means), the entries the product itself relies on cannot be
removed, and each refusal is one sentence naming the kind of thing. Looking a name up
stays with each registry's owner, whose "unknown name" sentence knows its own hints.

It is a ``dict`` so that reading it (``in``, ``.values()``, ``monkeypatch.setitem`` in
tests) needs nothing new.
"""

from __future__ import annotations

from typing import TypeVar

from fxdelay.common.errors import ConfigError

T = TypeVar("T")


class Registry(dict[str, T]):
    """Named entries of one kind, in registration order.

    :param kind: what an entry is, as a sentence names it (``"price model"``).
    """

    def __init__(self, kind: str) -> None:
        super().__init__()
        self.kind = kind
        self._protected: dict[str, str] = {}

    def register(self, name: str, item: T) -> T:
        """Add ``item`` under ``name``; one sentence if the name is taken."""
        if name in self:
            raise ConfigError(f"{self.kind} {name!r} is already registered")
        self[name] = item
        return item

    def protect(self, name: str, reason: str) -> None:
        """Keep ``name`` from :meth:`unregister`; ``reason`` completes "is ...", e.g.
        ``"the default"``."""
        self._protected[name] = reason

    def unregister(self, name: str) -> None:
        """Remove an entry added by a plug-in or a test (absent names are ignored)."""
        if name in self._protected:
            raise ConfigError(
                f"{self.kind} {name!r} is {self._protected[name]} and cannot be removed"
            )
        self.pop(name, None)

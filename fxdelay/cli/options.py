"""Option helpers shared by the trading and control commands (light: no model imports).

The delay has its unit in its option's name on each side: ``--delay-s`` (seconds,
trading) and ``--delay-steps`` (environment steps, control). The old spelling
``--delay`` meant seconds on one side and steps on the other; it is kept for one
release as a deprecated alias that prints one warning line.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option: sets the same value as ``new`` and warns once."""

    def __init__(self, option_strings: list[str], dest: str, new: str, **kw: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        print(
            f"fxdelay: warning: {option_string} is deprecated and will be removed in the next "
            f"release; use {self.new}",
            file=sys.stderr,
        )
        setattr(namespace, self.dest, values)


def add_delay_option(
    p: argparse.ArgumentParser | Any, unit: str, default: float, help: str
) -> None:
    """``--delay-<unit>`` (``unit`` is ``"s"`` or ``"steps"``) into ``args.delay``, and
    the deprecated ``--delay`` alias."""
    new = f"--delay-{unit}"
    p.add_argument(new, dest="delay", type=float, default=default, help=help)
    p.add_argument(
        "--delay",
        dest="delay",
        type=float,
        action=DeprecatedAlias,
        new=new,
        default=argparse.SUPPRESS,
        help=f"deprecated spelling of {new} (removed in the next release)",
    )


__all__ = ["DeprecatedAlias", "add_delay_option"]

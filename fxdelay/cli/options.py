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


def add_runner_options(
    p: argparse.ArgumentParser, default: str, unit: str = "job", cpus: str = "its threads"
) -> None:
    """--runner, --address and --num-cpus: how a grid of independent jobs runs (the
    one runner registry, :func:`fxdelay.runners.make_runner`)."""
    from fxdelay.runners import RUNNERS

    p.add_argument(
        "--runner",
        choices=RUNNERS,
        default=default,
        help=f"how the {unit}s run: sequential (in process), ray (one Ray task per {unit}, "
        f"{cpus}), auto (ray if installed) (default {default})",
    )
    p.add_argument(
        "--address",
        help="join an existing Ray cluster: 'auto' or HOST:PORT (default: start a local instance)",
    )
    p.add_argument(
        "--num-cpus",
        type=int,
        help=f"CPUs of the local Ray instance, i.e. {unit}s at once (default: all cores)",
    )


def runner_from_args(a: argparse.Namespace) -> Any:
    """The runner the options name (see :func:`add_runner_options`)."""
    from fxdelay.runners import make_runner

    return make_runner(a.runner, address=a.address, num_cpus=a.num_cpus)


__all__ = ["DeprecatedAlias", "add_delay_option", "add_runner_options", "runner_from_args"]

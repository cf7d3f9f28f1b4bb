"""Entry point of the ``fxdelay`` console script.

Every subcommand lives in its own module exposing ``register(subparsers)``; the
handler it sets returns an exit code. Library errors (:class:`FxdelayError`) become
one sentence on stderr and exit status 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from fxdelay import __version__
from fxdelay.common.errors import FxdelayError
from fxdelay.common.threads import passive_openmp

# Subcommand modules, in the order `fxdelay --help` lists them.
_COMMANDS = ("data", "expert", "dida", "backtest", "report", "control")

DESCRIPTION = """\
fxdelay measures what a 10-second execution delay costs a learned EUR-USD trading
policy, and whether learning under the delay (Delayed Imitation, DIDA; delayed FQI)
recovers any of it.

Pipeline: `data import` real minute bars -> `expert train` (FQI + XGBoost, undelayed)
-> `dida train` (imitation under the delay) -> `backtest --year 2019`
(equity curves, statistics, policy heatmaps in reports/<year>/).
`backtest` runs every missing stage itself, so `fxdelay backtest --year 2019` is the
whole job once the data are imported."""


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser; with ``only``, just that subcommand is registered, so that
    ``fxdelay data info`` does not pay for importing XGBoost, torch and the rest."""
    parser = argparse.ArgumentParser(
        prog="fxdelay",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"fxdelay {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in _COMMANDS if only is None else (only,):
        try:
            module = importlib.import_module(f"fxdelay.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"fxdelay.cli.{name}":
                continue  # subcommand not built yet
            raise
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    passive_openmp()  # before any subcommand imports XGBoost or torch
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv[0] if argv and argv[0] in _COMMANDS else None)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except FxdelayError as exc:
        print(f"fxdelay: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "fxdelay: interrupted; nothing half-written was kept (finished FQI and DIDA "
            "iterations are resumed by the next run).",
            file=sys.stderr,
        )
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

"""Progress of a counted loop (FQI and DIDA iterations, a study's jobs, a sweep's trials).

On a terminal it is a tqdm bar with the elapsed time and an estimate of the time left,
the loop's own line shown beside it; anywhere else (CI, a log file, a notebook's
captured stderr) it prints the loop's plain lines, one per step, exactly as before, so
logs stay greppable and nothing prints carriage returns into a file.

Usage, at a loop that already reports a line per step::

    with Progress(total=30, desc="DIDA seed 0", say=say) as bar:
        for k in range(1, 31):
            ...
            bar.step(f"iteration {k}/30: validation +12.3 %")
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from typing import TextIO

Say = Callable[[str], None]


def is_terminal(stream: TextIO | None = None) -> bool:
    """Whether ``stream`` (stderr by default) is an interactive terminal; ``FXDELAY_PROGRESS``
    = ``bar`` or ``plain`` forces the choice (``plain`` for scripted runs on a terminal)."""
    forced = os.environ.get("FXDELAY_PROGRESS", "").lower()
    if forced in ("bar", "plain"):
        return forced == "bar"
    stream = stream or sys.stderr
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


class Progress:
    """``step(line)`` once per finished unit of work: a bar on a terminal, else ``say(line)``.

    ``total`` may count units already done (a resumed run): pass them as ``initial`` so
    the time-left estimate covers only what is left."""

    def __init__(
        self,
        total: int,
        desc: str,
        say: Say | None = None,
        *,
        initial: int = 0,
        stream: TextIO | None = None,
        bar: bool | None = None,
    ) -> None:
        self.say = say or (lambda line: print(line, file=stream or sys.stderr, flush=True))
        self.desc = desc
        self._bar = None
        if bar if bar is not None else is_terminal(stream):
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=total,
                initial=initial,
                desc=desc,
                file=stream or sys.stderr,
                dynamic_ncols=True,
                bar_format="{desc}: {n_fmt}/{total_fmt} |{bar}| {elapsed} elapsed, {remaining} left{postfix}",
                leave=True,
            )

    @property
    def is_bar(self) -> bool:
        return self._bar is not None

    def step(self, line: str, n: int = 1) -> None:
        """One unit done; ``line`` is what a plain log prints for it."""
        if self._bar is None:
            self.say(line)
            return
        self._bar.set_postfix_str(line, refresh=False)
        self._bar.update(n)

    def note(self, line: str) -> None:
        """A line that is not a step (a stage starting, a file rebuilt): printed either way,
        above the bar on a terminal."""
        if self._bar is None:
            self.say(line)
        else:
            self._bar.write(line)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

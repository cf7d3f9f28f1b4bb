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
import time
from collections.abc import Callable
from typing import TextIO

Say = Callable[[str], None]


def stderr_line(msg: str) -> None:
    """The library's default progress printer: one timestamped line on stderr."""
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def plain_stderr(msg: str) -> None:
    """One line on stderr, as printed (the control commands' printer)."""
    print(msg, file=sys.stderr, flush=True)


# A printer flagged this way writes to stderr: on a terminal its steps may become a bar.
# Any other callback (a test's list.append, a notebook's collector) gets every line.
stderr_line.is_stderr = True  # type: ignore[attr-defined]
plain_stderr.is_stderr = True  # type: ignore[attr-defined]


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

    The bar replaces the lines only where ``say`` prints to stderr (:func:`stderr_line`,
    :func:`plain_stderr`) and stderr is a terminal; a caller's own callback always gets
    every line.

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
        self.say = say or plain_stderr
        self.desc = desc
        self._bar = None
        if bar is None:  # a bar only replaces lines that would have gone to a terminal
            bar = getattr(self.say, "is_stderr", False) and is_terminal(stream)
        if bar:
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

"""How a grid of independent jobs runs: in this process, or as Ray tasks (docs/design.md §8).

A :class:`Job` is a picklable (function, config, folder name) triple; a runner executes the
jobs whose folder has no finished manifest yet and reads back the others, so an interrupted
grid resumes with the unfinished jobs only. Nothing here knows about control or trading:
the trading side can run its seed x delay grids through the same runners.
"""

from fxdelay.runners.base import RUNNERS, Job, Runner, SequentialRunner, is_finished, make_runner

__all__ = ["Job", "Runner", "SequentialRunner", "is_finished", "make_runner", "RUNNERS"]

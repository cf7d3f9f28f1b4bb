"""The runner seam: :class:`Job`, the :class:`Runner` protocol, the in-process runner and
the one registry that turns a runner name into a runner."""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from fxdelay.common.errors import ConfigError

#: ``fn(config, folder) -> result``: runs one job, writing its files under ``folder`` and
#: its ``manifest.json`` last; must be a module-level function so Ray can pickle it.
JobFn = Callable[[Any, Path], Any]
#: ``load(folder) -> result``: reads back the result of a finished job.
LoadFn = Callable[[Path], Any]
OnResult = Callable[["Job", Any], None]

MANIFEST = "manifest.json"


@dataclass(frozen=True)
class Job:
    """One unit of a grid. ``name`` is its folder below the grid's root (unique in a grid).

    :param threads: torch/BLAS threads the job may use (its declared CPU count on Ray).
    """

    name: str
    fn: JobFn
    config: Any
    load: LoadFn
    threads: int = 1


def is_finished(folder: Path) -> bool:
    """A job is finished only when its manifest, written last, is there."""
    return (folder / MANIFEST).is_file()


def execute(job: Job, folder: Path) -> Any:
    """Run one job with its thread budget (what each backend calls, in or out of process).

    The torch thread count is set only where torch is loaded (a job whose function
    uses torch has imported it with its module): a job that never touches torch (the
    trading stages) does not pay for importing it."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(job.threads)
    return job.fn(job.config, folder)


class Runner(Protocol):
    """Runs jobs under ``root`` and returns their results in the order of ``jobs``."""

    name: str

    def run(
        self, jobs: Sequence[Job], root: Path, on_result: OnResult | None = None
    ) -> list[Any]: ...

    def describe(self) -> dict[str, Any]:
        """Where the jobs ran, for the grid's manifest (after :meth:`run`)."""
        ...


def _check_unique(jobs: Sequence[Job]) -> None:
    names = [j.name for j in jobs]
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ConfigError(f"job names must be unique in a grid; repeated: {', '.join(dup)}")


class SequentialRunner:
    """Runs the unfinished jobs one after the other in this process."""

    name = "sequential"

    def describe(self) -> dict[str, Any]:
        return {"name": self.name}

    def run(self, jobs: Sequence[Job], root: Path, on_result: OnResult | None = None) -> list[Any]:
        _check_unique(jobs)
        out = []
        for job in jobs:
            folder = root / job.name
            res = job.load(folder) if is_finished(folder) else execute(job, folder)
            if on_result is not None:
                on_result(job, res)
            out.append(res)
        return out


def ray_available() -> bool:
    return importlib.util.find_spec("ray") is not None


RUNNERS: tuple[str, ...] = ("auto", "sequential", "ray")


def make_runner(
    name: str = "auto", *, address: str | None = None, num_cpus: int | None = None
) -> Runner:
    """The one place a runner name is resolved.

    ``auto`` is Ray when it is installed and the sequential runner otherwise. ``address``
    (``auto`` or ``HOST:PORT``) joins an existing Ray cluster; without it a local Ray
    instance with ``num_cpus`` CPUs (default: all) is started.
    """
    if name not in RUNNERS:
        raise ConfigError(f"unknown runner {name!r}; choose from {', '.join(RUNNERS)}")
    if name == "auto":
        name = "ray" if ray_available() else "sequential"
    if name == "sequential":
        if address is not None:
            raise ConfigError("--address needs the ray runner")
        return SequentialRunner()
    if not ray_available():
        raise ConfigError("the ray runner needs Ray: pip install -e '.[ray]'")
    from fxdelay.runners.ray_runner import RayRunner

    return RayRunner(address=address, num_cpus=num_cpus)

"""Shared helpers of the benchmark scripts: timing, and writing a result with its machine facts."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from fxdelay.common.machine import provenance
from fxdelay.common.manifest import to_jsonable, write_json_atomic

T = TypeVar("T")


def timed(fn: Callable[[], T], repeat: int = 1) -> tuple[float, T]:
    """Best wall time of ``repeat`` calls, and the last call's result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out  # type: ignore[return-value]


def timed_cpu(fn: Callable[[], T], repeat: int = 1) -> tuple[float, float, T]:
    """Best wall time and best CPU time (this process, all threads) of ``repeat`` calls,
    and the last call's result. On a shared machine the CPU time is the steadier figure."""
    best, best_cpu, out = float("inf"), float("inf"), None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        best = min(best, time.perf_counter() - t)
        best_cpu = min(best_cpu, time.process_time() - c)
    return best, best_cpu, out  # type: ignore[return-value]


RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results" / "bench"


def write_result(name: str, figures: dict, *, out: Path | None = None) -> Path:
    """Write ``docs/results/bench/<name>.json``: the figures beside the command, commit,
    time and machine facts (cores, load, versions) they were measured with, so that every
    published timing has a file behind it and says what it was measured on."""
    path = (out or RESULTS) / f"{name}.json"
    write_json_atomic(path, {**provenance(), "figures": to_jsonable(figures)})
    print(f"wrote {path}")
    return path

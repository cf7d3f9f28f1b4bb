"""One lock per stage folder, so two processes never build or replace the same stage.

The lock is an ``fcntl.flock`` on a hidden file beside the stage folder
(``.<name>.lock``). The kernel releases it when its holder exits, SIGKILL included,
so a killed run never leaves a stale lock behind. A second process asking for a
held lock says so in one line and waits; when it gets the lock the first one has
finished, and it finds the stage built (and reuses it) or resumes what was left.

Locks are re-entrant within a process (a stage that needs another stage, or the
same stage asked for twice, never deadlocks on itself).
"""

from __future__ import annotations

import fcntl
import os
import shutil
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

_held: dict[str, int] = {}
_guard = threading.Lock()


def lock_path(folder: Path) -> Path:
    folder = Path(folder)
    return folder.parent / f".{folder.name}.lock"


def resume_path(folder: Path) -> Path:
    """Where a stage keeps its per-iteration checkpoints while it is being built."""
    folder = Path(folder)
    return folder.parent / f".{folder.name}.resume"


def _clean_stale(folder: Path) -> None:
    """Remove temporary folders that a killed writer of ``folder`` left (only called
    under the lock, when no writer can be alive); keep the lock and the checkpoints."""
    keep = {lock_path(folder).name, resume_path(folder).name}
    if not folder.parent.is_dir():
        return
    for p in folder.parent.glob(f".{folder.name}.*"):
        if p.name in keep:
            continue
        if p.is_dir():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)


@contextmanager
def stage_lock(folder: Path, say: Callable[[str], None] | None = None) -> Iterator[None]:
    """Hold the lock of stage ``folder`` for the block; wait (saying so) if another
    process holds it."""
    folder = Path(folder)
    key = str(folder.resolve())
    with _guard:
        if key in _held:
            _held[key] += 1
            reentered = True
        else:
            reentered = False
    if reentered:
        try:
            yield
        finally:
            with _guard:
                _held[key] -= 1
        return
    path = lock_path(folder)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if say is not None:
                say(f"waiting for another fxdelay process that is building {folder} (lock {path})")
            fcntl.flock(fd, fcntl.LOCK_EX)
        with _guard:
            _held[key] = 1
        try:
            _clean_stale(folder)
            yield
        finally:
            with _guard:
                _held.pop(key, None)
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


__all__ = ["lock_path", "resume_path", "stage_lock"]

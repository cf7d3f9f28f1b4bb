"""All-or-nothing commits to the store: the journal, the lock and recovery.

An import writes its new partition files into ``<data dir>/.staging-*``; a journal
(``<data dir>/.journal.json``, paths relative to the data dir) lists every move; then
each old file is renamed to a backup and the new one moved into place. Any failure
rolls the moves back, and a journal left by a killed process is rolled back by the
next reader or writer, so the store is always either all-old or all-new, across
datasets too (an import of ticks and candles commits both or neither). A lock file
serialises writers; readers never block, they only recover a dead writer's journal.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from fxdelay.common.errors import DataError
from fxdelay.common.manifest import write_json_atomic

JOURNAL = ".journal.json"


def _journal(root: Path) -> Path:
    return root / JOURNAL


def recover(root: Path) -> None:
    """Finish or roll back an interrupted commit (a journal left by a killed import).

    A journal marked ``committed`` had every file in place: only its backups are
    deleted. Otherwise every move is undone, so the store is as before the import.
    """
    j = _journal(root)
    if not j.exists():
        return
    try:
        journal = json.loads(j.read_text())
        entries = journal["moves"]
    except (OSError, ValueError, KeyError) as exc:
        raise DataError(
            f"the store's journal {j} is unreadable ({exc}); inspect it by hand"
        ) from exc
    if journal.get("committed"):
        for e in entries:
            if e.get("backup"):
                (root / e["backup"]).unlink(missing_ok=True)
    else:
        for e in reversed(entries):
            final = root / e["final"]
            if e.get("backup") and (root / e["backup"]).exists():
                os.replace(root / e["backup"], final)
            elif not e.get("backup") and e.get("placed") and final.exists():
                final.unlink()
                with contextlib.suppress(OSError):
                    final.parent.rmdir()  # a year folder made by this import
    j.unlink()
    for p in root.glob(".staging-*"):
        shutil.rmtree(p, ignore_errors=True)


def recover_if_idle(root: Path) -> None:
    """A reader rolls back a dead import's journal, but never a live import's."""
    if not _journal(root).exists():
        return
    try:
        with locked(root):
            recover(root)
    except DataError:
        pass  # an import is running: its journal is live


@contextlib.contextmanager
def locked(root: Path) -> Iterator[None]:
    """Hold the store's writer lock (DataError at once if another import holds it)."""
    root.mkdir(parents=True, exist_ok=True)
    lock = root / ".lock"
    with open(lock, "a+") as fh:
        try:
            import fcntl

            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise DataError(f"another import is writing the store {root}; wait for it") from exc
        except ImportError:  # pragma: no cover - not POSIX
            pass
        yield


def _replace(src: Path, dst: Path) -> None:
    """The final move of a commit (a seam for tests simulating a failure)."""
    os.replace(src, dst)


def commit(root: Path, staged: dict[Path, Path]) -> None:
    """Move staged files (staged -> final) into place, all or none.

    The journal (paths relative to ``root``) is written before the first move and
    marked ``committed`` after the last; see :func:`recover`.
    """
    j = _journal(root)
    moves: list[dict[str, Any]] = []
    for tmp, final in staged.items():
        rel = final.relative_to(root)
        backup = (
            rel.with_name(f".{rel.name}.{uuid.uuid4().hex[:8]}.bak") if final.exists() else None
        )
        moves.append(
            {"final": str(rel), "backup": str(backup) if backup else None, "staged": str(tmp)}
        )
    write_json_atomic(j, {"moves": moves})
    try:
        for m in moves:
            final = root / m["final"]
            final.parent.mkdir(parents=True, exist_ok=True)
            if m["backup"]:
                os.replace(final, root / m["backup"])
            m["placed"] = True
            write_json_atomic(j, {"moves": moves})
            _replace(Path(m["staged"]), final)
        write_json_atomic(j, {"moves": moves, "committed": True})
    except BaseException:
        recover(root)
        raise
    recover(root)  # committed: drop the backups and the journal

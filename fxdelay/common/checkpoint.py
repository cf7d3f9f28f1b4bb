"""One checkpoint protocol for every model trained iteration by iteration.

The FQI expert, trading DIDA and control DIDA all save what the next iteration needs
after each finished one, so that a run killed at any instant resumes and ends
identical to an uninterrupted one. They share this protocol:

- payload files (boosters, npz arrays, tensors-only torch files) are written first,
  each under a name of its own (``state003.npz``), never over a file the current
  index names;
- then the *index* (``progress.json`` by default), atomically, one JSON object: the
  run's identity fields (its configuration key, its seed), the JSON state fields
  (scores, iteration, random generators' states) and ``"files"``, every payload file
  with its size and SHA-256 (:func:`fxdelay.common.integrity.file_record`);
- only then are the files the new index no longer names deleted.

A kill therefore always leaves the previous index and every file it names. On
resume, :meth:`Checkpoint.read` checks each named file against its record first:
damage raises :class:`~fxdelay.common.integrity.DamagedFileError` naming the file.

Every payload format here is one that cannot run code when read (XGBoost UBJ, npz read
with ``allow_pickle=False``, JSON, torch files read with ``weights_only=True``): the
hashes protect against damage, not against a folder rewritten on purpose with its
hashes (docs/security.md).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fxdelay.common.integrity import DamagedFileError, check_file, file_record
from fxdelay.common.manifest import read_json, to_jsonable, write_json_atomic

#: Version of the index layout (written as ``"format"``; the first layout had none).
FORMAT = 2
INDEX = "progress.json"
_RESERVED = ("files", "format")


def _plain(obj: Any) -> Any:
    """``obj`` as it reads back from JSON (tuples become lists, keys strings), so that an
    identity compares equal to the one written."""
    return json.loads(json.dumps(to_jsonable(obj)))


@dataclass
class Saved:
    """What a checkpoint holds: the identity it was written for and its JSON state."""

    identity: Any
    state: dict[str, Any]


class Checkpoint:
    """The checkpoint of one run, kept in ``folder`` under the index file ``index``.

    ``identity`` (a dict of named fields) is what a checkpoint must have been written
    for to be resumed: the run's configuration key, its seed. :meth:`commit` records
    files and state; :meth:`read` returns what an earlier process committed.
    """

    def __init__(self, folder: Path, identity: dict[str, Any], index: str = INDEX) -> None:
        self.folder = Path(folder)
        self.identity: dict[str, Any] = _plain(identity)
        if any(k in _RESERVED for k in self.identity):
            raise ValueError(f"a checkpoint's identity may not use the names {_RESERVED}")
        self.index = self.folder / index
        self.files: dict[str, dict[str, Any]] = {}

    def path(self, name: str) -> Path:
        return self.folder / name

    def exists(self) -> bool:
        return self.index.exists()

    def read_any(self) -> Saved | None:
        """The checkpoint left in the folder, whatever run it belongs to (None when there
        is none, or when a later layout wrote it), every file it names checked against
        its record. Damage raises :class:`DamagedFileError` naming the file."""
        if not self.index.exists():
            return None
        prog = read_json(self.index)
        if not isinstance(prog, dict) or prog.get("format", 1) > FORMAT:
            return None
        files = prog.get("files")
        if not isinstance(files, dict):
            raise DamagedFileError(self.index, "it is not the checkpoint index fxdelay writes")
        for name, record in files.items():
            try:
                check_file(self.folder / name, record)
            except (KeyError, TypeError, ValueError):
                raise DamagedFileError(self.index, f"its record of {name} is malformed") from None
        self.files = dict(files)
        identity = {k: prog.get(k) for k in self.identity}
        state = {k: v for k, v in prog.items() if k not in self.identity and k not in _RESERVED}
        return Saved(identity, state)

    def read(self) -> dict[str, Any] | None:
        """The state of this run's checkpoint, its files checked; None when there is none,
        or it was written for another identity or in a later layout."""
        if not self.index.exists():
            return None
        prog = read_json(self.index)
        if not isinstance(prog, dict) or any(prog.get(k) != v for k, v in self.identity.items()):
            return None  # another run's: checked before hashing its files
        saved = self.read_any()
        return None if saved is None else saved.state

    def commit(
        self, state: dict[str, Any], written: Iterable[str] = (), drop: Iterable[str] = ()
    ) -> None:
        """Record the files ``written`` (already in the folder) and ``state``; forget and
        then delete the files in ``drop``. The index is written last and atomically."""
        written = list(written)
        for name in written:
            self.files[name] = file_record(self.folder / name)
        stale = [n for n in drop if n in self.files and n not in written]
        for name in stale:
            self.files.pop(name)
        if any(k in _RESERVED or k in self.identity for k in state):
            raise ValueError("a checkpoint's state may not reuse its identity's or reserved names")
        write_json_atomic(
            self.index, {"format": FORMAT, **self.identity, **state, "files": self.files}
        )
        for name in stale:  # only once the index no longer names them
            self.path(name).unlink(missing_ok=True)

    def clear(self) -> None:
        """Delete the index and every file it names (the folder itself stays)."""
        self.index.unlink(missing_ok=True)
        for name in self.files:
            self.path(name).unlink(missing_ok=True)
        self.files = {}


__all__ = ["FORMAT", "INDEX", "Checkpoint", "Saved"]

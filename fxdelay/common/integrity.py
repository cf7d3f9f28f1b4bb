"""Integrity of staged folders: what each file should be, checked before it is trusted.

A stage folder (an expert, a DIDA run, a report) is written under a temporary name and
moved into place whole (:func:`fxdelay.common.manifest.staged_dir`); its
``manifest.json`` is written last and lists every other file with its size and
SHA-256 (:func:`file_records`); a sub-folder that is a finished stage of its own is
listed by its manifest alone. A disk that filled up, a copy that was interrupted or
a file edited by hand then shows up as a mismatch on load (:func:`read_verified`),
named in one sentence, instead of as a traceback from deep inside XGBoost or numpy.

Hashing choice: files up to :data:`FULL_HASH_BYTES` (64 MiB; every model, table and
score file fxdelay writes today is far below) are hashed whole. Larger files (memory
maps, big forests) are checked by their exact size plus the SHA-256 of their first
:data:`PREFIX_HASH_BYTES` (16 MiB): truncation and a damaged head are caught at a
bounded cost, a flipped byte deep inside a huge file is not. The record says which
(``"hashed_bytes"``), so a reader never guesses.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from fxdelay.common.errors import ModelError

FULL_HASH_BYTES = 64 * 2**20
PREFIX_HASH_BYTES = 16 * 2**20
MANIFEST = "manifest.json"
_CHUNK = 2**20


class DamagedFileError(ModelError):
    """A file of a finished stage is missing, unreadable or not what its manifest says.

    ``path`` names the file; ``reason`` says what is wrong with it in a few words.
    A caller that can rebuild the stage does so; one that cannot turns it into one
    sentence (the CLI's exit 2).
    """

    def __init__(self, path: Path, reason: str, hint: str = "") -> None:
        self.path = Path(path)
        self.reason = reason
        self.hint = hint
        super().__init__(f"{self.summary}{'; ' + hint if hint else ''}")

    @property
    def summary(self) -> str:
        """The file and what is wrong with it, in a few words (the start of the sentence)."""
        return f"{self.path} is damaged ({self.reason})"

    def with_hint(self, hint: str) -> DamagedFileError:
        return type(self)(self.path, self.reason, hint)


class UnsafeFileError(DamagedFileError):
    """A file that only pickle could read: an Extra Trees forest or a control DIDA
    checkpoint written by an older fxdelay, or a file crafted to run code on load.

    It is never unpickled. It is a :class:`DamagedFileError` so that every stage treats
    it as one: a stage the command can build is rebuilt from its configuration (one
    line naming the file), otherwise the CLI refuses in one sentence (exit 2).
    See docs/security.md.
    """

    def __init__(self, path: Path, reason: str = "", hint: str = "") -> None:
        super().__init__(
            path,
            reason or "it needs pickle to load, which could run code; fxdelay never unpickles",
            hint,
        )

    @property
    def summary(self) -> str:
        return f"{self.path} is refused ({self.reason})"


#: File endings of the pickle-based formats older fxdelay versions wrote into stage and
#: checkpoint folders; a folder that lists one is refused (:class:`UnsafeFileError`).
PICKLE_SUFFIXES = (".joblib", ".pkl", ".pickle")


def refuse_pickled(folder: Path, names: Iterable[str]) -> None:
    """Raise :class:`UnsafeFileError` for the first of ``names`` (files of ``folder``)
    whose format needs pickle (:data:`PICKLE_SUFFIXES`)."""
    for name in names:
        if name.endswith(PICKLE_SUFFIXES):
            raise UnsafeFileError(Path(folder) / name)


def _sha256(path: Path, limit: int | None) -> str:
    h = hashlib.sha256()
    left = limit
    with open(path, "rb") as fh:
        while left is None or left > 0:
            chunk = fh.read(_CHUNK if left is None else min(_CHUNK, left))
            if not chunk:
                break
            h.update(chunk)
            if left is not None:
                left -= len(chunk)
    return h.hexdigest()


def file_record(path: Path) -> dict[str, Any]:
    """Size and SHA-256 of one file (of its first 16 MiB when it is over 64 MiB)."""
    size = Path(path).stat().st_size
    hashed = size if size <= FULL_HASH_BYTES else PREFIX_HASH_BYTES
    return {"size": size, "sha256": _sha256(path, hashed), "hashed_bytes": hashed}


def _listed(folder: Path) -> list[Path]:
    """Every file of a stage folder except its manifest and hidden entries (locks, temps);
    of a sub-folder holding a manifest of its own (a finished sub-stage), that manifest
    alone: it lists the sub-folder's files with their checksums, so they are not hashed
    again (see :func:`file_records`)."""
    out: list[Path] = []

    def walk(d: Path) -> None:
        for p in sorted(d.iterdir()):
            if p.name.startswith("."):
                continue
            if p.is_dir():
                if p.is_symlink():
                    continue  # as rglob: a linked folder is not descended into
                if (p / MANIFEST).is_file():
                    out.append(p / MANIFEST)
                else:
                    walk(p)
            elif p.is_file() and p != folder / MANIFEST:
                out.append(p)

    walk(folder)
    return out


def file_records(folder: Path) -> dict[str, dict[str, Any]]:
    """``{relative posix path: record}`` for every file in ``folder`` but the manifest.

    A sub-folder with its own ``manifest.json`` (a control sweep's trials and tasks) is
    one record, that manifest's, marked ``"sub_manifest": true``: its files are listed
    with their checksums there and checked when that sub-stage is loaded (or through
    :func:`check_listed`), while a damaged sub-manifest fails this folder's check."""
    folder = Path(folder)
    out = {}
    for p in _listed(folder):
        rec = file_record(p)
        if p.name == MANIFEST:
            rec["sub_manifest"] = True
        out[p.relative_to(folder).as_posix()] = rec
    return out


def check_file(path: Path, record: dict[str, Any]) -> None:
    """Raise :class:`DamagedFileError` unless ``path`` matches its ``record``."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise DamagedFileError(path, "missing") from None
    except OSError as exc:
        raise DamagedFileError(path, f"unreadable: {exc.strerror or exc}") from None
    if size != record["size"]:
        raise DamagedFileError(path, f"{size} bytes where {record['size']} were written")
    try:
        digest = _sha256(path, int(record.get("hashed_bytes", size)))
    except OSError as exc:
        raise DamagedFileError(path, f"unreadable: {exc.strerror or exc}") from None
    if digest != record["sha256"]:
        raise DamagedFileError(path, "its SHA-256 differs from the one written")


def read_manifest(folder: Path) -> dict[str, Any]:
    """The manifest of a finished stage folder, or :class:`DamagedFileError` naming it
    when it is missing, unreadable, not JSON or lists no files."""
    path = Path(folder) / MANIFEST
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DamagedFileError(path, "missing") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DamagedFileError(path, f"unreadable: {exc}") from None
    try:
        man = json.loads(text)
    except json.JSONDecodeError as exc:
        raise DamagedFileError(path, f"not valid JSON at line {exc.lineno}") from None
    if not isinstance(man, dict) or not isinstance(man.get("files"), dict):
        raise DamagedFileError(path, "it lists no files with their checksums")
    return man


def read_verified(folder: Path, kind: str | None = None) -> dict[str, Any]:
    """Read a stage folder's manifest and check every file it lists; return the manifest.

    Raises :class:`DamagedFileError` for the first file (the manifest included) that is
    missing, unreadable or differs in size or hash, and for a manifest of another kind.
    """
    folder = Path(folder)
    man = read_manifest(folder)
    if kind is not None and man.get("kind") != kind:
        raise DamagedFileError(
            folder / MANIFEST, f"it describes a {man.get('kind')!r} stage, not a {kind!r} one"
        )
    for rel, record in man["files"].items():
        try:
            check_file(folder / rel, record)
        except (KeyError, TypeError, ValueError):
            raise DamagedFileError(folder / MANIFEST, f"its record of {rel} is malformed") from None
    return man


def check_listed(folder: Path, man: dict[str, Any], name: str) -> Path:
    """The path of ``name`` in a verified folder; :class:`DamagedFileError` if the
    manifest does not list it (a file that appeared after the stage finished is not
    trusted). A file inside a sub-folder that the manifest lists by its sub-manifest is
    checked against that one: the sub-manifest against its record here, then the
    sub-folder's files against the sub-manifest (:func:`read_verified`)."""
    folder = Path(folder)
    path = folder / name
    files = man.get("files", {})
    if name in files:
        return path
    parts = name.split("/")
    for i in range(len(parts) - 1, 0, -1):
        sub = "/".join(parts[:i])
        record = files.get(f"{sub}/{MANIFEST}")
        if isinstance(record, dict) and record.get("sub_manifest"):
            check_file(folder / sub / MANIFEST, record)
            return check_listed(folder / sub, read_verified(folder / sub), "/".join(parts[i:]))
    raise DamagedFileError(path, "not listed in the stage's manifest")


__all__ = [
    "FULL_HASH_BYTES",
    "PICKLE_SUFFIXES",
    "PREFIX_HASH_BYTES",
    "DamagedFileError",
    "UnsafeFileError",
    "check_file",
    "check_listed",
    "file_record",
    "file_records",
    "read_manifest",
    "read_verified",
    "refuse_pickled",
]

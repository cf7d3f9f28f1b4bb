"""Run manifests: what a run used (config, data range, seed, versions), saved beside its outputs."""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
import os
import platform
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path
from typing import Any

import fxdelay

_PACKAGES = (
    "numpy",
    "pandas",
    "pyarrow",
    "xgboost-cpu",
    "xgboost",
    "scikit-learn",
    "gymnasium",
    "mujoco",  # MuJoCo tasks' returns are chaotic in the simulator's last bits (docs/control.md)
    "torch",
    "stable-baselines3",
    "sb3-contrib",
    "matplotlib",
)


def library_versions() -> dict[str, str]:
    """Versions of fxdelay, Python and the libraries whose numerics shape a result."""
    out = {"fxdelay": fxdelay.__version__, "python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def to_jsonable(obj: Any) -> Any:
    """Dataclasses, enums, paths and numpy scalars to plain JSON values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: to_jsonable(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if hasattr(obj, "item") and callable(obj.item):  # numpy scalar
        return obj.item()
    return obj


def config_hash(config: Any) -> str:
    """A short stable digest of a config, used to name and check cached models."""
    text = json.dumps(to_jsonable(config), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_json_atomic(path: Path, payload: Any) -> None:
    """Write JSON via a temporary file and rename, so a reader never sees half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(fd, 0o666 & ~_umask())  # mkstemp's 0600 would hide it from other users
        with os.fdopen(fd, "w") as fh:
            json.dump(to_jsonable(payload), fh, indent=2, sort_keys=True)
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: Path, body: bytes, suffix: str = ".part") -> Path:
    """Write ``body`` to ``path`` via a temporary file and rename, creating the folder:
    a downloaded file in the cache is always whole, so a killed download never
    leaves a truncated file that a later run would reuse. Unlike
    :func:`write_json_atomic` it keeps mkstemp's mode, as the downloaders always did."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(body)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_manifest(folder: Path, *, kind: str, config: Any, **extra: Any) -> Path:
    """Write ``manifest.json`` into ``folder``: kind, config, its hash, versions, time, extras,
    and every other file of the folder with its size and SHA-256, a sub-folder with a
    manifest of its own by that manifest (:func:`fxdelay.common.integrity.file_records`). Write it last: a stage is finished
    only when its manifest says so, and a loader checks the files against it."""
    from fxdelay.common.integrity import file_records

    payload = {
        "kind": kind,
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "config": to_jsonable(config),
        "config_hash": config_hash(config),
        "versions": library_versions(),
        **extra,
        "files": file_records(folder),
    }
    path = folder / "manifest.json"
    write_json_atomic(path, payload)
    return path


def read_json(path: Path) -> Any:
    """Read a JSON file; a missing, unreadable or invalid one raises
    :class:`~fxdelay.common.integrity.DamagedFileError` naming it."""
    from fxdelay.common.integrity import DamagedFileError

    path = Path(path)
    try:
        with open(path) as fh:
            return json.load(fh)
    except FileNotFoundError:
        raise DamagedFileError(path, "missing") from None
    except json.JSONDecodeError as exc:
        raise DamagedFileError(path, f"not valid JSON at line {exc.lineno}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise DamagedFileError(path, f"unreadable: {exc}") from None


@contextmanager
def staged_dir(final: Path) -> Iterator[Path]:
    """Build a folder under a temporary name and move it into place only when the block
    succeeds: a reader sees the old folder or the new one, never half of either.

    An old folder is first renamed aside (one atomic rename), the new one renamed into
    place, and only then is the old one deleted: a kill at any instant leaves either
    the old folder, the new one, or none (which reads as "not built"), plus hidden
    leftovers that the stage's lock cleans (:func:`fxdelay.common.lock.stage_lock`).
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}."))
    try:
        os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp's 0700 would hide it from other users
        yield tmp
        old = None
        if final.exists():
            old = Path(tempfile.mkdtemp(dir=final.parent, prefix=f".{final.name}.old-"))
            os.replace(final, old / final.name)
        os.replace(tmp, final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

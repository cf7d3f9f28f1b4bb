"""Load a cached stage if it is whole, rebuild it from its config if it is not.

Every cached stage (an expert, a DIDA run, ...) follows the same steps, so they live
here once: take the stage's lock (a second process waits and says so), check the
folder's files against its manifest, load it, and on any damage print one line
naming the damaged file and rebuild. A stage that cannot be rebuilt by the current
command turns the damage into one sentence with a hint (the CLI exits 2).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

from fxdelay.common.integrity import DamagedFileError, read_verified
from fxdelay.common.lock import stage_lock

T = TypeVar("T")


def load_or_build(
    folder: Path,
    *,
    what: str,
    load: Callable[[Path, dict[str, Any]], T],
    build: Callable[[], T] | None,
    say: Callable[[str], None],
    hint: str = "",
    missing: Callable[[], T] | None = None,
    rebuild: bool = False,
) -> T:
    """The stage in ``folder``: loaded when whole, else built by ``build()``.

    ``load(folder, manifest)`` gets a manifest whose files all matched their checksums
    and must raise :class:`DamagedFileError` for anything else it finds wrong.
    ``build`` is None where the current command cannot build the stage: damage then
    raises :class:`DamagedFileError` with ``hint``, and a missing stage calls
    ``missing()`` (which raises the caller's own error). With ``rebuild`` the stage is
    built under the lock whatever the folder holds (``--force``); it needs ``build``.
    """
    folder = Path(folder)
    if rebuild and build is None:
        raise ValueError(f"cannot rebuild {what}: no builder given")
    with stage_lock(folder, say):
        if rebuild and build is not None:
            return build()
        if folder.exists():
            try:
                return load(folder, read_verified(folder))
            except DamagedFileError as err:
                if build is None:
                    raise err.with_hint(hint) from None
                say(f"{err.summary}: rebuilding {what} from its configuration")
        elif build is None:
            if missing is None:
                raise DamagedFileError(folder, "missing", hint)
            return missing()
        return build()


__all__ = ["load_or_build"]

"""Where and from what a measurement was made: the machine, its load, the code's commit.

A timing means little without the machine it ran on and what else was running there,
and a published number needs the command and the commit that made it. Benchmarks,
studies and the timed README commands all record the same facts through
:func:`provenance`, so every file under ``docs/results/`` says the same things the same
way.
"""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from fxdelay.common.manifest import library_versions

_REPO = Path(__file__).resolve().parents[2]


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _memory_gb() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 1e6, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


def machine_facts() -> dict[str, Any]:
    """Cores, CPU, memory, the 1/5/15-minute load averages now, OS and library versions."""
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {
        "cores": os.cpu_count(),
        "cpu": _cpu_model(),
        "memory_gb": _memory_gb(),
        "load_average_1_5_15": load,
        "platform": platform.platform(),
        "versions": library_versions(),
    }


def git_commit(repo: Path = _REPO) -> str | None:
    """The checked-out commit, with ``+dirty`` when tracked files differ from it."""
    try:
        sha = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return sha + ("+dirty" if dirty else "")


def provenance(command: list[str] | str | None = None) -> dict[str, Any]:
    """The facts every committed result carries: command, commit, time and machine.

    ``command`` defaults to this process's own command line."""
    if command is None:
        script = os.path.relpath(sys.argv[0], _REPO) if sys.argv and sys.argv[0] else "-c"
        command = ["python", script, *sys.argv[1:]]
    if not isinstance(command, str):
        command = shlex.join(command)
    return {
        "command": command,
        "commit": git_commit(),
        "measured_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "machine": machine_facts(),
    }

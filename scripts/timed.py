"""Time a README command and commit what it measured: ``python scripts/timed.py NAME -- CMD``.

The README's "how long it takes" comes from ``docs/results/timing/NAME.json``, written by
this script, never typed: the wall time, the CPU time of the command and its children,
its exit status and its last output line, beside the command, the commit and the
machine's facts (cores, load average before and after, versions). The command runs in
a shell, with its output passed through to this terminal and kept in ``NAME.log`` under
``reports/timing/``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

from fxdelay.common.machine import machine_facts, provenance
from fxdelay.common.manifest import write_json_atomic

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("name", help="the timing file's name (docs/results/timing/NAME.json)")
    ap.add_argument("command", nargs=argparse.REMAINDER, help="-- then the shell command")
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "timing", help="folder")
    a = ap.parse_args()
    cmd = a.command[1:] if a.command[:1] == ["--"] else a.command
    if not cmd:
        ap.error("give the command after --")
    shell = " ".join(cmd)
    log = ROOT / "reports" / "timing" / f"{a.name}.log"
    log.parent.mkdir(parents=True, exist_ok=True)
    before = machine_facts()["load_average_1_5_15"]
    t0 = time.perf_counter()
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    last = ""
    with log.open("w") as fh:
        proc = subprocess.Popen(
            shell,
            shell=True,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=os.environ,
        )
        for line in proc.stdout:
            sys.stdout.write(line)
            fh.write(line)
            if line.strip():
                last = line.strip()
        status = proc.wait()
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    payload = provenance(shell)
    payload["figures"] = {
        "wall_s": wall,
        "cpu_s": cpu,
        "exit_status": status,
        "last_line": last,
        "load_average_before": before,
    }
    write_json_atomic(a.out / f"{a.name}.json", payload)
    print(
        f"{a.name}: {wall:.0f} s wall, {cpu:.0f} CPU-s, exit {status} -> {a.out / (a.name + '.json')}"
    )
    return status


if __name__ == "__main__":
    raise SystemExit(main())

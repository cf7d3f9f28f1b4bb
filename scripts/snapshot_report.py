"""Commit a finished report as the notebook's input: ``python scripts/snapshot_report.py``.

``notebooks/analysis.ipynb`` is committed *executed*, so a reader on the web sees its
tables and figures; its input must then be in the repository too, or nobody (and no
test) could check that the committed outputs are what the current code gives. This
copies the files of ``reports/<year>/`` that :func:`fxdelay.reports.load_report` and
the notebook read (statistics, daily returns, DIDA's validation curve, decomposition,
and the per-minute positions of the first seeds' expert, naive expert and DIDA, cut to
the ``position`` column) into ``docs/results/report_<year>/``, with a manifest written
last that keeps the run's own config, seeds and versions and adds the command and
commit of the snapshot. Then it executes the notebook on the snapshot and writes it back
with its outputs (``--no-notebook`` skips that).
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pandas as pd

from fxdelay.common.integrity import read_verified
from fxdelay.common.machine import provenance
from fxdelay.common.manifest import write_manifest

ROOT = Path(__file__).resolve().parents[1]
FILES = ("stats.csv", "stats.json", "daily_returns.csv", "dida_validation.csv", "decomposition.csv")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--report", type=Path, default=ROOT / "reports" / "2019", help="a finished report folder"
    )
    ap.add_argument("--out", type=Path, default=None, help="default docs/results/report_<year>")
    ap.add_argument("--seeds", type=int, default=2, help="seeds whose minutes are kept")
    ap.add_argument("--no-notebook", action="store_true", help="do not execute the notebook")
    a = ap.parse_args()
    man = read_verified(a.report, kind="year-report")
    out = a.out or ROOT / "docs" / "results" / f"report_{man['year']}"
    if out.exists():
        shutil.rmtree(out)
    (out / "minutes").mkdir(parents=True)
    for name in FILES:
        if (a.report / name).exists():
            shutil.copy2(a.report / name, out / name)
    for seed in man["seeds"][: a.seeds]:
        for kind in ("expert", "naive", "dida"):
            m = pd.read_parquet(
                a.report / "minutes" / f"{kind}_seed{seed}.parquet", columns=["position"]
            )
            m.to_parquet(out / "minutes" / f"{kind}_seed{seed}.parquet", compression="zstd")
    extras = {
        k: v
        for k, v in man.items()
        if k not in ("kind", "config", "config_hash", "versions", "files", "created_utc")
    }
    write_manifest(
        out,
        kind="year-report",
        config=man["config"],
        **extras,
        snapshot_of={"created_utc": man["created_utc"], "versions": man["versions"]},
        snapshot=provenance(),
    )
    print(f"wrote {out}")
    if not a.no_notebook:
        execute_notebook()
    return 0


def execute_notebook(path: Path = ROOT / "notebooks" / "analysis.ipynb") -> None:
    """Run the notebook on its committed default input and save it with its outputs."""
    import os

    import nbformat
    from nbclient import NotebookClient

    os.environ.pop("FXDELAY_REPORT", None)
    nb = nbformat.read(path, as_version=4)
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()
    nbformat.write(nb, path)
    print(f"executed {path} ({path.stat().st_size / 1e3:.0f} kB)")


if __name__ == "__main__":
    raise SystemExit(main())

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
with its outputs (``--no-notebook`` skips that), and renders the top of the report's
``report.html`` to ``docs/img/report.png`` with headless Chromium when it is installed
(``apt-get install chromium``; ``--no-screenshot`` skips it), the README's picture.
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


def _write_small(frame: pd.DataFrame, path: Path) -> None:
    """Parquet with the minute index delta-encoded: 14 kB where plain zstd takes 1.3 MB."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame)
    enc = {c: "DELTA_BINARY_PACKED" for c in frame.index.names if c is not None}
    pq.write_table(table, path, compression="zstd", use_dictionary=False, column_encoding=enc)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--report", type=Path, default=ROOT / "reports" / "2019", help="a finished report folder"
    )
    ap.add_argument("--out", type=Path, default=None, help="default docs/results/report_<year>")
    ap.add_argument("--seeds", type=int, default=2, help="seeds whose minutes are kept")
    ap.add_argument("--no-notebook", action="store_true", help="do not execute the notebook")
    ap.add_argument(
        "--no-screenshot", action="store_true", help="do not render docs/img/report.png"
    )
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
            name = f"{kind}_seed{seed}.parquet"
            m = pd.read_parquet(a.report / "minutes" / name, columns=["position"])
            _write_small(m, out / "minutes" / name)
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
    if not a.no_screenshot:
        screenshot(a.report / "report.html", ROOT / "docs" / "img" / "report.png")
    return 0


def screenshot(html: Path, png: Path, width: int = 1000, height: int = 1250) -> None:
    """The first screen of the report, as a browser shows it, scaled to 800 px wide."""
    import subprocess
    import tempfile

    from PIL import Image

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        print("no chromium: docs/img/report.png not rendered (apt-get install chromium)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        raw = Path(tmp) / "shot.png"
        subprocess.run(
            [browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             f"--window-size={width},{height}", f"--screenshot={raw}", html.resolve().as_uri()],
            check=True, capture_output=True,
        )  # fmt: skip
        img = Image.open(raw).convert("RGB")
        img = img.resize((800, round(img.height * 800 / img.width)), Image.LANCZOS)
        png.parent.mkdir(parents=True, exist_ok=True)
        img.quantize(colors=256, method=Image.Quantize.MEDIANCUT).save(png, optimize=True)
    print(f"rendered {png} ({png.stat().st_size / 1e3:.0f} kB)")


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

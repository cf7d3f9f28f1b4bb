"""notebooks/analysis.ipynb is committed executed on the committed snapshot of the default
run (docs/results/report_2019/); executing it again with the current code must give the
same outputs (tables and printed lines exactly; each figure still drawn)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "notebooks" / "analysis.ipynb"
SNAPSHOT = ROOT / "docs" / "results" / "report_2019"


def _outputs(nb) -> list[list[tuple]]:
    """Per code cell, what it showed: text exactly, a figure as a marker."""
    cells = []
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        shown = []
        for o in c.get("outputs", []):
            if o["output_type"] == "stream":
                # the kernel cuts printed text into stream messages as its timing falls
                # (one chunk on a quiet machine, two under load): compare the text, so
                # consecutive chunks of one stream are joined
                if shown and shown[-1][0] == "stream" and shown[-1][1] == o["name"]:
                    shown[-1] = ("stream", o["name"], shown[-1][2] + o["text"])
                else:
                    shown.append(("stream", o["name"], o["text"]))
            elif o["output_type"] in ("execute_result", "display_data"):
                data = o["data"]
                if "image/png" in data:
                    shown.append(("image",))
                else:
                    shown.append(("data", data.get("text/html", data.get("text/plain"))))
            elif o["output_type"] == "error":
                shown.append(("error", o["ename"], o["evalue"]))
        cells.append(shown)
    return cells


def test_committed_notebook_outputs_are_what_the_code_gives():
    nbformat = pytest.importorskip("nbformat")
    from nbclient import NotebookClient

    assert (SNAPSHOT / "manifest.json").is_file(), "docs/results/report_2019 is missing"
    committed = nbformat.read(NOTEBOOK, as_version=4)
    want = _outputs(committed)
    assert any(("image",) in cell for cell in want), "the committed notebook has no figure"
    assert all(not any(o[0] == "error" for o in cell) for cell in want)
    nb = nbformat.read(NOTEBOOK, as_version=4)
    env = os.environ.pop("FXDELAY_REPORT", None)  # the committed default: the snapshot
    try:
        NotebookClient(
            nb,
            timeout=600,
            kernel_name="python3",
            resources={"metadata": {"path": str(NOTEBOOK.parent)}},
        ).execute()
    finally:
        if env is not None:
            os.environ["FXDELAY_REPORT"] = env
    got = _outputs(nb)
    for i, (g, w) in enumerate(zip(got, want, strict=True)):
        assert g == w, f"code cell {i}: the committed outputs differ from what the code gives now"

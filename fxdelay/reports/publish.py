"""Render every published number from the committed results: ``python -m fxdelay.reports.publish``.

README.md and every ``docs/**/*.md`` may hold marked blocks::

    <!-- publish:trading.decomposition -->
    ... (written by this command; never edit by hand) ...
    <!-- /publish -->

Each name is one renderer in :data:`BLOCKS` (one function in
:mod:`fxdelay.reports.blocks` plus one registry line here). A renderer reads only the
files under ``docs/results/`` (each study's CSV/JSON, with its manifest, command and
commit beside it) and returns the block's Markdown (``data.symbols`` alone renders a
registry, the symbol table, whose one home is the code). So a number in a block is a number
in a committed file, and the tests (``tests/test_publish.py``) fail when a block
differs from what this command renders: a number typed by hand into a block, or a
results file changed without publishing, is a failing test.

``--check`` writes nothing and exits 1 naming every stale block; without it the
documents are rewritten in place (only the blocks' contents change).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import pandas as pd

from fxdelay.common.errors import ConfigError
from fxdelay.reports import blocks

REPO = Path(__file__).resolve().parents[2]
# A marker counts only alone at the start of a line, indented or not (one quoted inside a
# sentence does not).
BLOCK = re.compile(
    r"^(?P<open>[ \t]*<!-- publish:(?P<name>[A-Za-z0-9_.-]+) -->\n)(?P<body>.*?)^(?P<close>[ \t]*<!-- /publish -->)",
    re.S | re.M,
)
OPEN = re.compile(r"^[ \t]*<!-- publish:(\S*) -->", re.M)


class PublishError(ConfigError):
    """A document or a results file the command cannot use: one sentence naming it."""


@dataclass
class Results:
    """Read access to the committed results (``docs/results/`` by default), cached."""

    root: Path
    _cache: dict = field(default_factory=dict, repr=False)

    def path(self, rel: str) -> Path:
        p = self.root / rel
        if not p.is_file():
            raise PublishError(f"{p} is missing: the block that needs it cannot be rendered")
        return p

    def csv(self, rel: str) -> pd.DataFrame:
        if rel not in self._cache:
            self._cache[rel] = pd.read_csv(self.path(rel))
        return self._cache[rel].copy()

    def json(self, rel: str):
        if rel not in self._cache:
            self._cache[rel] = json.loads(self.path(rel).read_text())
        return self._cache[rel]

    def glob(self, pattern: str) -> list[Path]:
        return sorted(self.root.glob(pattern))

    def exists(self, rel: str) -> bool:
        return (self.root / rel).is_file()


Renderer = Callable[[Results], str]

# One line per published block: its name in the documents and the function that renders it.
BLOCKS: dict[str, Renderer] = {
    "timing.commands": blocks.timing_commands,
    "data.symbols": blocks.data_symbols,
    "trading.headline": blocks.trading_headline,
    "trading.decomposition": blocks.trading_decomposition,
    "trading.findings": blocks.trading_findings,
    "trading.latency": blocks.trading_latency,
    "trading.spreads": blocks.trading_spreads,
    "fqi_search.findings": blocks.fqi_search_findings,
    "control.headline": blocks.control_headline,
    "control.table": blocks.control_table,
    "control.findings": blocks.control_findings,
    "control.throughput": blocks.control_throughput,
    "control.minibatch": blocks.control_minibatch,
    "control.sac_speed": blocks.control_sac_speed,
    "control.coverage": blocks.control_coverage,
    "control.comparison": blocks.control_comparison,
    "control.reach": blocks.control_reach,
    "control.delays": blocks.control_delays,
    "control.variants": blocks.control_variants,
    "control.variants_summary": blocks.control_variants_summary,
    "control.variants_seeds": blocks.control_variants_seeds,
    "control.expert_speed": blocks.control_expert_speed,
    "control.hc_diagnostics": blocks.control_hc_diagnostics,
    "control.comparison_summary": blocks.control_comparison_summary,
    "control.references": blocks.control_references,
    "bench.summary": blocks.bench_summary,
    "imitators.cost": blocks.imitators_cost,
    "learning.headline": blocks.learning_headline,
    "learning.worlds": blocks.learning_worlds,
    "fill_models.errors": blocks.fill_models_errors,
    "fill_models.coefficients": blocks.fill_models_coefficients,
    "fill_models.two_days": blocks.fill_models_two_days,
    "fill_models.latency": blocks.fill_models_latency,
    "pairs.table": blocks.pairs_table,
}


def documents(repo: Path = REPO) -> list[Path]:
    """README.md and every Markdown file under docs/ (results READMEs included)."""
    return [repo / "README.md", *sorted((repo / "docs").rglob("*.md"))]


def render(text: str, results: Results, where: str = "document") -> str:
    """``text`` with every marked block rendered anew."""
    opened = OPEN.findall(text)
    found = BLOCK.findall(text)
    if len(opened) != len(found):
        raise PublishError(
            f"{where}: a '<!-- publish:NAME -->' block is not closed by '<!-- /publish -->'"
        )
    for name in opened:
        if name not in BLOCKS:
            raise PublishError(
                f"{where}: unknown block {name!r} (known: {', '.join(sorted(BLOCKS))})"
            )

    @cache
    def body(name: str) -> str:
        return BLOCKS[name](results).strip("\n") + "\n"

    return BLOCK.sub(lambda m: m["open"] + body(m["name"]) + m["close"], text)


def stale_blocks(repo: Path = REPO, results_dir: Path | None = None) -> list[str]:
    """``path: block`` for every block whose text differs from what would be rendered."""
    results = Results(results_dir or repo / "docs" / "results")
    out = []
    for doc in documents(repo):
        text = doc.read_text()
        new = render(text, results, str(doc))
        if new == text:
            continue
        old_bodies = {m["name"]: m["body"] for m in BLOCK.finditer(text)}
        for m in BLOCK.finditer(new):
            if old_bodies.get(m["name"]) != m["body"]:
                out.append(f"{doc.relative_to(repo)}: {m['name']}")
    return out


def publish(repo: Path = REPO, results_dir: Path | None = None) -> list[Path]:
    """Rewrite every document's blocks; returns the documents that changed."""
    results = Results(results_dir or repo / "docs" / "results")
    changed = []
    for doc in documents(repo):
        text = doc.read_text()
        new = render(text, results, str(doc))
        if new != text:
            doc.write_text(new)
            changed.append(doc)
    return changed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m fxdelay.reports.publish", description=__doc__.splitlines()[0]
    )
    ap.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 naming every stale block"
    )
    ap.add_argument(
        "--results", type=Path, default=None, help="results folder (default docs/results)"
    )
    ap.add_argument("--list", action="store_true", help="list the block names and exit")
    a = ap.parse_args(argv)
    if a.list:
        print("\n".join(sorted(BLOCKS)))
        return 0
    try:
        if a.check:
            stale = stale_blocks(REPO, a.results)
            for s in stale:
                print(f"stale: {s}")
            print(
                "every published block is up to date"
                if not stale
                else f"{len(stale)} stale block(s): run python -m fxdelay.reports.publish"
            )
            return 1 if stale else 0
        for doc in publish(REPO, a.results):
            print(f"rewrote {doc.relative_to(REPO)}")
    except PublishError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

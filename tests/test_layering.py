"""The package's floors: no module imports from a floor above its own.

The floors, lowest first (a module may import from its own floor's package and from
any floor below; never from above, nor from another package of its own floor):

0. ``common`` (and the package root, which holds only the version): errors, manifests,
   integrity, locks, figure style. Imports nothing of fxdelay's above it.
1. ``data`` (the store) and ``runners`` (how a grid of jobs runs, in process or on
   Ray: it knows jobs, not what they compute, so both sides can use it).
2. ``market``: minute grids, fill models, the delayed market.
3. ``backtest``: the accounting, statistics and intervals.
4. ``learning`` (trading: FQI, DIDA, imitators) and, beside it, ``control`` (the
   control side: it uses ``common`` and ``runners``, never the trading floors'
   learning, and learning never uses it).
5. ``pipeline``: the stage cache (markets, experts, DIDA runs) and ``RunConfig``.
6. ``studies``: what is done with the cache; each returns data and a report section.
7. ``reports``: drawing and the HTML page, from sections.
8. ``cli``: parse, call, print.
9. ``__main__``: ``python -m fxdelay``, the entry point.

Every import counts, including those inside functions and under ``TYPE_CHECKING``: a
lazy upward import is still an upward arrow.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "fxdelay"

FLOORS: dict[str, int] = {
    "__init__": 0,
    "common": 0,
    "data": 1,
    "runners": 1,
    "market": 2,
    "backtest": 3,
    "learning": 4,
    "control": 4,
    "pipeline": 5,
    "studies": 6,
    "reports": 7,
    "cli": 8,
    "__main__": 9,
}


def _unit(parts: tuple[str, ...]) -> str:
    """The floor unit of a module path below ``fxdelay`` (its package, or the module)."""
    if not parts:
        return "__init__"
    return parts[0].removesuffix(".py")


def _imports(path: Path, root: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every fxdelay import in ``path`` (below ``root``)."""
    package = path.relative_to(root.parent).parts[:-1]  # the module's package
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "fxdelay"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = package[: len(package) - node.level + 1]
                mod = ".".join([*base, *([node.module] if node.module else [])])
            else:
                mod = node.module or ""
            if mod.split(".")[0] == "fxdelay":
                out.append((node.lineno, mod))
    return out


def violations(root: Path = PACKAGE) -> list[str]:
    bad = []
    for path in sorted(root.rglob("*.py")):
        unit = _unit(path.relative_to(root).parts)
        assert unit in FLOORS, f"{path}: {unit!r} has no floor in tests/test_layering.py"
        for line, mod in _imports(path, root):
            target = _unit(tuple(mod.split(".")[1:2]))
            if target == unit:
                continue
            assert target in FLOORS, f"{path}:{line} imports {mod}, which has no floor"
            upward = FLOORS[target] > FLOORS[unit]
            beside = FLOORS[target] == FLOORS[unit] and target != "__init__"
            if upward or beside:
                where = "above" if upward else "beside"
                bad.append(
                    f"{path.relative_to(root.parent)}:{line} ({unit}, floor {FLOORS[unit]}) "
                    f"imports {mod} ({target}, floor {FLOORS[target]}, {where} it)"
                )
    return bad


def test_no_module_imports_from_a_floor_above_it():
    bad = violations()
    assert not bad, "upward imports:\n" + "\n".join(bad)


def test_the_check_catches_an_upward_import(tmp_path):
    """The walker is not blind: a market module importing reports (even lazily, inside
    a function), a relative import from cli, and learning importing control all fail."""
    pkg = tmp_path / "fxdelay"
    for sub in ("market", "reports", "cli", "learning", "control", "common"):
        (pkg / sub).mkdir(parents=True)
        (pkg / sub / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "market" / "bad.py").write_text(
        "def f():\n    from fxdelay.reports.year import write_year_report\n"
    )
    (pkg / "market" / "rel.py").write_text("from ..cli import main\n")
    (pkg / "learning" / "side.py").write_text("import fxdelay.control.dida\n")
    (pkg / "market" / "ok.py").write_text("from fxdelay.common import errors\nfrom . import bad\n")
    found = violations(pkg)
    assert len(found) == 3, found
    assert any("market/bad.py:2" in v and "reports" in v and "above" in v for v in found)
    assert any("market/rel.py:1" in v and "fxdelay.cli" in v for v in found)
    assert any("learning/side.py:1" in v and "beside" in v for v in found)

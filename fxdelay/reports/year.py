"""Write ``reports/<year>/`` from a year report's sections, and read it back for notebooks.

The page is a list of :class:`~fxdelay.studies.section.Section` objects (see
:data:`fxdelay.studies.report.SECTIONS`): for each, in order, its data files are
written, its figures drawn (``fxdelay.reports.figures``) and its Jinja2 body rendered
into the page template (``templates/year.html.j2``); its payload entries go into
``stats.json``. Nothing here computes a number or reads a model.

Everything is written into a temporary folder and moved into place at the end, under
the folder's lock, so an interrupted run never leaves half a report and two runs
writing the same report take turns (the second says it waits). The manifest lists
every file with its size and SHA-256, as a model folder's does.
"""

from __future__ import annotations

import base64
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jinja2
import pandas as pd
from markupsafe import Markup, escape

from fxdelay.backtest.stats import RENAMED_SCORES
from fxdelay.common.errors import ConfigError
from fxdelay.common.lock import stage_lock
from fxdelay.common.manifest import read_json, staged_dir, write_json_atomic, write_manifest
from fxdelay.reports.figures import draw
from fxdelay.studies.section import DataFile, Section

_ENV = jinja2.Environment(
    loader=jinja2.FileSystemLoader(Path(__file__).with_name("templates")),
    autoescape=True,
    undefined=jinja2.StrictUndefined,
    keep_trailing_newline=True,
)


def _write(tmp: Path, f: DataFile) -> None:
    path = tmp / f.name
    path.parent.mkdir(parents=True, exist_ok=True)
    if f.format == "parquet":
        f.frame.to_parquet(path, index=True)
    else:
        f.frame.to_csv(path, index=f.index)


def _helpers(folder: Path) -> dict[str, Callable[..., Markup]]:
    """What a section's body can call (see :mod:`fxdelay.studies.section`)."""

    def table(frame: pd.DataFrame, fmt: str | None = None, index: bool = True) -> Markup:
        ff = (lambda x: fmt.format(x)) if fmt else None
        return Markup(frame.to_html(index=index, float_format=ff))

    def img(file: str) -> Markup:
        path = folder / file
        data = base64.b64encode(path.read_bytes()).decode()
        return Markup(f'<img src="data:image/png;base64,{data}" alt="{escape(path.stem)}">')

    def grid(*files: str) -> Markup:
        return Markup("<div class='grid'>" + "\n".join(img(f) for f in files) + "</div>")

    def figures(pairs: Sequence[tuple[str, str]]) -> Markup:
        cells = [
            f"<figure>{img(file)}<figcaption>{escape(caption)}</figcaption></figure>"
            for caption, file in pairs
        ]
        return Markup("<div class='grid'>" + "\n".join(cells) + "</div>")

    return {"table": table, "img": img, "grid": grid, "figures": figures}


def render_section(section: Section, folder: Path) -> Markup:
    """A section's body as HTML, its figures read from ``folder`` (already drawn)."""
    helpers = _helpers(folder)
    clash = sorted(set(helpers) & set(section.context))
    if clash:
        raise ConfigError(
            f"section {section.title!r}: context names {', '.join(clash)} are the page's "
            "helpers; rename them"
        )
    body = _ENV.from_string(section.body)
    return Markup(body.render(**helpers, **section.context))


def write_year_report(
    sections: Sequence[Section],
    out: str | Path,
    *,
    command: str = "",
    title: str | None = None,
    say: Callable[[str], None] | None = None,
    kind: str = "year-report",
) -> Path:
    """Write the report folder of ``sections`` to ``out`` (replacing it whole).

    The manifest records the sections' ``manifest`` entries (one of them the
    ``config``), every file, the versions and ``command``, under ``kind`` (another
    page, e.g. the cross-pair table's ``pairs-report``, is the same machinery). The
    page's title is ``title``, or its first top-level heading.
    """
    out = Path(out)
    fields: dict[str, Any] = {}
    for section in sections:
        fields.update(section.manifest)
    if "config" not in fields:
        raise ConfigError("a report needs a section that records its configuration")
    config = fields.pop("config")
    if title is None:
        title = next((s.title for s in sections if s.level == 1), "fxdelay report")
    with stage_lock(out, say), staged_dir(out) as tmp:
        payload: dict[str, Any] = {}
        for section in sections:
            for f in section.files:
                _write(tmp, f)
            for fig in section.figures:
                draw(fig, tmp / fig.file)
            payload.update(section.payload)
        write_json_atomic(tmp / "stats.json", payload)
        man = read_json(write_manifest(tmp, kind=kind, config=config, **fields, command=command))
        parts = [
            {"title": s.title, "level": s.level, "html": render_section(s, tmp)} for s in sections
        ]
        page = _ENV.get_template("year.html.j2").render(title=title, sections=parts, manifest=man)
        (tmp / "report.html").write_text(page)
    return out


@dataclass
class LoadedReport:
    """A finished ``reports/<year>/`` folder, as the notebooks read it."""

    folder: Path
    manifest: dict
    stats: pd.DataFrame
    daily: pd.DataFrame
    dida_validation: pd.DataFrame

    def minutes(self, policy: str) -> pd.DataFrame:
        return pd.read_parquet(self.folder / "minutes" / f"{policy}.parquet")

    @property
    def policies(self) -> list[str]:
        return sorted(p.stem for p in (self.folder / "minutes").glob("*.parquet"))

    @property
    def latency(self) -> pd.DataFrame | None:
        p = self.folder / "latency.csv"
        return pd.read_csv(p) if p.exists() else None

    @property
    def stats_json(self) -> dict:
        return read_json(self.folder / "stats.json")

    @property
    def decomposition(self) -> pd.DataFrame | None:
        """Per-seed returns and decomposition terms with intervals (as written)."""
        p = self.folder / "decomposition.csv"
        return pd.read_csv(p, dtype=str) if p.exists() else None

    @property
    def spreads(self) -> pd.DataFrame | None:
        p = self.folder / "spreads.csv"
        return pd.read_csv(p) if p.exists() else None


def load_report(folder: str | Path) -> LoadedReport:
    """A finished report folder, its files checked against its manifest first."""
    from fxdelay.common.errors import DataError
    from fxdelay.common.integrity import DamagedFileError, read_verified

    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder} holds no fxdelay report (run `fxdelay backtest --year ...`)")
    try:
        man = read_verified(folder, kind="year-report")
    except DamagedFileError as err:
        raise err.with_hint(
            "run the `fxdelay backtest` that wrote it again to rewrite the report"
        ) from None
    daily = pd.read_csv(folder / "daily_returns.csv", index_col=0, parse_dates=True)
    return LoadedReport(
        folder,
        man,
        pd.read_csv(folder / "stats.csv", index_col=0),
        daily,
        pd.read_csv(folder / "dida_validation.csv").rename(columns=RENAMED_SCORES),
    )


__all__ = ["LoadedReport", "load_report", "render_section", "write_year_report"]

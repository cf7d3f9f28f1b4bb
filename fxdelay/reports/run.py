"""Write ``reports/<year>/`` for a backtested year, and read it back for notebooks.

Everything is written into a temporary folder and moved into place at the end, under
the folder's lock, so an interrupted run never leaves half a report and two runs
writing the same report take turns (the second says it waits). The manifest lists
every file with its size and SHA-256, as a model folder's does.
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd

from fxdelay.backtest.engine import rollout
from fxdelay.common.errors import ModelError
from fxdelay.common.lock import stage_lock
from fxdelay.common.manifest import read_json, staged_dir, write_json_atomic, write_manifest
from fxdelay.reports.heatmap import plot_policy_heatmap
from fxdelay.reports.plots import plot_equity, plot_iteration_scores, plot_latency

if TYPE_CHECKING:
    from fxdelay.pipeline import Pipeline, YearResults

STAT_COLUMNS = [
    "Return [%]",
    "Return (Ann.) [%]",
    "Sharpe Ratio (daily, ann.)",
    "Sortino Ratio (daily, ann.)",
    "Max. Drawdown [%]",
    "Max. Drawdown Duration",
    "Costs [%]",
    "# Trades",
    "Trades per Day",
    "Turnover per Day [x notional]",
    "Win Rate [%]",
    "Avg. Holding [min]",
    "Exposure Time [%]",
    "Long Time [%]",
    "Short Time [%]",
]


def heatmap_iterations(total: int, selected: int) -> list[int]:
    """The paper's panels: the selected iteration, and iterations 1, 5 and the last (30)."""
    return sorted({k for k in (1, 5, total, selected) if 1 <= k <= total})


def _heatmaps(pipe: Pipeline, yr: YearResults, folder: Path) -> list[tuple[str, Path]]:
    cfg = yr.config
    out: list[tuple[str, Path]] = []
    start = cfg.market.session_start_min
    n_pending = cfg.market.n_pending
    train = pipe.market(cfg.train_years)
    for seed, expert in yr.experts.items():
        run = yr.runs[seed]
        for label, market in ((str(yr.year), yr.market), ("train", train)):
            acts, _ = rollout(expert.table(market), 1)
            path = folder / f"expert_{label}_seed{seed}.png"
            plot_policy_heatmap(
                acts, market.days, start, f"FQI expert, {label} (seed {seed}, no delay)", path
            )
            out.append((f"Expert, {label}, seed {seed}", path))
            try:
                tables = run.tables("train" if label == "train" else yr.year)
            except ModelError:  # a year that came to the store after training
                tables = None
            for k in heatmap_iterations(run.config.dida.iterations, run.selected):
                if tables is None:
                    if k != run.selected:
                        continue
                    table = pipe.dida_table(run, yr.year)
                else:
                    table = tables[k - 1]
                acts, _ = rollout(table, n_pending)
                tag = f"iteration {k}" + (" (selected)" if k == run.selected else "")
                path = folder / f"dida_{label}_it{k:02d}_seed{seed}.png"
                plot_policy_heatmap(
                    acts,
                    market.days,
                    start,
                    f"DIDA {tag}, {label} (seed {seed}, {cfg.market.delay_s:g}s)",
                    path,
                )
                out.append((f"DIDA {tag}, {label}, seed {seed}", path))
    return out


def _imitator_text(cfg) -> str:
    if cfg.dida.imitator == "extra-trees":
        t = cfg.dida.trees
        return f"Extra Trees ({t.n_estimators} trees, min_samples_split={t.min_samples_split})"
    return f"boosted trees (XGBoost, {cfg.dida.boosted.rounds} rounds added per iteration)"


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return f'<img src="data:image/png;base64,{data}" alt="{html.escape(path.stem)}">'


def _html(
    yr: YearResults,
    stats: pd.DataFrame,
    figures: dict[str, Path],
    heatmaps: list[tuple[str, Path]],
    sweep: pd.DataFrame | None,
    manifest: dict,
) -> str:
    cfg = yr.config
    rows = []
    for seed in cfg.seeds:
        e = yr.results[f"expert_seed{seed}"].stats["Return [%]"]
        n = yr.results[f"naive_seed{seed}"].stats["Return [%]"]
        d = yr.results[f"dida_seed{seed}"].stats["Return [%]"]
        won = (d - n) / (e - n) * 100 if abs(e - n) > 1e-9 else float("nan")
        rows.append(
            f"<tr><td>{seed}</td><td>{e:+.2f}</td><td>{n:+.2f}</td><td>{d:+.2f}</td>"
            f"<td>{e - n:+.2f}</td><td>{won:.0f} %</td><td>{yr.runs[seed].selected}</td></tr>"
        )
    summary = (
        "<table><tr><th>seed</th><th>expert, no delay [%]</th><th>expert naive [%]</th><th>DIDA [%]</th>"
        "<th>cost of delay [pts]</th><th>share won back by DIDA</th><th>DIDA iteration</th></tr>"
        + "".join(rows)
        + "</table>"
    )
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>fxdelay report {yr.year}</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;font-size:12px;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}"
        "img{max-width:100%;margin:0.5em 0}.grid{display:grid;grid-template-columns:1fr 1fr;gap:8px}"
        "code{background:#f4f4f4;padding:1px 3px}</style></head><body>",
        f"<h1>{cfg.market.symbol} {yr.year}: what a {cfg.market.delay_s:g}-second delay costs, and what DIDA wins back</h1>",
        f"<p>Session {cfg.market.session_start}-{cfg.market.session_end} UTC, spread {cfg.market.spread} "
        f"(price units), {yr.market.n_days} trading days ({yr.market.days[0].date()} to {yr.market.days[-1].date()}). "
        f"Experts: FQI + XGBoost trained on {list(cfg.train_years)}, iteration chosen on {cfg.validation_year}; "
        f"DIDA: {_imitator_text(cfg)}, {cfg.dida.iterations} iterations, chosen on {cfg.validation_year}. "
        "The share won back is (DIDA - naive) / (expert - naive); above 100 % DIDA beats the "
        "undelayed expert itself. "
        "Returns are simple, in % of the invested amount, spread included.</p>",
        "<h2>Summary</h2>",
        summary,
        "<h2>Equity curves</h2>",
        _img(figures["equity"]),
        "<h2>Statistics</h2>",
        stats.to_html(float_format=lambda x: f"{x:.3f}"),
        "<h2>Iteration chosen on the validation year</h2>",
        "<div class='grid'>",
        _img(figures["expert_validation"]),
        _img(figures["dida_validation"]),
        "</div>",
    ]
    if sweep is not None:
        parts += [
            "<h2>Cost of latency</h2>",
            _img(figures["latency"]),
            sweep.to_html(index=False, float_format=lambda x: f"{x:.3f}"),
        ]
    parts += ["<h2>Policy heatmaps</h2><div class='grid'>"]
    parts += [
        f"<figure>{_img(p)}<figcaption>{html.escape(t)}</figcaption></figure>" for t, p in heatmaps
    ]
    parts += [
        "</div><h2>Reproduce</h2>",
        f"<pre>{html.escape(str(manifest.get('command', '')))}</pre>",
        f"<p>fxdelay {html.escape(manifest['versions'].get('fxdelay', ''))}; config hash "
        f"<code>{manifest['config_hash']}</code>; the full configuration, data range, seeds and library "
        "versions are in <code>manifest.json</code> beside this page.</p></body></html>",
    ]
    return "\n".join(parts)


def write_year_report(pipe: Pipeline, yr: YearResults, out: Path, command: str = "") -> Path:
    """Write the report folder for ``yr`` to ``out`` (replacing it whole)."""
    out = Path(out)
    with stage_lock(out, pipe.say), staged_dir(out) as tmp:
        (tmp / "minutes").mkdir()
        (tmp / "heatmaps").mkdir()
        for key, res in yr.results.items():
            res.to_parquet(tmp / "minutes" / f"{key}.parquet")
        stats = yr.stats_table()
        stats.index.name = "policy"
        stats.insert(0, "name", [r.name for r in yr.results.values()])
        stats.to_csv(tmp / "stats.csv")
        write_json_atomic(tmp / "stats.json", {k: r.stats.to_dict() for k, r in yr.results.items()})
        pd.DataFrame({k: r.daily for k, r in yr.results.items()}).to_csv(tmp / "daily_returns.csv")
        figures = {"equity": tmp / "equity.png"}
        plot_equity(
            yr.results,
            f"{yr.config.market.symbol} {yr.year}: equity, % of invested amount",
            figures["equity"],
        )
        dida_scores = {f"seed {s}": pd.DataFrame(r.scores) for s, r in yr.runs.items()}
        pd.concat(
            [df.assign(seed=s) for s, df in zip(yr.runs, dida_scores.values(), strict=True)]
        ).to_csv(tmp / "dida_validation.csv", index=False)
        figures["dida_validation"] = tmp / "dida_validation.png"
        plot_iteration_scores(
            dida_scores,
            "validation_return_pct",
            f"DIDA: validation return per iteration ({yr.config.validation_year}, {yr.config.market.delay_s:g}s delay)",
            figures["dida_validation"],
            {f"seed {s}": r.selected for s, r in yr.runs.items()},
        )
        ex_scores = {f"seed {s}": pd.DataFrame(e.scores) for s, e in yr.experts.items()}
        figures["expert_validation"] = tmp / "expert_validation.png"
        plot_iteration_scores(
            ex_scores,
            "validation_return_pct",
            f"FQI expert: validation return per iteration ({yr.config.validation_year}, no delay)",
            figures["expert_validation"],
            {f"seed {s}": e.iteration for s, e in yr.experts.items()},
        )
        sweep = None
        if yr.sweep:
            sweep = pd.DataFrame(yr.sweep)
            sweep.to_csv(tmp / "latency.csv", index=False)
            figures["latency"] = tmp / "latency.png"
            plot_latency(
                sweep,
                f"{yr.config.market.symbol} {yr.year}: return vs execution delay",
                figures["latency"],
            )
        heatmaps = _heatmaps(pipe, yr, tmp / "heatmaps")
        manifest_path = write_manifest(
            tmp,
            kind="year-report",
            config=yr.config,
            year=yr.year,
            data_range=[str(yr.market.days[0].date()), str(yr.market.days[-1].date())],
            trading_days=yr.market.n_days,
            seeds=list(yr.config.seeds),
            expert_iterations={str(s): e.iteration for s, e in yr.experts.items()},
            dida_selected={str(s): r.selected for s, r in yr.runs.items()},
            dida_runs={str(s): str(r.folder) for s, r in yr.runs.items()},
            command=command,
        )
        manifest = read_json(manifest_path)
        show = stats[["name", *[c for c in STAT_COLUMNS if c in stats.columns]]]
        (tmp / "report.html").write_text(_html(yr, show, figures, heatmaps, sweep, manifest))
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
        pd.read_csv(folder / "dida_validation.csv"),
    )


__all__ = ["LoadedReport", "heatmap_iterations", "load_report", "write_year_report"]

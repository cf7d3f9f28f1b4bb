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
from fxdelay.backtest.stats import RENAMED_SCORES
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
    train = pipe.market(cfg.train_years, train=True)
    for seed, expert in yr.experts.items():
        run = yr.runs[seed]
        for label, market in ((str(yr.year), yr.market), ("train", train)):
            acts, _ = rollout(expert.table(market), 1)
            path = folder / f"expert_{label}_seed{seed}.png"
            plot_policy_heatmap(
                acts, market.days, start, f"FQI expert, {label} (seed {seed}, no delay)", path
            )
            out.append((f"Expert, {label}, seed {seed}", path))
            year_key = "train" if label == "train" else yr.year
            for k in heatmap_iterations(run.config.dida.iterations, run.selected):
                try:
                    table = pipe.dida_table(run, year_key, k)
                except ModelError:  # a year added after training: only the kept model
                    if k == run.selected:
                        raise
                    continue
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
    return cfg.dida.describe()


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
    imitators: pd.DataFrame | None = None,
) -> str:
    cfg = yr.config
    comp = yr.comparison
    summary = _summary_html(yr) if comp is not None else ""
    words = "".join(f"<li>{html.escape(t)}</li>" for t in comp.sentences()) if comp else ""
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>fxdelay report {yr.year}</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;color:#222}"
        "table{border-collapse:collapse;font-size:12px;margin:1em 0}td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}"
        "img{max-width:100%;margin:0.5em 0}.grid{display:grid;grid-template-columns:1fr 1fr;gap:8px}"
        "code{background:#f4f4f4;padding:1px 3px}</style></head><body>",
        f"<h1>{cfg.market.symbol} {yr.year}: what a {cfg.market.delay_s:g}-second delay costs, and whether learning under it recovers any</h1>",
        f"<p>Session {cfg.market.session_start}-{cfg.market.session_end} UTC, spread {cfg.market.spread} "
        f"(price units), {yr.market.n_days} trading days ({yr.market.days[0].date()} to {yr.market.days[-1].date()}). "
        f"Experts: FQI + XGBoost trained on {list(cfg.train_years)}, iteration chosen on {cfg.validation_year}; "
        f"DIDA: {_imitator_text(cfg)}, {cfg.dida.iterations} iterations, chosen on {cfg.validation_year}. "
        f"Every model and setting was selected on {cfg.validation_year} or earlier; {yr.year} "
        "was never used to choose anything (the FQI settings came from a search scored on "
        f"{cfg.validation_year} only, see <code>fxdelay expert search</code>). "
        "Returns are simple, in % of the invested amount, spread included. "
        f"The default spread is {cfg.market.spread} price units; real Dukascopy quotes for two "
        "2019 days have a median spread of 0.30 pip over 07-17 UTC (docs/design.md §7), so see the "
        "spread table for what the edge is worth at realistic costs.</p>",
        "<h2>Summary: returns with 95 % intervals, and what DIDA's margin is made of</h2>",
        "<p>(a) is what the delay costs the expert; (b) is what an imitator trained by the same "
        "DIDA procedure <em>without</em> delay gains over the naive expert when replayed naively "
        "under the delay (a different, cheaper policy, no latency knowledge); (c) is what "
        "training DIDA under the delay adds on top of that, i.e. latency won back. "
        "(b) + (c) = DIDA - naive. Columns are points of return, estimate [95 % interval].</p>",
        summary,
        f"<ul>{words}</ul>",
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
    if imitators is not None:
        parts += [
            "<h2>Imitators side by side</h2>",
            f"<p>The same experts and market, imitated by each registered imitator with its "
            f"default parameters (this report's DIDA is <code>{html.escape(cfg.dida.imitator)}</code>). "
            f"Agreement is the share of {cfg.validation_year} minutes where the imitator's action "
            "equals the expert's label, along the expert's own trajectory and along the "
            "imitator's; seconds are per DIDA iteration (fit, then the action tables of every "
            "year); disk is the run's folder.</p>",
            imitators.to_html(index=False, float_format=lambda x: f"{x:.3f}"),
            "<div class='grid'>",
            _img(figures["imitators_validation"]),
            _img(figures["imitators_agreement"]) if "imitators_agreement" in figures else "",
            "</div>",
        ]
    if sweep is not None:
        its = sorted({int(k) for k in sweep.get("dida_iterations", pd.Series(dtype=int)).dropna()})
        parts += [
            "<h2>Cost of latency</h2>",
            "<p>Every point carries its 95 % day-block bootstrap interval (bands: the seed-mean "
            f"policy). DIDA iterations per delay: {', '.join(map(str, its))} (the main delay and "
            "0 s run the full count; other delays run <code>--sweep-iterations</code>).</p>",
            _img(figures["latency"]),
            sweep.to_html(index=False, float_format=lambda x: f"{x:.3f}"),
        ]
    spreads = getattr(yr, "spreads", None)
    if spreads is not None:
        parts += [
            "<h2>Spread sensitivity</h2>",
            f"<p>{_spread_mode_text(spreads)} "
            "The measured Dukascopy median spread for 2019-02-04/05, 07-17 UTC, "
            f"is 0.30 pip. {html.escape(spread_verdict(spreads))}</p>",
            spread_pivot(spreads).to_html(),
        ]
    fills = getattr(yr, "fill_models", None)
    if fills is not None:
        parts += [
            f"<h2>Fill model: {html.escape(yr.config.market.price_model)} against the line</h2>",
            "<p>The same policies (trained under the linear fill) replayed with orders filled "
            "by the chosen intra-bar model; returns in basis points of the invested amount, "
            "the difference to the line with its 95 % paired bootstrap interval (day blocks "
            "over the year, half-hour blocks over the tick days, where the real ticks are "
            "the reference). An interval that contains 0 is no more than noise.</p>",
            fills.to_html(index=False, float_format=lambda x: f"{x:.2f}"),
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
        payload = {"policies": {k: r.stats.to_dict() for k, r in yr.results.items()}}
        if yr.comparison is not None:
            payload["uncertainty"] = yr.comparison.to_dict()
            payload["summary"] = yr.comparison.sentences()
            yr.comparison.per_seed_table().to_csv(tmp / "decomposition.csv", index=False)
        if yr.sweep is not None:
            payload["latency"] = yr.sweep.to_dict(orient="records")
        if getattr(yr, "spreads", None) is not None:
            yr.spreads.to_csv(tmp / "spreads.csv", index=False)
            payload["spreads"] = yr.spreads.to_dict(orient="records")
            payload["spreads_verdict"] = spread_verdict(yr.spreads)
        if getattr(yr, "fill_models", None) is not None:
            yr.fill_models.to_csv(tmp / "fill_models.csv", index=False)
            payload["fill_models"] = yr.fill_models.to_dict(orient="records")
        write_json_atomic(tmp / "stats.json", payload)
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
        if yr.sweep is not None and len(yr.sweep):
            sweep = yr.sweep
            sweep.to_csv(tmp / "latency.csv", index=False)
            figures["latency"] = tmp / "latency.png"
            plot_latency(
                sweep,
                f"{yr.config.market.symbol} {yr.year}: return vs execution delay",
                figures["latency"],
            )
        imitators = None
        if getattr(yr, "imitators", None):
            imitators = pipe.imitator_table(yr.year, yr.imitators)
            imitators.to_csv(tmp / "imitators.csv", index=False)
            scores = {
                f"{name} seed {s}": pd.DataFrame(r.scores)
                for name, by_seed in yr.imitators.items()
                for s, r in sorted(by_seed.items())
            }
            marks = {
                f"{name} seed {s}": r.selected
                for name, by_seed in yr.imitators.items()
                for s, r in by_seed.items()
            }
            figures["imitators_validation"] = tmp / "imitators_validation.png"
            plot_iteration_scores(
                scores,
                "validation_return_pct",
                f"DIDA by imitator: validation return per iteration ({yr.config.validation_year})",
                figures["imitators_validation"],
                marks,
            )
            col = "validation_agreement_own_path"
            if all(col in df for df in scores.values()):
                figures["imitators_agreement"] = tmp / "imitators_agreement.png"
                plot_iteration_scores(
                    {k: df.assign(**{col: df[col] * 100}) for k, df in scores.items()},
                    col,
                    f"Agreement with the expert along the imitator's own path ({yr.config.validation_year})",
                    figures["imitators_agreement"],
                    marks,
                    ylabel="agreement with the expert's labels, %",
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
            price_model=yr.market.price_model.describe(),
            command=command,
        )
        manifest = read_json(manifest_path)
        show = stats[["name", *[c for c in STAT_COLUMNS if c in stats.columns]]]
        (tmp / "report.html").write_text(
            _html(yr, show, figures, heatmaps, sweep, manifest, imitators)
        )
    return out


def _summary_html(yr: YearResults) -> str:
    comp = yr.comparison
    assert comp is not None
    cols = [
        ("expert", "expert, no delay"),
        ("naive", "expert naive"),
        ("imitator0", "imitator@0 s, naive"),
        ("dida", "DIDA"),
        ("delay_cost", "(a) delay cost"),
        ("imitation_effect", "(b) imitation effect"),
        ("adaptation_effect", "(c) delay adaptation"),
        ("dida_minus_naive", "DIDA - naive"),
        ("dida_minus_expert", "DIDA - expert"),
    ]
    table = comp.per_seed_table()
    cols = [(k, label) for k, label in cols if k in table.columns]
    head = "".join(f"<th>{html.escape(label)}</th>" for _, label in cols)
    rows = []
    for _, r in table.iterrows():
        cells = []
        for k, _ in cols:
            text = html.escape(str(r[k]))
            p = r.get(f"{k} p", "")
            if p not in ("", None) and str(r["seed"]) != "mean ± std":
                sig = float(p) < 0.05
                text += f"<br><small>p = {p}</small>"
                if sig:
                    text = f"<b>{text}</b>"
            cells.append(f"<td>{text}</td>")
        tag = str(r["seed"])
        it = yr.runs[int(tag)].selected if tag.isdigit() and int(tag) in yr.runs else ""
        rows.append(f"<tr><td>{html.escape(tag)}</td>{''.join(cells)}<td>{it}</td></tr>")
    return (
        f"<table><tr><th>seed</th>{head}<th>DIDA iteration</th></tr>"
        + "".join(rows)
        + "</table><p><small>Bold: p &lt; 0.05 (paired bootstrap on the same days). 'mean' "
        "is the seed-averaged policy with its day-bootstrap interval; 'mean ± std' is over "
        "the seeds' own numbers.</small></p>"
    )


def _spread_mode_text(spreads: pd.DataFrame) -> str:
    if "mode" in spreads and (spreads["mode"] == "replayed").any():
        return (
            "The main run's policies (trained at the configuration's spread) keep their "
            "actions and are replayed at each spread: what they would earn if trading cost "
            "more (`--spread-mode replay`; `retrain` trains experts and DIDA per spread)."
        )
    return "Each spread retrains the experts and DIDA (costs change what FQI learns), same seeds."


def spread_pivot(spreads: pd.DataFrame) -> pd.DataFrame:
    """The spread table as a reader wants it: spreads down, policies across."""
    t = spreads.assign(cell=spreads.apply(_cell, axis=1))
    return t.pivot_table(
        index=["spread_pips", "seed"], columns="policy", values="cell", aggfunc="first"
    )


def _cell(r: pd.Series) -> str:
    out = f"{r['estimate']:+.2f} [{r['ci_low']:+.2f}, {r['ci_high']:+.2f}]"
    if pd.notna(r.get("p_value")):
        out += f" p={r['p_value']:.3f}"
    return out


def spread_verdict(spreads: pd.DataFrame) -> str:
    """Where the edge disappears, for the seed-mean expert, naive expert and DIDA: the
    return at each spread, and the smallest spread at which the 95 % interval no longer
    lies above zero (one year of returns is noisy: that can be the smallest spread)."""
    mean = spreads[spreads["seed"].astype(str) == "mean"]
    out = []
    for policy in ("expert", "naive", "dida"):
        g = mean[mean["policy"] == policy].sort_values("spread_pips")
        if g.empty:
            continue
        path = ", ".join(f"{r.estimate:+.2f} at {r.spread_pips:g}" for r in g.itertuples())
        gone = g[g["ci_low"] <= 0]
        neg = g[g["estimate"] <= 0]
        text = f"{policy} {path} pip"
        text += (
            f" (below zero from {neg['spread_pips'].iloc[0]:g} pip"
            if not neg.empty
            else " (above zero at every spread"
        )
        text += (
            f"; interval reaches zero from {gone['spread_pips'].iloc[0]:g} pip)"
            if not gone.empty
            else "; interval above zero at every spread)"
        )
        out.append(text)
    return "Return of the seed-mean policy, % per year: " + "; ".join(out) + "."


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


__all__ = [
    "LoadedReport",
    "heatmap_iterations",
    "load_report",
    "spread_pivot",
    "spread_verdict",
    "write_year_report",
]

"""What 10 s cost per intra-bar fill model (issue 12): errors of the fill models against
real ticks, P&L of the main policies over the two tick days per model, and the 2019
latency curve under the line and the calibrated model.

Run from the repository root, after importing the series and the tick folder::

    fxdelay data import <the README's series paths> ../shared/data/eurusd/ticks
    python scripts/fill_models.py [--data-dir DIR] [--reports-dir DIR] [--out DIR]

Trains (or reuses) the default configuration's experts and DIDA runs under the
linear model, replays the same tables under every model, and writes
``<out>/fill_models.json`` with a manifest. Prints the tables in Markdown. Its
``pnl_two_days`` rows are :func:`fxdelay.backtest.fill_costs.compare_fill_models`'s
(the layout of a report's ``fill_models.csv``: a ``line`` row per policy, then
``minus_line_bp``, ``ci_low_bp``, ``ci_high_bp``, ``p_value`` per model).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from fxdelay.backtest.fill_costs import compare_fill_models, day_returns_bp
from fxdelay.backtest.uncertainty import BootstrapConfig, paired_bootstrap
from fxdelay.common.manifest import write_manifest
from fxdelay.data import load_bars, load_ticks
from fxdelay.market import MarketConfig, Ticks, build_market
from fxdelay.market.prices import (
    BridgePriceModel,
    bar_sigma,
    calibrate,
    session_minutes,
    tick_day_grid,
    tick_targets,
)
from fxdelay.pipeline import Pipeline, RunConfig

DAYS = ("2019-02-04", "2019-02-05")
DELAYS = (0.0, 5.0, 10.0, 20.0, 30.0, 60.0)
BRIDGE_SEEDS = tuple(range(10))


class _DaySplice:
    """The line market with day ``i`` taken from ``by_day[i]``: each tick day under the
    calibration fitted on the other day, as one market for
    :func:`~fxdelay.backtest.fill_costs.compare_fill_models` (which reads only
    ``config``, ``steps`` and ``returns_and_costs``; days are independent rows)."""

    def __init__(self, base, by_day: dict[int, object]) -> None:
        self.config, self.steps = base.config, base.steps
        self._base, self._by_day = base, by_day

    def returns_and_costs(self, delay_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        ret, cost = (np.array(x) for x in self._base.returns_and_costs(delay_s))
        for i, m in self._by_day.items():
            r, c = m.returns_and_costs(delay_s)
            ret[i], cost[i] = r[i], c[i]
        return ret, cost


def error_table(bars, ticks: Ticks, cfg: MarketConfig, delay_s: float) -> pd.DataFrame:
    """RMSE / bias (pip) of each model's fill at ``+delay_s`` against the tick bid, and
    the share of the move from the previous close to the bar's close covered by then
    (regression slope), per fit day and test day."""
    grid = tick_day_grid(bars, ticks)
    frac = delay_s / 60.0
    rows = []
    for fit_day, test_day in (DAYS, DAYS[::-1]):
        cal = calibrate(bars, ticks, cfg.session_start_min, cfg.session_end_min, day=fit_day)
        for sample, day in (("in", fit_day), ("out", test_day)):
            m = session_minutes(grid, ticks, cfg.session_start_min, cfg.session_end_min, day)
            y, ok = tick_targets(grid, ticks, m, frac)
            m, y = m[ok], y[ok]
            o, h, lo, c = grid.open[m], grid.high[m], grid.low[m], grid.close[m]
            prev = grid.close[m - 1]
            preds = {
                "open (no move)": o,
                "line": o + frac * (c - o),
                "calibrated": cal.predict(o, h, lo, c, frac),
            }
            for s in BRIDGE_SEEDS:
                preds[f"bridge:{s}"] = BridgePriceModel(seed=s).inside_fill(grid, 0, frac)[m]
            preds["real ticks"] = y
            for name, p in preds.items():
                if name != "calibrated" and sample == "in" and fit_day != DAYS[0]:
                    continue  # models without a fit: one row per day is enough
                err = (p - y) / 1e-4
                move = c - prev
                slope = float(np.dot(p - prev, move) / np.dot(move, move))
                rows.append(
                    {
                        "model": name,
                        "fit_day": fit_day if name == "calibrated" else "",
                        "test_day": day,
                        "sample": sample if name == "calibrated" else "",
                        "minutes": len(m),
                        "rmse_pip": float(np.sqrt(np.mean(err**2))),
                        "bias_pip": float(np.mean(err)),
                        "slope": slope,
                    }
                )
            sd_line = float(np.std((y - (o + frac * (c - o))) / 1e-4))
            sd_bridge = float(np.sqrt(np.mean(bar_sigma(h, lo) ** 2) * frac * (1 - frac)) / 1e-4)
            if sample == "out":
                rows.append(
                    {
                        "model": "line residual sd vs bridge's predicted sd",
                        "test_day": day,
                        "rmse_pip": sd_line,
                        "bias_pip": sd_bridge,
                    }
                )
    t = pd.DataFrame(rows).drop_duplicates(subset=["model", "fit_day", "test_day", "sample"])
    return t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-dir", default=None, help="the store (default ./data)")
    ap.add_argument("--reports-dir", default=None, help="models (default ./reports)")
    ap.add_argument("--out", default="reports/fill_models", help="output folder")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1], help="policy seeds")
    ap.add_argument("--threads", type=int, default=1, help="XGBoost threads when training")
    ap.add_argument(
        "--state", default=None, help="the market state (default: RunConfig's; 'lags' = paper's)"
    )
    a = ap.parse_args()
    t0 = time.perf_counter()
    base = RunConfig(seeds=tuple(a.seeds))
    if a.state is not None:
        base = dataclasses.replace(base, market=dataclasses.replace(base.market, state=a.state))
    base = dataclasses.replace(
        base,
        fqi=dataclasses.replace(base.fqi, xgb=dataclasses.replace(base.fqi.xgb, nthread=a.threads)),
        dida=base.dida.with_threads(a.threads),
    )
    cfg = base.market
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    tick_frame = load_ticks(cfg.symbol, data_dir=a.data_dir)
    ticks = Ticks.from_frame(tick_frame)
    bars = load_bars(cfg.symbol, start=DAYS[0], end="2019-02-06", data_dir=a.data_dir)
    errors = error_table(bars, ticks, cfg, cfg.delay_s)

    pipe = Pipeline(base, a.data_dir, a.reports_dir)
    lin = pipe.market(2019)
    policies: dict[str, tuple[np.ndarray, float]] = {}
    for seed in a.seeds:
        expert = pipe.expert(seed)
        run = pipe.dida(seed)
        table = expert.table(lin)
        policies[f"expert (no delay) seed {seed}"] = (table, 0.0)
        policies[f"naive (10 s) seed {seed}"] = (table, cfg.delay_s)
        policies[f"DIDA (10 s) seed {seed}"] = (pipe.dida_table(run, 2019), cfg.delay_s)

    def market(model: str, **kw):
        return build_market(
            dataclasses.replace(cfg, price_model=model), 2019, data_dir=a.data_dir, **kw
        )

    day_ticks = {d: tick_frame.loc[d] for d in DAYS}
    cross = {d: market("calibrated", ticks=day_ticks[o]) for d, o in (DAYS, DAYS[::-1])}
    tick_days = pd.DatetimeIndex(pd.to_datetime(DAYS).tz_localize("UTC"))
    sel = lin.days.get_indexer(tick_days)
    markets = {
        "calibrated": market("calibrated"),
        "calibrated (fit on the other day)": _DaySplice(
            lin, {int(i): cross[d] for i, d in zip(sel, DAYS, strict=True)}
        ),
        "real ticks": market("fine"),
        **{f"bridge:{s}": market(f"bridge:{s}") for s in BRIDGE_SEEDS},
    }
    boot = BootstrapConfig(block_days=1, n_resamples=4999)
    # the library's table: a line row per policy, then each model against the line in
    # half-hour blocks of the two tick days (10-h sessions: 30 divides 600 steps)
    pnl = compare_fill_models(lin, markets, policies, boot, days=tick_days)

    # the 2019 latency curve: the naive expert (and DIDA at 10 s) under line and calibrated
    curve = []
    cal = markets["calibrated"]
    for seed in a.seeds:
        table = policies[f"naive (10 s) seed {seed}"][0]
        for d in DELAYS:
            yl, yc = day_returns_bp(lin, table, d), day_returns_bp(cal, table, d)
            diff = paired_bootstrap(yc, yl, BootstrapConfig(), what="calibrated - line")
            curve.append(
                {
                    "seed": seed,
                    "policy": "naive expert",
                    "delay_s": d,
                    "line_pct": yl.sum() / 100,
                    "calibrated_pct": yc.sum() / 100,
                    "calibrated_minus_line_pct": diff.estimate / 100,
                    "ci_pct": [diff.low / 100, diff.high / 100],
                    "p": diff.p_value,
                }
            )
        dt = policies[f"DIDA (10 s) seed {seed}"][0]
        yl, yc = day_returns_bp(lin, dt, cfg.delay_s), day_returns_bp(cal, dt, cfg.delay_s)
        diff = paired_bootstrap(yc, yl, BootstrapConfig(), what="calibrated - line")
        ybr = [
            day_returns_bp(markets[f"bridge:{s}"], dt, cfg.delay_s).sum() / 100
            for s in BRIDGE_SEEDS
        ]
        ynb = [
            day_returns_bp(markets[f"bridge:{s}"], table, cfg.delay_s).sum() / 100
            for s in BRIDGE_SEEDS
        ]
        curve.append(
            {
                "seed": seed,
                "policy": "DIDA",
                "delay_s": cfg.delay_s,
                "line_pct": yl.sum() / 100,
                "calibrated_pct": yc.sum() / 100,
                "calibrated_minus_line_pct": diff.estimate / 100,
                "ci_pct": [diff.low / 100, diff.high / 100],
                "p": diff.p_value,
                "bridge_pct_mean_sd": [float(np.mean(ybr)), float(np.std(ybr, ddof=1))],
                "naive_bridge_pct_mean_sd": [float(np.mean(ynb)), float(np.std(ynb, ddof=1))],
            }
        )
    curve = pd.DataFrame(curve)
    result = {
        "errors": errors.to_dict(orient="records"),
        "pnl_two_days": pnl.to_dict(orient="records"),
        "latency_2019": curve.to_dict(orient="records"),
        "calibration": markets["calibrated"].price_model.describe(),
        "cross_calibrations": {d: cross[d].price_model.describe() for d in DAYS},
    }
    (out / "fill_models.json").write_text(json.dumps(result, indent=2, default=float))
    write_manifest(
        out,
        kind="fill-models",
        config=base,
        days=DAYS,
        delays=DELAYS,
        bridge_seeds=BRIDGE_SEEDS,
        seconds=time.perf_counter() - t0,
    )
    pd.set_option("display.width", 200)
    print(errors.round(3).to_string(index=False))
    print(pnl.round(2).to_string(index=False))
    print(curve.round(3).to_string(index=False))
    print(f"wrote {out}/fill_models.json ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

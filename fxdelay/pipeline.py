"""The whole job as a library: data -> experts -> DIDA -> backtest of a test year.

The CLI's ``backtest`` and the notebooks both call :class:`Pipeline`. Every stage is
cached under ``reports/models/`` by a hash of the configuration that defines it, so
a second run with the same configuration only replays the test year.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from fxdelay.backtest.compare import YearComparison, compare_year, sweep_intervals
from fxdelay.backtest.engine import BacktestResult, rollout, run_backtest
from fxdelay.backtest.policies import reference_actions
from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.paths import reports_dir
from fxdelay.common.progress import stderr_line
from fxdelay.common.stage import load_or_build
from fxdelay.learning.delayed_fqi import delayed_fqi_config
from fxdelay.learning.dida import DIDAConfig
from fxdelay.learning.dida_run import (
    DIDARun,
    DIDARunConfig,
    find_dida_runs,
    read_dida_run,
    train_dida_run,
)
from fxdelay.learning.expert import Expert, ExpertConfig, expert_dir, load_expert, train_expert
from fxdelay.learning.fqi import FQIConfig
from fxdelay.market.config import MarketConfig
from fxdelay.market.label_worlds import check_trainable
from fxdelay.market.market import Market, build_market

_stderr = stderr_line  # timestamped lines on stderr; a bar on a terminal (common.progress)


@dataclass(frozen=True)
class RunConfig:
    """Everything a run depends on; saved beside its results."""

    market: MarketConfig = field(default_factory=MarketConfig)
    fqi: FQIConfig = field(default_factory=FQIConfig)
    dida: DIDAConfig = field(default_factory=DIDAConfig)
    train_years: tuple[int, ...] = (2016, 2017)
    validation_year: int = 2018
    seeds: tuple[int, ...] = (0, 1)
    # DIDA iterations for the extra delays of a latency sweep: the full count by default,
    # so every point of the curve comes from the same procedure (issue 11)
    sweep_iterations: int = 30
    # Decomposition (b): an imitator trained by the same DIDA procedure at 0 s, replayed
    # naively under the delay. One more full DIDA run per seed.
    decompose: bool = True
    bootstrap: BootstrapConfig = field(default_factory=BootstrapConfig)
    # The price DIDA's expert sees at the fill instant when it labels
    # (fxdelay.market.label_worlds): "bars" (the bar's open), "bridge[:SEED]" or "line"
    label_world: str = "bars"

    def __post_init__(self) -> None:
        check_trainable(self.label_world)  # one sentence for an unknown or tick-only world
        if self.validation_year in self.train_years:
            raise ConfigError(f"validation year {self.validation_year} is also a training year")
        if not self.seeds:
            raise ConfigError("at least one seed is needed")

    @classmethod
    def paper(cls, **changes) -> RunConfig:
        """The paper's trading setting: its state (60 raw one-minute changes) for the
        expert and DIDA, and its Extra Trees (``DIDAConfig.paper``)."""
        market = dataclasses.replace(changes.pop("market", MarketConfig()), state="lags")
        return cls(market=market, dida=DIDAConfig.paper(), **changes)

    @property
    def train_market(self) -> MarketConfig:
        """The market the stages learn and select on: this one under the linear fill
        model. A fill model is a lens on the test year: every model replays the same
        experts and DIDA tables, so the differences between models are the fill's
        alone, and ``--price-model`` never retrains a stage."""
        return dataclasses.replace(self.market, price_model="linear")

    @property
    def expert(self) -> ExpertConfig:
        return ExpertConfig(
            self.train_market, self.fqi, tuple(self.train_years), self.validation_year
        )

    def dida_run(
        self, seed: int, delay_s: float | None = None, full: bool = False
    ) -> DIDARunConfig:
        """The DIDA run of ``seed`` at ``delay_s``; extra delays of a sweep get
        ``sweep_iterations`` iterations unless ``full`` (the decomposition's 0-s run
        always uses the full count, the same procedure as the main run)."""
        delay = self.market.delay_s if delay_s is None else float(delay_s)
        dida = self.dida
        if delay != self.market.delay_s and not full:
            dida = dataclasses.replace(dida, iterations=min(dida.iterations, self.sweep_iterations))
        # at 0 s the fill is at the bar boundary, where no world has moved: one run serves all
        world = self.label_world if delay > 0 else "bars"
        return DIDARunConfig(self.expert, dida, delay, seed, world)


class Pipeline:
    """Train-or-load every stage of a configuration, and backtest years with it."""

    def __init__(
        self,
        config: RunConfig | None = None,
        data_dir: str | Path | None = None,
        reports_root: str | Path | None = None,
        progress: Callable[[str], None] | None = _stderr,
    ) -> None:
        self.config = config or RunConfig()
        self.data_dir = data_dir
        self.root = reports_dir(reports_root)
        self.say = progress or (lambda _m: None)
        self._markets: dict[tuple[int, ...], Market] = {}
        self._experts: dict[int, Expert] = {}

    # -- data ----------------------------------------------------------------------------
    def market(
        self, years: int | Sequence[int], train: bool = False, price_model: str | None = None
    ) -> Market:
        """The market of ``years`` under the configured fill model, or under the linear
        one the stages train on (``train``), or under ``price_model``."""
        key = (
            (int(years),)
            if isinstance(years, int | np.integer)
            else tuple(sorted(int(y) for y in years))
        )
        cfg = self.config.train_market if train else self.config.market
        if price_model is not None:
            cfg = dataclasses.replace(cfg, price_model=price_model)
        if (key, cfg.price_model) not in self._markets:
            self._markets[key, cfg.price_model] = build_market(cfg, key, data_dir=self.data_dir)
        return self._markets[key, cfg.price_model]

    def store_years(self) -> list[int]:
        from fxdelay.data import available_years

        return available_years(self.config.market.symbol, data_dir=self.data_dir)

    # -- stages --------------------------------------------------------------------------
    def expert(self, seed: int, retrain: bool = False, train_missing: bool = True) -> Expert:
        """The expert of ``seed``: reused when its folder is whole, rebuilt (one line naming
        the damaged file) when not, trained when missing. Without ``train_missing``
        (commands that only evaluate) a missing or damaged expert is one error."""
        if seed in self._experts and not retrain:
            return self._experts[seed]
        cfg = self.config.expert
        folder = expert_dir(self.root, cfg, seed)

        def build() -> Expert:
            self.say(
                f"expert seed {seed}: training FQI on {list(cfg.train_years)}, selecting on {cfg.validation_year}"
            )
            return train_expert(
                cfg,
                seed,
                self.market(cfg.train_years, train=True),
                self.market(cfg.validation_year, train=True),
                self.root,
                progress=self.say,
            )

        def load(f: Path, man: dict) -> Expert:
            expert = load_expert(f, expect=cfg, manifest=man)
            self.say(f"expert seed {seed}: reusing {f} (iteration {expert.iteration})")
            return expert

        def missing() -> Expert:
            raise ModelError(
                f"no expert for seed {seed} trained with this configuration under {self.root}/models "
                "(run `fxdelay expert train` with the same options)"
            )

        expert = load_or_build(
            folder,
            what=f"expert seed {seed}",
            load=load,
            build=build if train_missing or retrain else None,
            say=self.say,
            hint="run `fxdelay expert train` with the same options to rebuild it",
            missing=missing,
            rebuild=retrain,
        )
        self._experts[seed] = expert
        return expert

    def delayed_fqi(
        self,
        seed: int,
        delay_s: float | None = None,
        price_model: str = "linear",
        fqi: FQIConfig | None = None,
    ) -> Expert:
        """Delayed FQI of ``seed`` (:mod:`fxdelay.learning.delayed_fqi`): FQI on the
        bar-close states, rewards paid at the fills ``delay_s`` later under
        ``price_model``, its iteration chosen on the validation year under the same fills;
        the expert's FQI settings unless ``fqi`` (e.g. from the 2018 search) is given.
        Reused when whole, rebuilt when damaged, trained when missing."""
        delay = self.config.market.delay_s if delay_s is None else float(delay_s)
        cfg = delayed_fqi_config(self.config.expert, delay, price_model, fqi)
        tag = f"delayed FQI seed {seed} delay {delay:g}s ({price_model} fills)"

        def build() -> Expert:
            self.say(
                f"{tag}: training on {list(cfg.train_years)}, selecting on {cfg.validation_year}"
            )
            return train_expert(
                cfg,
                seed,
                self.market(cfg.train_years, price_model=price_model, train=True),
                self.market(cfg.validation_year, price_model=price_model, train=True),
                self.root,
                progress=self.say,
            )

        def load(f: Path, man: dict) -> Expert:
            model = load_expert(f, expect=cfg, manifest=man)
            self.say(f"{tag}: reusing {f} (iteration {model.iteration})")
            return model

        return load_or_build(
            expert_dir(self.root, cfg, seed), what=tag, load=load, build=build, say=self.say
        )

    def dida(
        self, seed: int, delay_s: float | None = None, retrain: bool = False, full: bool = False
    ) -> DIDARun:
        """The DIDA run of ``seed`` at ``delay_s``: reused when whole, rebuilt when damaged
        (one line naming the file), trained when missing; resumed after a kill."""
        cfg = self.config.dida_run(seed, delay_s, full=full)
        folder = cfg.folder(self.root)
        tag = f"DIDA seed {seed} delay {cfg.delay_s:g}s"

        def build() -> DIDARun:
            expert = self.expert(seed)
            extra = [
                y
                for y in self.store_years()
                if y not in cfg.expert.train_years and y != cfg.expert.validation_year
            ]
            self.say(
                f"{tag}: {cfg.dida.iterations} iterations on "
                f"{list(cfg.expert.train_years)}, selecting on {cfg.expert.validation_year}"
            )
            return train_dida_run(
                cfg,
                expert,
                self.market(cfg.expert.train_years, train=True),
                self.market(cfg.expert.validation_year, train=True),
                [self.market(y, train=True) for y in extra],
                self.root,
                progress=self.say,
            )

        def load(f: Path, man: dict) -> DIDARun:
            run = read_dida_run(cfg, f, man)
            self.say(f"{tag}: reusing {run.folder} (iteration {run.selected})")
            return run

        return load_or_build(
            folder, what=tag, load=load, build=build, say=self.say, rebuild=retrain
        )

    # -- evaluation ----------------------------------------------------------------------
    def dida_table(self, run: DIDARun, year: int | str, iteration: int | None = None) -> np.ndarray:
        """DIDA's action table for ``year`` at ``iteration`` (see ``DIDARun.action_table``,
        the one place that decides it); a year the run did not tabulate is built here."""
        return run.action_table(year, iteration, market=lambda: self.market(year))

    def policy_heatmap(
        self,
        year: int,
        policy: str = "dida",
        seed: int = 0,
        iteration: int | None = None,
        out: Path | None = None,
    ) -> Path:
        """Draw the expert's (undelayed) or a DIDA iteration's (under the delay) actions on
        ``year`` as a heatmap (x = time of day, y = day, colour = action); returns the PNG.
        ``iteration`` defaults to the one selected on the validation year."""
        from fxdelay.reports.heatmap import plot_policy_heatmap  # matplotlib: only when drawn

        cfg = self.config
        market = self.market(year)
        if policy == "expert":
            acts, _ = rollout(self.expert(seed).table(market), 1)
            title = f"FQI expert, {year} (seed {seed}, no delay)"
        elif policy == "dida":
            run = self.dida(seed)
            acts, _ = rollout(self.dida_table(run, year, iteration), cfg.market.n_pending)
            title = (
                f"DIDA iteration {iteration or run.selected}, {year} "
                f"(seed {seed}, {cfg.market.delay_s:g}s)"
            )
        else:
            raise ConfigError(f"unknown policy {policy!r} for a heatmap (expert or dida)")
        out = out or self.root / f"heatmap_{policy}_{year}.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        plot_policy_heatmap(acts, market.days, cfg.market.session_start_min, title, out)
        return out

    def evaluate_year(self, year: int, delays: Sequence[float] | None = None) -> YearResults:
        """Backtest ``year`` for every seed: expert without delay, expert naive under the
        delay, DIDA under the delay; flat, always long and always short as references;
        and, with ``delays``, the latency sweep."""
        cfg = self.config
        if year in cfg.train_years:
            self.say(f"warning: {year} is a training year; its results are in-sample")
        market = self.market(year)
        delay = cfg.market.delay_s
        results: dict[str, BacktestResult] = {}
        runs: dict[int, DIDARun] = {}
        runs0: dict[int, DIDARun] = {}
        experts: dict[int, Expert] = {}
        policies: dict[str, tuple[np.ndarray, float]] = {}
        for seed in cfg.seeds:
            expert = experts[seed] = self.expert(seed)
            run = runs[seed] = self.dida(seed)
            table = expert.table(market)
            policies[f"expert (no delay) seed {seed}"] = (table, 0.0)
            policies[f"naive ({delay:g}s) seed {seed}"] = (table, delay)
            policies[f"DIDA ({delay:g}s) seed {seed}"] = (self.dida_table(run, year), delay)
            results[f"expert_seed{seed}"] = run_backtest(
                market, table, delay_s=0.0, name=f"expert (no delay) seed {seed}"
            )
            results[f"naive_seed{seed}"] = run_backtest(
                market, table, delay_s=delay, name=f"expert naive ({delay:g}s) seed {seed}"
            )
            results[f"dida_seed{seed}"] = run_backtest(
                market,
                self.dida_table(run, year),
                delay_s=delay,
                name=f"DIDA ({delay:g}s) seed {seed}",
            )
            if cfg.decompose:
                run0 = runs0[seed] = self.dida(seed, 0.0, full=True)
                results[f"imitator0_seed{seed}"] = run_backtest(
                    market,
                    self.imitator0_table(run0, year, delay),
                    delay_s=delay,
                    name=f"DIDA imitator trained at 0s, naive ({delay:g}s) seed {seed}",
                )
        for ref in ("flat", "long", "short"):
            results[ref] = run_backtest(
                market,
                reference_actions(ref, market.n_days, market.steps),
                delay_s=delay,
                name=f"always {ref}",
            )
        sweep = None
        if delays:
            sweep = self.latency_sweep(year, delays, experts, runs0)
        comparison = compare_year(
            {k: r.daily.to_numpy() for k, r in results.items()}, cfg.seeds, cfg.bootstrap
        )
        yr = YearResults(year, cfg, market, results, runs, experts, sweep, comparison, runs0)
        yr.imitators = self.imitator_comparison(year, runs)
        if cfg.market.price_model != "linear":
            yr.fill_models = self.fill_models(year, policies)
        return yr

    def imitator_runs(self, seed: int, delay_s: float | None = None) -> dict[str, DIDARun]:
        """The finished DIDA runs of ``seed`` by imitator: the same expert, market, delay
        and DIDA procedure, any imitator parameters (nothing is trained here)."""
        return find_dida_runs(self.root, self.config.dida_run(seed, delay_s))

    def imitator_comparison(
        self, year: int, runs: dict[int, DIDARun]
    ) -> dict[str, dict[int, DIDARun]] | None:
        """Every imitator's runs for the configured seeds, when more than one imitator
        has finished runs for every seed of this expert and market (else None)."""
        found: dict[str, dict[int, DIDARun]] = {}
        for seed in self.config.seeds:
            for name, run in self.imitator_runs(seed).items():
                found.setdefault(name, {})[seed] = (
                    runs[seed] if name == self.config.dida.imitator else run
                )
        both = {n: r for n, r in found.items() if set(r) == set(self.config.seeds)}
        return both if len(both) > 1 else None

    def imitator_table(self, year: int, imitators: dict[str, dict[int, DIDARun]]) -> pd.DataFrame:
        """One row per imitator and seed: the test year's return and trades/day under the
        delay, the selected iteration with its validation return and held-out agreement,
        time per iteration and disk."""
        market = self.market(year)
        delay = self.config.market.delay_s
        rows = []
        for name, by_seed in imitators.items():
            for seed, run in sorted(by_seed.items()):
                res = run_backtest(market, self.dida_table(run, year), delay_s=delay)
                sc = pd.DataFrame(run.scores)
                sel = sc[sc["iteration"] == run.selected].iloc[0]
                rows.append(
                    {
                        "imitator": name,
                        "seed": seed,
                        f"return_{year}_pct": float(res.stats["Return [%]"]),
                        f"trades_per_day_{year}": float(res.stats["Trades per Day"]),
                        "selected_iteration": run.selected,
                        "validation_return_pct": float(sel["validation_return_pct"]),
                        "validation_trades_per_day": float(sel["validation_trades_per_day"]),
                        "agreement_expert_path": float(
                            sel.get("validation_agreement_expert_path", np.nan)
                        ),
                        "agreement_own_path": float(
                            sel.get("validation_agreement_own_path", np.nan)
                        ),
                        "fit_s_per_iteration": float(sc["fit_s"].mean()),
                        "tables_s_per_iteration": float(sc["predict_s"].mean()),
                        "disk_mb": run.disk_bytes() / 1e6,
                    }
                )
        return pd.DataFrame(rows)

    def fill_models(
        self, year: int, policies: dict[str, tuple[np.ndarray, float]], bridge_seeds: int = 5
    ) -> pd.DataFrame:
        """What the configured fill model changes against the line, for the same tables:
        over the year (day-block intervals) and, where the store holds ticks for some
        days of the year, over those days against the real ticks too (half-hour blocks).
        A bridge is drawn with ``bridge_seeds`` path seeds, to show its spread."""
        from fxdelay.backtest.fill_costs import compare_fill_models
        from fxdelay.data import available_years, load_ticks
        from fxdelay.market.prices import parse_price_model

        name = self.config.market.price_model
        spec, seed = parse_price_model(name)
        line = self.market(year, price_model="linear")
        models = {name: self.market(year)}
        if spec.name == "bridge":
            for s in range(seed + 1, seed + bridge_seeds):
                models[f"bridge:{s}"] = self.market(year, price_model=f"bridge:{s}")
        table = compare_fill_models(line, models, policies, self.config.bootstrap)
        table.insert(0, "period", f"{year}")
        sym = self.config.market.symbol
        if year not in available_years(sym, self.data_dir, dataset="ticks"):
            return table
        ticks = load_ticks(sym, years=year, data_dir=self.data_dir, columns=["bid"])
        days = pd.DatetimeIndex(np.unique(ticks.index.floor("D")))
        days = days[line.days.get_indexer(days) >= 0]
        if len(days) == 0:
            return table
        if spec.name != "fine":
            models["real ticks"] = self.market(year, price_model="fine")
        ticks_table = compare_fill_models(line, models, policies, self.config.bootstrap, days)
        ticks_table.insert(0, "period", f"tick days {', '.join(f'{d:%Y-%m-%d}' for d in days)}")
        return pd.concat([table, ticks_table], ignore_index=True)

    def imitator0_table(self, run0: DIDARun, year: int, delay_s: float) -> np.ndarray:
        """The 0-s imitator's table, widened to the pending actions of ``delay_s``: it
        conditions on the last action only, as it was trained to."""
        from fxdelay.learning.dida import expand_to_histories

        table = self.dida_table(run0, year)
        return expand_to_histories(table, self.config.market.with_delay(delay_s).n_pending)

    def latency_sweep(
        self,
        year: int,
        delays: Sequence[float],
        experts: dict[int, Expert],
        runs0: dict[int, DIDARun] | None = None,
    ):
        """Naive expert, DIDA and (with the decomposition) the 0-s imitator at every
        delay, each with its day-block interval, per seed and for the seed-mean."""
        market = self.market(year)
        rows = []
        for d in sorted({float(x) for x in delays}):
            for seed, expert in experts.items():
                naive = run_backtest(market, expert.table(market), delay_s=d)
                run = self.dida(seed, d, full=d == 0.0 and self.config.decompose)
                dida = run_backtest(market, self.dida_table(run, year), delay_s=d)
                row = {
                    "delay_s": d,
                    "seed": seed,
                    "naive_daily": naive.daily.to_numpy(),
                    "dida_daily": dida.daily.to_numpy(),
                    "dida_iterations": run.config.dida.iterations,
                    "dida_selected": run.selected,
                }
                if runs0 and seed in runs0:
                    imit = run_backtest(
                        market, self.imitator0_table(runs0[seed], year, d), delay_s=d
                    )
                    row["imitator0_daily"] = imit.daily.to_numpy()
                rows.append(row)
                self.say(
                    f"latency {d:g}s seed {seed}: naive {naive.stats['Return [%]']:+.2f} %, "
                    f"DIDA {dida.stats['Return [%]']:+.2f} %"
                )
        return sweep_intervals(rows, self.config.bootstrap)


@dataclass
class YearResults:
    year: int
    config: RunConfig
    market: Market
    results: dict[str, BacktestResult]
    runs: dict[int, DIDARun]
    experts: dict[int, Expert]
    sweep: pd.DataFrame | None = None
    comparison: YearComparison | None = None
    runs0: dict[int, DIDARun] = field(default_factory=dict)  # the 0-s imitators (decomposition)
    spreads: pd.DataFrame | None = None  # spread sensitivity table (see spread_sensitivity)
    # every imitator's runs, when runs with more than one exist (side by side in the report)
    imitators: dict[str, dict[int, DIDARun]] | None = None
    fill_models: pd.DataFrame | None = None  # the fill model against the line (--price-model)

    def stats_table(self) -> pd.DataFrame:
        return pd.DataFrame({k: r.stats for k, r in self.results.items()}).T


def spread_sensitivity(
    config: RunConfig,
    year: int,
    spreads_pips: Sequence[float],
    *,
    data_dir: str | Path | None = None,
    reports_root: str | Path | None = None,
    progress: Callable[[str], None] | None = _stderr,
    base: YearResults | None = None,
    retrain: bool = True,
) -> pd.DataFrame:
    """Expert, naive expert and DIDA at each spread (in pips), each with its interval.

    With ``retrain`` (the default) each spread is a full configuration of its own: FQI
    learns a different policy when trading costs more, so the experts and DIDA are
    trained (or reused from the cache) per spread, with the same seeds; the
    decomposition's 0-s imitator is skipped. Without it, the policies of ``base`` (the
    year evaluated at the configuration's own spread, required then) keep their actions
    and are replayed at each spread: what the trained policies would earn if the real
    cost were higher, in seconds instead of a training run per spread.
    ``base`` is reused at its own spread either way.
    """
    from fxdelay.market.config import PIP

    spreads = [float(x) for x in spreads_pips]
    bad = [x for x in spreads if not np.isfinite(x) or x < 0]
    if bad:
        raise ConfigError(f"spreads must be non-negative numbers of pips, got {bad[0]:g}")
    if not spreads:
        raise ConfigError("the spread table needs at least one spread")
    rows = []
    say = progress or (lambda _m: None)
    for pips in sorted(set(spreads)):
        price = round(pips * PIP, 12)
        if base is not None and base.config.market.spread == price:
            comp = base.comparison
        elif not retrain:
            if base is None:
                raise ConfigError(
                    "replaying policies at other spreads needs the base year's results"
                )
            comp = _replay_at_spread(base, price, data_dir)
        else:
            cfg = dataclasses.replace(
                config,
                market=dataclasses.replace(config.market, spread=price),
                decompose=False,
            )
            say(f"spread table: {pips:g} pip")
            yr = Pipeline(cfg, data_dir, reports_root, progress).evaluate_year(year)
            comp = yr.comparison
        assert comp is not None
        for kind in ("expert", "naive", "dida"):
            for tag in [f"seed{s}" for s in config.seeds] + ["mean"]:
                iv = comp.returns[f"{kind}_{tag}"]
                rows.append(
                    {
                        "spread_pips": pips,
                        "mode": "retrained" if retrain else "replayed",
                        "policy": kind,
                        "seed": tag.removeprefix("seed"),
                        "estimate": iv.estimate,
                        "ci_low": iv.low,
                        "ci_high": iv.high,
                        "p_value": float("nan"),
                    }
                )
        for term in ("dida_minus_naive", "dida_minus_expert"):
            for tag in [f"seed{s}" for s in config.seeds] + ["mean"]:
                iv = comp.terms[term][tag]
                rows.append(
                    {
                        "spread_pips": pips,
                        "mode": "retrained" if retrain else "replayed",
                        "policy": term,
                        "seed": tag.removeprefix("seed"),
                        "estimate": iv.estimate,
                        "ci_low": iv.low,
                        "ci_high": iv.high,
                        "p_value": iv.p_value,
                    }
                )
    return pd.DataFrame(rows)


def _replay_at_spread(base: YearResults, price: float, data_dir) -> YearComparison:
    """The base year's policies, actions unchanged, replayed with a constant spread."""
    cfg = base.config
    market = build_market(
        dataclasses.replace(cfg.market, spread=price), base.year, data_dir=data_dir
    )
    delay = cfg.market.delay_s
    daily = {}
    for key, res in base.results.items():
        acts = res.actions.reshape(base.market.n_days, base.market.steps)
        daily[key] = run_backtest(market, acts, delay_s=res.delay_s).daily.to_numpy()
    assert all(r.delay_s in (0.0, delay) for r in base.results.values())
    return compare_year(daily, cfg.seeds, cfg.bootstrap)

"""The stage cache: a run's markets, experts and DIDA runs, trained or reused.

:class:`Pipeline` holds only what the studies share: the markets of a configuration
(built once per years and fill model) and its stages, each cached under
``reports/models/`` by a hash of the configuration that defines it, so a second run
with the same configuration trains nothing. What is *done* with them (a year's
backtests, a latency sweep, the spread table, ...) is a study in
:mod:`fxdelay.studies`, which takes this cache and returns its result.
"""

from __future__ import annotations

import dataclasses
import weakref
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.manifest import config_hash
from fxdelay.common.paths import data_dir as store_dir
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
from fxdelay.market.prices import LINE
from fxdelay.runners import Job, Runner, SequentialRunner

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
    # Delayed FQI beside DIDA (fxdelay.learning.delayed_fqi): FQI whose rewards are paid at
    # the delayed fills, term (d) of the decomposition. One more FQI run per seed.
    delayed_fqi: bool = True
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
        return dataclasses.replace(self.market, price_model=LINE)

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


@dataclass(frozen=True)
class Stage:
    """One trained stage of a grid: the expert of ``seed`` (``delay_s`` None), its DIDA
    run at ``delay_s`` (``full``: the full iteration count off the main delay, see
    :meth:`RunConfig.dida_run`), or (``delayed_fqi``) its delayed FQI at ``delay_s``
    (:meth:`Pipeline.delayed_fqi`, the expert's FQI settings), under ``config``."""

    config: RunConfig
    seed: int
    delay_s: float | None = None
    full: bool = False
    delayed_fqi: bool = False

    @property
    def is_expert(self) -> bool:
        return self.delay_s is None

    @property
    def needs_expert(self) -> bool:
        """A DIDA run imitates its seed's expert: it trains after it."""
        return not self.is_expert and not self.delayed_fqi


@dataclass(frozen=True)
class _StageJob:
    """What a runner's worker needs to build a stage: picklable, paths absolute."""

    stage: Stage
    data_dir: str | None
    root: str


# The caches of this process, by (configuration hash, store, root): a job run in the
# process that asked for it (the sequential runner) uses that very cache, its markets
# and its progress; a Ray worker opens its own.
_OPEN: weakref.WeakValueDictionary[tuple[str, str, str], Pipeline] = weakref.WeakValueDictionary()


def _cache_key(config: RunConfig, data_dir, root) -> tuple[str, str, str]:
    return (config_hash(config), str(data_dir), str(Path(root).resolve()))


def _build_stage(job: _StageJob, folder: Path) -> str:
    """A runner job: train (or reuse) one stage; returns its folder."""
    s = job.stage
    pipe = _OPEN.get(_cache_key(s.config, job.data_dir, job.root))
    if pipe is None:
        pipe = Pipeline(s.config, job.data_dir, job.root)
    if s.is_expert:
        pipe.expert(s.seed)
    elif s.delayed_fqi:
        pipe.delayed_fqi(s.seed, s.delay_s)
    else:
        pipe.dida(s.seed, s.delay_s, full=s.full)
    return str(folder)


def _finished_stage(folder: Path) -> str:
    return str(folder)


class Pipeline:
    """Train-or-load every stage of a configuration: the cache every study reads."""

    def __init__(
        self,
        config: RunConfig | None = None,
        data_dir: str | Path | None = None,
        reports_root: str | Path | None = None,
        progress: Callable[[str], None] | None = _stderr,
    ) -> None:
        self.config = config or RunConfig()
        # one type for every consumer (the store's readers take a path string)
        self.data_dir = None if data_dir is None else str(data_dir)
        self.root = reports_dir(reports_root)
        self.say = progress or (lambda _m: None)
        self._markets: dict[tuple[tuple[int, ...], str], Market] = {}
        self._experts: dict[int, Expert] = {}
        _OPEN[_cache_key(self.config, self.data_dir, self.root)] = self

    def with_config(self, config: RunConfig) -> Pipeline:
        """The cache of another configuration over the same store, models and progress
        (its own markets: a market depends on the whole market configuration)."""
        return Pipeline(config, self.data_dir, self.root, self.say)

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
    def _fqi_stage(
        self,
        cfg: ExpertConfig,
        seed: int,
        tag: str,
        training: str,
        price_model: str | None = None,
    ) -> tuple[Callable[[], Expert], Callable[[Path, dict], Expert]]:
        """The build and load steps of an FQI stage (the expert, or delayed FQI under
        ``price_model``'s fills): one training and reuse path for both, told apart only
        by their configuration and the tag their lines carry."""

        def build() -> Expert:
            self.say(
                f"{tag}: {training} on {list(cfg.train_years)}, selecting on {cfg.validation_year}"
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

        return build, load

    def expert(self, seed: int, retrain: bool = False, train_missing: bool = True) -> Expert:
        """The expert of ``seed``: reused when its folder is whole, rebuilt (one line naming
        the damaged file) when not, trained when missing. Without ``train_missing``
        (commands that only evaluate) a missing or damaged expert is one error."""
        if seed in self._experts and not retrain:
            return self._experts[seed]
        cfg = self.config.expert
        folder = expert_dir(self.root, cfg, seed)

        build, load = self._fqi_stage(cfg, seed, f"expert seed {seed}", "training FQI")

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
        price_model: str = LINE,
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

        build, load = self._fqi_stage(cfg, seed, tag, "training", price_model)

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

    # -- grids -------------------------------------------------------------------------
    def stage_folder(self, stage: Stage) -> Path:
        if stage.is_expert:
            return expert_dir(self.root, stage.config.expert, stage.seed)
        if stage.delayed_fqi:
            assert stage.delay_s is not None
            cfg = delayed_fqi_config(stage.config.expert, stage.delay_s)
            return expert_dir(self.root, cfg, stage.seed)
        return stage.config.dida_run(stage.seed, stage.delay_s, full=stage.full).folder(self.root)

    def train(self, stages: Sequence[Stage], runner: Runner | None = None) -> None:
        """Train the missing ``stages`` (of any configurations over this store and
        root) as one grid through ``runner`` (default: in this process, one after the
        other): the experts (and delayed FQI) first, since each DIDA run needs its seed's
        expert. A stage
        already finished is skipped; what is trained is deterministic, so the studies
        that then read the stages give the same numbers whichever runner trained them.
        """
        runner = runner or SequentialRunner()
        local = runner.name == SequentialRunner.name
        # a worker elsewhere gets absolute paths; a job in this process, this cache's own
        store = self.data_dir if local else str(store_dir(self.data_dir).resolve())
        root = str(self.root.resolve())
        # in this process, the other configurations' jobs run in the cache already open for
        # them (its markets, its progress), else in one that reports through this cache
        caches = [
            _OPEN.get(_cache_key(c, self.data_dir, self.root)) or self.with_config(c)
            for c in {s.config for s in stages} - {self.config}
        ]
        first = [s for s in stages if not s.needs_expert]  # experts, delayed FQI
        for group in (first, [s for s in stages if s.needs_expert]):
            jobs: dict[str, Job] = {}
            for s in group:
                name = str(self.stage_folder(s).resolve().relative_to(root))
                threads = max(s.config.fqi.xgb.nthread, s.config.dida.threads)
                job = Job(name, _build_stage, _StageJob(s, store, root), _finished_stage, threads)
                jobs.setdefault(name, job)
            if jobs:
                runner.run(list(jobs.values()), Path(root))
        del caches

    # -- tables ------------------------------------------------------------------------
    def dida_table(self, run: DIDARun, year: int | str, iteration: int | None = None) -> np.ndarray:
        """DIDA's action table for ``year`` at ``iteration`` (see ``DIDARun.action_table``,
        the one place that decides it); a year the run did not tabulate is built here."""
        # a year with no tables on disk is a calendar year ("train" always has them)
        return run.action_table(year, iteration, market=lambda: self.market(int(year)))

    def imitator_runs(self, seed: int, delay_s: float | None = None) -> dict[str, DIDARun]:
        """The finished DIDA runs of ``seed`` by imitator: the same expert, market, delay
        and DIDA procedure, any imitator parameters (nothing is trained here)."""
        return find_dida_runs(self.root, self.config.dida_run(seed, delay_s))

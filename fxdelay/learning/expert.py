"""The undelayed expert: FQI trained on the training years, its iteration chosen on the
validation year, saved with everything needed to reproduce it.

The expert decides at bar boundaries with zero latency (the market's delay set to
0 s): with minute bars that is the only instant at which the state can be known
without peeking into the next bar, so it is the honest undelayed reference. DIDA
labels come from the same policy evaluated on the state at the fill instants.
"""

from __future__ import annotations

import json
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xgboost as xgb

from fxdelay.backtest.engine import run_backtest
from fxdelay.backtest.stats import score_row
from fxdelay.common.checkpoint import Checkpoint
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.integrity import DamagedFileError, check_listed, read_verified
from fxdelay.common.lock import resume_path
from fxdelay.common.manifest import (
    config_hash,
    read_json,
    staged_dir,
    to_jsonable,
    write_json_atomic,
    write_manifest,
)
from fxdelay.common.progress import Progress as ProgressBar
from fxdelay.learning.fqi import FQIConfig, FQIResult, QModel, XGBParams, fit_fqi
from fxdelay.market.config import MarketConfig, refuse_other_pair
from fxdelay.market.market import Market

Progress = Callable[[str], None]


@dataclass(frozen=True)
class ExpertConfig:
    """What defines an expert: the market, FQI's settings and the years it learns and
    is selected on.

    The market's ``delay_s`` is not part of it: the expert decides at bar closes with
    zero latency whatever the delay, so :meth:`key` (its cache folder's hash) leaves the
    delay out and one trained expert serves every delay; the delay DIDA trains under is
    ``DIDARunConfig.delay_s``. Keeping the field (rather than forcing it to 0) keeps
    every existing expert folder's hash."""

    market: MarketConfig = field(default_factory=MarketConfig)
    fqi: FQIConfig = field(default_factory=FQIConfig)
    train_years: tuple[int, ...] = (2016, 2017)
    validation_year: int = 2018
    # 0: the undelayed expert (fills at the decision). > 0: *delayed FQI*
    # (fxdelay.learning.delayed_fqi): the same FQI on the same bar-close states, its
    # rewards paid at the fills ``fill_delay_s`` later under the market's price model,
    # and its iteration chosen on the validation year under that delay
    fill_delay_s: float = 0.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.fill_delay_s <= 60.0:
            raise ConfigError(
                f"delayed FQI needs a delay in [0, 60] s (the order fills by the next "
                f"decision), got {self.fill_delay_s:g}"
            )

    def key(self) -> dict[str, Any]:
        """The parts that change the trained model (the market's delay does not; the
        fill delay of a delayed FQI does)."""
        d: dict[str, Any] = to_jsonable(self)
        d["market"].pop("delay_s", None)
        d["fqi"]["xgb"].pop("nthread", None)
        if not self.fill_delay_s:  # experts from before delayed FQI keep their folders
            d.pop("fill_delay_s", None)
        return d

    def folder_name(self) -> str:
        kind = "delayed-fqi" if self.fill_delay_s else "expert"
        return f"{kind}-{config_hash(self.key())}"


class Expert:
    """A trained FQI expert: batched greedy actions and Q-values over a whole year."""

    def __init__(
        self,
        model: QModel,
        config: ExpertConfig,
        seed: int,
        iteration: int,
        scores: list[dict[str, Any]] | None = None,
    ) -> None:
        self.model = model
        self.config = config
        self.seed = seed
        self.iteration = iteration
        self.scores = scores or []  # validation score of every FQI iteration

    @property
    def _what(self) -> str:
        kind = "the delayed FQI" if self.config.fill_delay_s else "the expert"
        return f"{kind} of seed {self.seed}"

    def q_values(self, features: np.ndarray, cost: np.ndarray, position: int) -> np.ndarray:
        """``Q(s, pos, a)`` in basis points ``(..., 3)`` for actions (-1, 0, +1)."""
        q = self.model.q_tilde(features)
        switch = np.abs(np.array([-1.0, 0.0, 1.0]) - position)
        return np.asarray(q - switch * (cost[..., None] * self.model.reward_scale))

    def table(self, market: Market) -> np.ndarray:
        """``(D, N, 3)`` action per previous position, deciding on what is known at the
        bar close (used without delay as the reference, and naively under the delay).
        A market of another pair than the expert's is refused (its state is per pair)."""
        refuse_other_pair(self._what, self.config.market, market.config)
        _, cost = market.returns_and_costs(0.0)
        return self.model.greedy_table(market.agent_features(), cost[:, :-1])

    def label_table(
        self, market: Market, delay_s: float | None = None, world: str = "bars"
    ) -> np.ndarray:
        """``(D, N, 3)`` the expert's action on the undelayed state at each fill instant,
        ``D_j + delay``: DIDA's labels (what the expert would do there, known in
        hindsight), with that state priced by label world ``world``
        (:mod:`fxdelay.market.label_worlds`; a bridge path is drawn from this expert's
        seed unless the name gives one)."""
        refuse_other_pair(self._what, self.config.market, market.config)
        delay = market.config.delay_s if delay_s is None else delay_s
        _, cost = market.returns_and_costs(delay)
        feats = market.label_features(delay, world, seed=self.seed)
        return self.model.greedy_table(feats, cost[:, :-1])


def _booster_name(k: int, ai: int) -> str:
    return f"iter{k:02d}_a{ai}.ubj"


def _save_boosters(folder: Path, models: list[QModel], first: int = 1) -> None:
    for k, m in enumerate(models, start=first):
        for ai, b in enumerate(m.boosters):
            b.save_model(folder / _booster_name(k, ai))


def _load_booster(path: Path, nthread: int) -> xgb.Booster:
    b = xgb.Booster()
    try:
        b.load_model(path)
    except xgb.core.XGBoostError:
        raise DamagedFileError(path, "XGBoost cannot read it") from None
    b.set_param({"nthread": nthread})
    return b


def expert_dir(root: Path, config: ExpertConfig, seed: int) -> Path:
    return root / "models" / config.folder_name() / f"seed{seed}"


def _checkpoint(final: Path, config: ExpertConfig, seed: int) -> Checkpoint:
    return Checkpoint(resume_path(final), {"key": config.key(), "seed": seed})


def _load_checkpoint(
    ckpt: Checkpoint, config: ExpertConfig, seed: int, say: Progress
) -> tuple[FQIResult | None, list[dict[str, Any]]]:
    """The finished FQI iterations a killed run left in ``ckpt`` (each iteration's three
    boosters, checked against the sizes and hashes recorded when it finished)."""
    try:
        state = ckpt.read()
        if state is None:
            return None, []
        history: list[dict[str, Any]] = state["history"]
        models: list[QModel] = []
        for row in history:
            k = int(row["iteration"])
            boosters = [
                _load_booster(ckpt.path(_booster_name(k, ai)), config.fqi.xgb.nthread)
                for ai in range(3)
            ]
            models.append(QModel(boosters, config.fqi.reward_scale))
    except DamagedFileError as err:
        say(f"{err.summary}: not resuming from it, FQI starts over")
        return None, []
    except (KeyError, TypeError, ValueError):
        say(f"{ckpt.index} is malformed: not resuming from it, FQI starts over")
        return None, []
    if not models:
        return None, []
    scores = [float(r["validation_return_pct"]) for r in history]
    say(f"expert seed {seed}: resuming FQI after iteration {len(models)} from {ckpt.folder}")
    return FQIResult(models, scores), history


def train_expert(
    config: ExpertConfig,
    seed: int,
    train: Market,
    validation: Market,
    root: Path,
    progress: Progress | None = None,
) -> Expert:
    """Fit FQI on ``train``, score every iteration on ``validation`` (undelayed return in %
    of the invested amount), keep the best; save all of it under ``root``.

    Each finished iteration is checkpointed (its boosters, then a progress file naming
    them with their hashes) in a hidden folder beside the stage; a run killed at any
    instant resumes after the last finished iteration and ends identical to an
    uninterrupted one. Callers hold the stage's lock (:func:`fxdelay.common.lock.stage_lock`).
    """
    say = progress or (lambda _msg: None)
    for m in (train, validation):
        refuse_other_pair(f"an expert for {config.market.symbol}", config.market, m.config)
    final = expert_dir(root, config, seed)
    ckpt = _checkpoint(final, config, seed)
    start, history = _load_checkpoint(ckpt, config, seed, say)
    if start is None:
        shutil.rmtree(ckpt.folder, ignore_errors=True)
        ckpt.files = {}
    ckpt.folder.mkdir(parents=True, exist_ok=True)
    fill = config.fill_delay_s  # 0 s: the undelayed expert; > 0: delayed FQI
    ret, cost = train.returns_and_costs(fill)
    _, vcost = validation.returns_and_costs(0.0)  # decisions price the trade at the bar close
    vfeat = validation.agent_features()
    started = time.perf_counter()
    offset = float(history[-1]["elapsed_s"]) if history else 0.0

    def score(k: int, model: QModel) -> float:
        table = model.greedy_table(vfeat, vcost[:, :-1])
        res = run_backtest(validation, table, delay_s=fill, name=f"fqi-{k}")
        row = {
            "iteration": k,
            **score_row(res.stats, "validation", "return_pct", "trades_per_day", "sharpe"),
            "elapsed_s": round(offset + time.perf_counter() - started, 2),
        }
        history.append(row)
        # checkpoint: the boosters first, then the index that vouches for them
        _save_boosters(ckpt.folder, [model], first=k)
        ckpt.commit({"history": history}, written=[_booster_name(k, ai) for ai in range(3)])
        bar.step(
            f"expert seed {seed}: FQI iteration {k}/{config.fqi.iterations}: validation "
            f"{row['validation_return_pct']:+.2f} %, {row['validation_trades_per_day']:.1f} trades/day "
            f"({row['elapsed_s']:.0f} s)"
        )
        return row["validation_return_pct"]

    bar = ProgressBar(config.fqi.iterations, f"expert seed {seed}: FQI", say, initial=len(history))
    with bar:
        result = fit_fqi(
            train.agent_features(), ret, cost, config.fqi, seed=seed, score=score, start=start
        )
    best = result.best_iteration
    with staged_dir(final) as tmp:
        _save_boosters(tmp, result.models)
        write_json_atomic(tmp / "scores.json", history)
        write_manifest(
            tmp,
            kind="fqi-expert",
            config=config,
            seed=seed,
            selected_iteration=best,
            train_days=[str(train.days[0].date()), str(train.days[-1].date())],
            validation_days=[str(validation.days[0].date()), str(validation.days[-1].date())],
            key=config.key(),
            state=config.market.state_definition(),
            train_seconds=history[-1]["elapsed_s"] if history else 0.0,
        )
    shutil.rmtree(ckpt.folder, ignore_errors=True)
    return Expert(result.models[best - 1], config, seed, best, history)


def _config_from_json(d: dict[str, Any]) -> ExpertConfig:
    fqi = dict(d["fqi"])
    fqi["xgb"] = XGBParams(**fqi["xgb"])
    return ExpertConfig(
        market=MarketConfig(**d["market"]),
        fqi=FQIConfig(**fqi),
        train_years=tuple(d["train_years"]),
        validation_year=int(d["validation_year"]),
        fill_delay_s=float(d.get("fill_delay_s", 0.0)),
    )


def load_expert(
    folder: Path,
    iteration: int | None = None,
    expect: ExpertConfig | None = None,
    manifest: dict[str, Any] | None = None,
) -> Expert:
    """Load a saved expert (the selected iteration unless one is named).

    Every file is checked against the manifest's sizes and hashes first (pass
    ``manifest`` when the folder was just verified); damage raises
    :class:`DamagedFileError` naming the file. With ``expect``, a model trained on
    another configuration is refused.
    """
    folder = Path(folder)
    if manifest is None:
        if not folder.exists():
            raise ModelError(f"no trained expert in {folder} (run `fxdelay expert train`)")
        manifest = read_verified(folder, kind="fqi-expert")
    man = manifest
    try:
        config = _config_from_json(man["config"])
        seed = int(man["seed"])
        selected = int(man["selected_iteration"])
    except (KeyError, TypeError, ValueError):
        raise DamagedFileError(folder / "manifest.json", "its configuration is malformed") from None
    if expect is not None:
        recorded = man.get("state") or man.get("key", {}).get("market", {})
        refuse_other_pair(f"the expert in {folder}", recorded, expect.market)
    if expect is not None and json.dumps(man.get("key"), sort_keys=True) != json.dumps(
        expect.key(), sort_keys=True
    ):
        raise ModelError(f"the expert in {folder} was trained with a different configuration")
    k = int(iteration or selected)
    if not 1 <= k <= config.fqi.iterations:
        raise ModelError(
            f"the expert in {folder} has FQI iterations 1-{config.fqi.iterations}, not {k}"
        )
    boosters = [
        _load_booster(check_listed(folder, man, _booster_name(k, ai)), config.fqi.xgb.nthread)
        for ai in range(3)
    ]
    scores = read_json(check_listed(folder, man, "scores.json"))
    return Expert(QModel(boosters, config.fqi.reward_scale), config, seed, k, scores)


def expert_scores(folder: Path) -> list[dict[str, Any]]:
    """The per-iteration validation scores of a saved expert (checked against its manifest)."""
    folder = Path(folder)
    scores: list[dict[str, Any]] = read_json(
        check_listed(folder, read_verified(folder, kind="fqi-expert"), "scores.json")
    )
    return scores

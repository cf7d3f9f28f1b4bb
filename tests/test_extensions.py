"""Every extension point is one class in one place plus one registry line: a third
imitator, a fifth price model and a new report section, each thrown away after its
test (registered inside the test, removed after it), each run end to end on a small
configuration of the real data."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pandas as pd
import pytest

from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.common.errors import ModelError
from fxdelay.learning.dida import BoostedParams, DIDAConfig
from fxdelay.learning.fqi import FQIConfig, XGBParams
from fxdelay.learning.imitators import (
    FeatureBlock,
    register_imitator,
    unregister_imitator,
)
from fxdelay.market import MarketConfig
from fxdelay.market.prices import (
    BarPriceModel,
    PriceModelSpec,
    register_price_model,
    shift_bars,
    unregister_price_model,
)
from fxdelay.pipeline import Pipeline, RunConfig
from fxdelay.reports import load_report, write_year_report
from fxdelay.studies import Section, YearRequest, evaluate_year, year_report
from fxdelay.studies import report as report_module
from fxdelay.studies.section import DataFile

CFG = RunConfig(
    market=MarketConfig(session_start="07:00", session_end="08:00"),
    fqi=FQIConfig(iterations=2, xgb=XGBParams(n_estimators=10, min_child_weight=200)),
    dida=DIDAConfig(iterations=2, imitator="xgboost", params=BoostedParams(rounds=4)),
    train_years=(2016,),
    validation_year=2018,
    seeds=(0,),
    decompose=False,
    bootstrap=BootstrapConfig(n_resamples=199),
)


@pytest.fixture(scope="module")
def root(eurusd_store, tmp_path_factory):
    """A models folder holding the configuration's expert and DIDA run."""
    root = tmp_path_factory.mktemp("ext")
    Pipeline(CFG, data_dir=eurusd_store, reports_root=root, progress=None).dida(0)
    return root


# -- a third imitator: one class, one register line --------------------------------------


@dataclass(frozen=True)
class MajorityParams:
    threads: int = 1


class MajorityImitator:
    """The expert's most frequent label (visit-weighted) per pending-action history and
    sign of the first market feature: a lookup table, saved as JSON."""

    name: ClassVar[str] = "majority"
    help: ClassVar[str] = "the most frequent expert label per history and feature sign"
    Params: ClassVar[type] = MajorityParams
    saves_all_iterations: ClassVar[bool] = False
    continues: ClassVar[bool] = False

    def __init__(self, params, seed: int, n_pending: int) -> None:
        self.params, self.seed, self.n_pending = params, seed, n_pending
        self.labels: np.ndarray | None = None
        self.iteration = 0

    @staticmethod
    def describe(p) -> str:
        return "majority label per history and feature sign"

    def fit(self, iteration, x, h, y, w) -> None:
        n_hist = 3**self.n_pending
        bucket = h * 2 + (np.asarray(x)[:, 0] > 0)
        votes = np.zeros((2 * n_hist, 3))
        np.add.at(votes, (bucket, np.asarray(y) + 1), w)
        self.labels = (np.argmax(votes, axis=1) - 1).astype(np.int8)
        self.iteration = iteration

    def snapshot(self) -> MajorityImitator:
        out = MajorityImitator(self.params, self.seed, self.n_pending)
        out.labels, out.iteration = self.labels, self.iteration
        return out

    def table(self, block: FeatureBlock) -> np.ndarray:
        if self.labels is None:
            raise ModelError("the majority imitator has not been fitted")
        sign = (block.flat[:, 0] > 0).astype(np.int64)  # (D * N,)
        h = np.arange(block.shape[2])
        return self.labels[h[None, :] * 2 + sign[:, None]].reshape(block.shape)

    @staticmethod
    def files(prefix: str = "") -> list[str]:
        return [f"{prefix}majority.json"]

    def save(self, folder: Path, prefix: str = "") -> list[str]:
        (name,) = self.files(prefix)
        assert self.labels is not None
        body = {"iteration": self.iteration, "labels": self.labels.tolist()}
        (Path(folder) / name).write_text(json.dumps(body))
        return [name]

    @classmethod
    def load(cls, folder, params, seed, n_pending, iteration, prefix: str = ""):
        (name,) = cls.files(prefix)
        body = json.loads((Path(folder) / name).read_text())
        if body["iteration"] != iteration:
            raise ModelError(f"kept iteration {body['iteration']}, not {iteration}")
        out = cls(params, seed, n_pending)
        out.labels, out.iteration = np.array(body["labels"], np.int8), iteration
        return out


@pytest.fixture
def majority():
    register_imitator(MajorityImitator)
    yield MajorityImitator
    unregister_imitator(MajorityImitator.name)


def test_a_third_imitator_is_one_class_and_one_line(majority, root, eurusd_store):
    cfg = dataclasses.replace(CFG, dida=DIDAConfig(iterations=2, imitator="majority"))
    pipe = Pipeline(cfg, data_dir=eurusd_store, reports_root=root, progress=None)
    run = pipe.dida(0)  # trained by DIDA through the registry, saved, read back
    assert run.config.dida.imitator == "majority" and len(run.scores) == 2
    market = pipe.market(2019)
    fresh = run.model().table(FeatureBlock(market.agent_features(), 1))
    assert np.array_equal(run.action_table(2019), fresh)  # the stored table is the model's
    assert set(np.unique(fresh)) <= {-1, 0, 1}
    # the report puts it beside the boosted imitator, with the same expert and market
    report = year_report(pipe, YearRequest(2019))
    side = report.get("imitators")
    assert side is not None and set(side.runs) == {"majority", "xgboost"}
    row = side.table.set_index("imitator").loc["majority"]
    assert row["return_2019_pct"] == pytest.approx(
        report.year.results["dida_seed0"].stats["Return [%]"]
    )


# -- a fifth price model: one class, one register line -----------------------------------


@dataclass(frozen=True)
class StepPriceModel(BarPriceModel):
    """Fills at the bar's open in its first half and at its close in its second."""

    name: str = "step"

    def inside_fill(self, grid, whole, frac):
        return shift_bars(grid.open if frac < 0.5 else grid.close, whole)


@pytest.fixture
def step_model():
    spec = register_price_model(
        PriceModelSpec(
            "step", "open, then close after half a bar", None, lambda s, **_: StepPriceModel()
        )
    )
    yield spec
    unregister_price_model(spec.name)


def test_a_fifth_price_model_is_one_class_and_one_line(step_model, root, eurusd_store):
    """Under "step" a 10-s order fills at the bar's open, exactly where an undelayed one
    fills on the line: the naive expert under step earns the undelayed expert's return,
    replayed by the fill-model study without retraining anything."""
    market = dataclasses.replace(CFG.market, price_model="step")
    said: list[str] = []
    pipe = Pipeline(
        dataclasses.replace(CFG, market=market),
        data_dir=eurusd_store,
        reports_root=root,
        progress=said.append,
    )
    report = year_report(pipe, YearRequest(2019))
    assert not any("training" in m or "iterations on" in m for m in said)
    fills = report.get("fill_models").table.set_index(["policy", "model"])
    expert_line = fills.loc[("expert (no delay) seed 0", "line"), "return_bp"]
    assert fills.loc[("naive (10s) seed 0", "step"), "return_bp"] == pytest.approx(
        expert_line, rel=1e-12
    )
    assert fills.loc[("naive (10s) seed 0", "line"), "return_bp"] != pytest.approx(expert_line)
    yr = report.year
    assert yr.results["naive_seed0"].stats["Return [%]"] == pytest.approx(
        yr.results["expert_seed0"].stats["Return [%]"], rel=1e-12
    )


# -- a new report section: one object, one line in SECTIONS ------------------------------


@dataclass(frozen=True)
class Exposure:
    """Share of the session each policy holds a position."""

    table: pd.DataFrame

    @property
    def section(self) -> Section:
        return Section(
            "Exposure",
            "<p>Time in the market, {{ n }} policies.</p>{{ table(t, '{:.1f}') }}",
            {"n": len(self.table), "t": self.table},
            files=(DataFile("exposure.csv", self.table, index=True),),
            payload={"exposure": self.table["exposure_pct"].to_dict()},
        )


def exposure(cache, yr, request) -> Exposure:
    pct = {k: 100 * float(np.mean(r.actions != 0)) for k, r in yr.results.items()}
    return Exposure(pd.DataFrame({"exposure_pct": pct}))


def test_a_new_report_section_is_one_object_and_one_line(root, eurusd_store, monkeypatch):
    monkeypatch.setattr(report_module, "SECTIONS", (*report_module.SECTIONS, exposure))
    pipe = Pipeline(CFG, data_dir=eurusd_store, reports_root=root, progress=None)
    report = year_report(pipe, YearRequest(2019))
    out = write_year_report(report.sections, root / "2019-exposure")
    html = (out / "report.html").read_text()
    assert (
        "<h2>Exposure</h2>" in html and "Time in the market, 7 policies." in html
    )  # + delayed FQI
    table = pd.read_csv(out / "exposure.csv", index_col=0)
    stats = pd.read_csv(out / "stats.csv", index_col=0)
    assert table.loc["flat", "exposure_pct"] == 0 and table.loc["long", "exposure_pct"] == 100
    np.testing.assert_allclose(table["exposure_pct"], stats.loc[table.index, "Exposure Time [%]"])
    assert json.loads((out / "stats.json").read_text())["exposure"]["long"] == 100
    assert "exposure.csv" in load_report(out).manifest["files"]  # checked like every file


def test_the_section_list_is_read_when_the_report_is_built(root, eurusd_store):
    """Without the throw-away section, the same report has none of it."""
    pipe = Pipeline(CFG, data_dir=eurusd_store, reports_root=root, progress=None)
    names = [s.title for s in year_report(pipe, YearRequest(2019)).sections]
    assert "Exposure" not in names and "Statistics" in names
    assert evaluate_year(pipe, 2019).results.keys() == {
        "expert_seed0",
        "naive_seed0",
        "dida_seed0",
        "flat",
        "long",
        "short",
    }

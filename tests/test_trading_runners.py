"""The trading grids run through the runners of ``fxdelay.runners``: a two-seed grid
(experts, then DIDA at two delays) trained as Ray tasks gives the sequential runner's
numbers exactly, and a finished grid is only read back."""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from fxdelay.backtest.uncertainty import BootstrapConfig
from fxdelay.learning.dida import BoostedParams, DIDAConfig
from fxdelay.learning.fqi import FQIConfig, XGBParams
from fxdelay.market import MarketConfig
from fxdelay.pipeline import Pipeline, RunConfig
from fxdelay.runners import SequentialRunner, make_runner
from fxdelay.runners.base import ray_available
from fxdelay.studies import YearRequest, year_report
from fxdelay.studies.report import plan

GRID = RunConfig(
    market=MarketConfig(session_start="07:00", session_end="08:00"),
    fqi=FQIConfig(iterations=2, xgb=XGBParams(n_estimators=10, min_child_weight=200, nthread=1)),
    dida=DIDAConfig(iterations=2, imitator="xgboost", params=BoostedParams(rounds=4, threads=1)),
    train_years=(2016,),
    validation_year=2018,
    seeds=(0, 1),
    decompose=False,
    sweep_iterations=2,
    bootstrap=BootstrapConfig(n_resamples=199),
)
REQUEST = YearRequest(2019, delays=(10.0, 30.0))


def _report(root, store, runner, said=None):
    pipe = Pipeline(
        GRID, data_dir=store, reports_root=root, progress=said.append if said is not None else None
    )
    return pipe, year_report(pipe, REQUEST, runner=runner)


def test_the_plan_names_every_stage_once_per_folder(eurusd_store, tmp_path):
    pipe = Pipeline(GRID, data_dir=eurusd_store, reports_root=tmp_path, progress=None)
    stages = plan(pipe, REQUEST)
    folders = {pipe.stage_folder(s) for s in stages}
    # 2 experts, 2 DIDA runs at the main delay (10 s, also the sweep's), 2 at 30 s, and
    # the 2 delayed FQI runs of the year's table (term (d))
    assert len(folders) == 8 and sum(s.is_expert for s in stages) == 2
    assert sum(s.delayed_fqi for s in stages) == 2 and all(
        f.is_relative_to(tmp_path) for f in folders
    )


def test_a_two_seed_grid_on_local_ray_gives_the_sequential_numbers(eurusd_store, tmp_path):
    if not ray_available():
        if os.environ.get("CI") == "true":
            pytest.fail("Ray is missing; CI installs the [ray] extra")
        pytest.skip("Ray is not installed (pip install -e '.[ray]')")
    said: list[str] = []
    seq_pipe, seq = _report(tmp_path / "seq", eurusd_store, SequentialRunner(), said)
    assert sum("training FQI" in m for m in said) == 2  # the grid trained here, in process
    ray_pipe, ray = _report(tmp_path / "ray", eurusd_store, make_runner("ray", num_cpus=2))
    assert {"dfqi_seed0", "dfqi_seed1"} <= set(ray.year.results)  # trained on Ray too
    pd.testing.assert_frame_equal(ray.year.stats_table(), seq.year.stats_table(), check_exact=True)
    pd.testing.assert_frame_equal(
        ray.get("latency").table, seq.get("latency").table, check_exact=True
    )
    for s in GRID.seeds:
        for delay in (10.0, 30.0):
            a, b = seq_pipe.dida(s, delay), ray_pipe.dida(s, delay)
            assert a.selected == b.selected and a.folder != b.folder
            assert np.array_equal(a.tables(2019), b.tables(2019))
    # every stage the Ray workers wrote is finished and whole: a rerun only reads it back
    again: list[str] = []
    _report(tmp_path / "ray", eurusd_store, make_runner("ray", num_cpus=2), again)
    assert not any("training" in m or "iterations on" in m for m in again), again

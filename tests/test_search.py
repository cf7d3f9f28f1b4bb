"""The FQI search: scored on the validation year only, checkpointed, resumable, plotted."""

from __future__ import annotations

import dataclasses

import pytest

from fxdelay.common.errors import ConfigError
from fxdelay.learning.fqi import FQIConfig, XGBParams
from fxdelay.learning.search import (
    Candidate,
    best_candidate,
    default_grid,
    run_search,
    second_stage,
    summarise,
)
from fxdelay.market import MarketConfig
from fxdelay.reports.search import plot_search

MARKET = MarketConfig(session_start="07:00", session_end="08:00")
FQI = FQIConfig(xgb=XGBParams(n_estimators=5, min_child_weight=200, nthread=1))


def test_search_checkpoints_resumes_and_summarises(eurusd_store, tmp_path):
    cands = [Candidate(iterations=4, window=10), Candidate(iterations=4, window=10, gamma=0.5)]
    said: list[str] = []
    kw = dict(market=MARKET, fqi=FQI, train_years=(2016,), data_dir=eurusd_store)
    scores = run_search(cands, [0], tmp_path, progress=said.append, **kw)
    assert len(said) == 2 and len(scores) == 2 * 4
    assert (tmp_path / "manifest.json").exists()
    again: list[str] = []
    assert len(run_search(cands, [0], tmp_path, progress=again.append, **kw)) == 8
    assert again == []  # every (candidate, seed) was checkpointed
    shorter = [dataclasses.replace(c, iterations=3) for c in cands]
    assert len(run_search(shorter, [0], tmp_path, progress=again.append, **kw)) == 8
    assert again == []  # a longer run of the same setting holds the shorter one
    summary = summarise(scores, (4,))
    assert len(summary) == 2
    top = best_candidate(summary, min_seeds=1)
    with pytest.raises(ConfigError):
        best_candidate(summary)  # one seed is not enough to choose a default
    assert top["score"] == summary["score"].max()
    g = scores[scores["name"] == cands[0].name]
    assert summary.set_index("candidate").loc[
        f"{cands[0].name.rsplit('_k', 1)[0]}_K4", "score"
    ] == (pytest.approx(g[g["iteration"] >= 2]["validation_return_pct"].mean()))
    out = plot_search(scores, summary, "search", tmp_path / "search.png")
    assert out.stat().st_size > 1000


def test_candidates_differing_only_in_state_get_their_own_features(eurusd_store, tmp_path):
    cands = [
        Candidate(iterations=3, window=10),
        Candidate(iterations=3, window=10, state="returns"),
    ]
    kw = dict(market=MARKET, fqi=FQI, train_years=(2016,), data_dir=eurusd_store)
    scores = run_search(cands, [0], tmp_path, **kw)
    by = scores.pivot_table(index="iteration", columns="state", values="validation_return_pct")
    assert not (by["lags"] == by["returns"]).all()


def test_grid_is_documented_and_refuses_bad_candidates():
    grid = default_grid()
    assert grid[0] == Candidate() and len({c.name for c in grid}) == len(grid)
    changed = [
        {f.name for f in dataclasses.fields(c) if getattr(c, f.name) != getattr(grid[0], f.name)}
        for c in grid[1:]
    ]
    assert all(len(c) == 1 for c in changed)  # one dimension at a time
    stage2 = second_stage(Candidate(window=15, iterations=6))
    assert {c.max_depth for c in stage2} == {2, 4, 6} and {c.window for c in stage2} == {5, 15}
    assert all(c.iterations == 6 for c in stage2)
    with pytest.raises(ConfigError):
        Candidate(iterations=2)
    with pytest.raises(ConfigError):
        run_search([Candidate()], [0], "unused", train_years=(2018,), validation_year=2018)

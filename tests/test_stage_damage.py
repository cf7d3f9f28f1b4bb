"""A damaged cache on the real data: each stage rebuilds itself, says so in one line
naming the file, and gives the undamaged run's results; where the command cannot
rebuild, one sentence and exit 2."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pandas as pd
import pytest
from stage_helpers import TINY, TINY_ARGS, stores

from fxdelay.cli.main import main
from fxdelay.common.integrity import DamagedFileError, read_verified
from fxdelay.common.lock import resume_path
from fxdelay.learning.expert import expert_dir
from fxdelay.pipeline import Pipeline
from fxdelay.reports import load_report, write_year_report
from fxdelay.studies import YearRequest, evaluate_year, year_report


@pytest.fixture(scope="module")
def base(eurusd_store, tmp_path_factory):
    root = tmp_path_factory.mktemp("cache")
    pipe = Pipeline(TINY, data_dir=eurusd_store, reports_root=root, progress=None)
    report = year_report(pipe, YearRequest(2019))
    write_year_report(report.sections, root / "2019")
    return pipe, report.year, root


def _copy(base, tmp_path):
    pipe, _, root = base
    dest = tmp_path / "reports"
    shutil.copytree(root, dest)
    said: list[str] = []
    again = Pipeline(TINY, data_dir=pipe.data_dir, reports_root=dest, progress=said.append)
    again._markets = pipe._markets  # the same years' markets: only the cache is under test
    return again, dest, said


def _expert_folder(root):
    return expert_dir(root, TINY.expert, 0)


def _dida_folder(root):
    return TINY.dida_run(0).folder(root)


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _garble(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))


CASES = {
    # the issue's two reports: a truncated selected booster, an invalid DIDA manifest
    "expert model": (
        lambda r: _expert_folder(r) / f"iter{_selected(r):02d}_a1.ubj",
        _truncate,
        "expert",
    ),
    "expert scores": (lambda r: _expert_folder(r) / "scores.json", _garble, "expert"),
    "expert manifest": (
        lambda r: _expert_folder(r) / "manifest.json",
        lambda p: p.unlink(),
        "expert",
    ),
    "DIDA manifest": (
        lambda r: _dida_folder(r) / "manifest.json",
        lambda p: p.write_text("{"),
        "DIDA",
    ),
    "DIDA table": (lambda r: _dida_folder(r) / "tables_2019.npz", _garble, "DIDA"),
    "DIDA model": (lambda r: _dida_folder(r) / "imitator.ubj", _truncate, "DIDA"),
    "DIDA scores": (lambda r: _dida_folder(r) / "scores.json", lambda p: p.unlink(), "DIDA"),
}


def _selected(root):
    return read_verified(_expert_folder(root))["selected_iteration"]


@pytest.mark.parametrize("case", list(CASES))
def test_damaged_file_rebuilds_the_stage_identically(base, tmp_path, case):
    where, damage, stage = CASES[case]
    pipe, yr, _ = base
    again, dest, said = _copy(base, tmp_path)
    path = where(dest)
    damage(path)
    yr2 = evaluate_year(again, 2019)
    notes = [m for m in said if "is damaged (" in m]
    assert len(notes) == 1, said
    assert str(path) in notes[0] and f"rebuilding {stage} seed 0" in notes[0]
    pd.testing.assert_frame_equal(yr2.stats_table(), yr.stats_table())
    assert (yr2.runs[0].tables(2019) == yr.runs[0].tables(2019)).all()
    # the rebuilt stages are whole again: the next run only reuses them
    read_verified(_expert_folder(dest))
    read_verified(_dida_folder(dest))


def test_the_issue_cases_end_in_no_traceback_from_the_cli(base, tmp_path, capsys):
    """Truncated booster and invalid DIDA manifest through `fxdelay backtest`: exit 0,
    one line each naming the file, the same statistics."""
    pipe, yr, _ = base
    _, dest, _ = _copy(base, tmp_path)
    booster = _expert_folder(dest) / f"iter{_selected(dest):02d}_a1.ubj"
    _truncate(booster)
    (_dida_folder(dest) / "manifest.json").write_text("{ not json")
    args = ["backtest", "--year", "2019", *stores(pipe.data_dir, dest), *TINY_ARGS]
    assert main(args) == 0
    err = capsys.readouterr().err
    damaged = [line for line in err.splitlines() if "is damaged (" in line]
    assert len(damaged) == 2 and "Traceback" not in err
    assert str(booster) in damaged[0] and "manifest.json" in damaged[1]
    stats = pd.read_csv(dest / "2019" / "stats.csv", index_col=0)
    assert np.allclose(stats["Return [%]"], yr.stats_table()["Return [%]"].astype(float))


def test_a_command_that_cannot_rebuild_says_so_in_one_sentence(base, tmp_path, capsys):
    """`expert evaluate` never trains: a damaged expert is exit 2, one sentence naming the
    file and how to rebuild it."""
    pipe, _, _ = base
    _, dest, _ = _copy(base, tmp_path)
    booster = _expert_folder(dest) / f"iter{_selected(dest):02d}_a0.ubj"
    booster.write_bytes(b"")
    args = ["expert", "evaluate", "--year", "2019", *stores(pipe.data_dir, dest), *TINY_ARGS]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fxdelay: error:") and len(err.splitlines()) == 1
    assert str(booster) in err and "0 bytes" in err and "fxdelay expert train" in err
    assert booster.stat().st_size == 0  # nothing was touched


def test_a_damaged_report_is_refused_by_name_and_rewritten_by_backtest(base, tmp_path, capsys):
    pipe, yr, _ = base
    _, dest, _ = _copy(base, tmp_path)
    stats = dest / "2019" / "stats.csv"
    _garble(stats)
    with pytest.raises(DamagedFileError, match="stats.csv is damaged"):
        load_report(dest / "2019")
    assert main(["backtest", "--year", "2019", *stores(pipe.data_dir, dest), *TINY_ARGS]) == 0
    rep = load_report(dest / "2019")
    assert set(rep.policies) == set(yr.results)
    assert "waiting" not in capsys.readouterr().err


class _Stop(Exception):
    pass


def _stop_at(text, said):
    def say(msg):
        said.append(msg)
        if text in msg:
            raise _Stop(msg)

    return say


@pytest.mark.parametrize(
    "stop, bad, stage",
    [
        ("FQI iteration 2/4", "iter02_a1.ubj", "FQI"),
        ("delay 10s: iteration 2/4", "state002.npz", "DIDA"),
    ],
)
def test_a_damaged_checkpoint_is_not_resumed_from(base, tmp_path, stop, bad, stage):
    """A run interrupted after iteration 2 leaves a checkpoint; one of its files damaged,
    the next run says so in one line, starts the stage over and ends identical."""
    pipe, yr, _ = base
    said: list[str] = []
    run = Pipeline(TINY, data_dir=pipe.data_dir, reports_root=tmp_path, progress=None)
    run._markets = pipe._markets
    run.say = _stop_at(stop, said)
    with pytest.raises(_Stop):
        evaluate_year(run, 2019)
    folder = _expert_folder(tmp_path) if stage == "FQI" else _dida_folder(tmp_path)
    ckpt = resume_path(folder)
    assert not folder.exists() and (ckpt / bad).is_file()
    _garble(ckpt / bad)
    said.clear()
    again = Pipeline(TINY, data_dir=pipe.data_dir, reports_root=tmp_path, progress=said.append)
    again._markets = pipe._markets
    yr2 = evaluate_year(again, 2019)
    notes = [m for m in said if "is damaged (" in m]
    assert len(notes) == 1 and bad in notes[0] and f"{stage} starts over" in notes[0], said
    assert not any("resuming FQI after" in m or "resuming after" in m for m in said)
    pd.testing.assert_frame_equal(yr2.stats_table(), yr.stats_table())
    assert not ckpt.exists()


def test_extra_trees_dida_resumes_identically(base, tmp_path):
    """The paper's imitator refits a forest each iteration: a run stopped after iteration
    2 resumes from the visit counts, the generator's state and the best forest so far,
    and ends with the uninterrupted run's tables and selected forest."""
    from fxdelay.learning.dida import DIDAConfig, predict_table
    from fxdelay.learning.imitators import ExtraTreesParams

    pipe, _, root = base
    trees = DIDAConfig(
        iterations=4,
        imitator="extra-trees",
        params=ExtraTreesParams(n_estimators=6, threads=1),
    )
    cfg = dataclasses.replace(TINY, dida=trees)
    runs = {}
    for name, stop in (("whole", None), ("stopped", "delay 10s: iteration 2/4")):
        dest = tmp_path / name
        shutil.copytree(
            root / "models" / TINY.expert.folder_name(), dest / "models" / TINY.expert.folder_name()
        )
        said: list[str] = []
        p = Pipeline(cfg, data_dir=pipe.data_dir, reports_root=dest, progress=said.append)
        p._markets = pipe._markets
        if stop:
            p.say = _stop_at(stop, said)
            with pytest.raises(_Stop):
                p.dida(0)
            p.say = said.append
        runs[name] = p.dida(0)
        assert bool(stop) == any("resuming after iteration 2" in m for m in said), said
    a, b = runs["whole"], runs["stopped"]
    assert a.selected == b.selected
    for year in ("train", 2018, 2019):
        assert (a.tables(year) == b.tables(year)).all()
    # the kept forest itself: the same actions on a year it was not tabulated on
    x = pipe.market(2017).agent_features()
    assert (predict_table(a.model(), x, 1) == predict_table(b.model(), x, 1)).all()

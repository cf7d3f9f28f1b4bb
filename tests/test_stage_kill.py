"""Runs killed with SIGKILL mid-stage resume from the last finished iteration and end
identical to an uninterrupted run; two processes on one reports folder take turns."""

from __future__ import annotations

import json
import select
import signal
import time

import numpy as np
import pandas as pd
import pytest
from stage_helpers import TINY, TINY_ARGS, cli, stores

from fxdelay.common.integrity import read_verified
from fxdelay.common.lock import resume_path, stage_lock
from fxdelay.learning.expert import expert_dir


def _expert(root):
    return expert_dir(root, TINY.expert, 0)


def _dida(root):
    return TINY.dida_run(0).folder(root)


def _hashes(folder, suffix):
    files = read_verified(folder)["files"]
    return {k: v["sha256"] for k, v in files.items() if k.endswith(suffix)}


def _tables(folder):
    out = {}
    for name in read_verified(folder)["files"]:
        if name.endswith(".npz"):
            with np.load(folder / name) as z:
                out[name] = z["tables"]
    return out


def _validation(folder):
    return [r["validation_return_pct"] for r in json.loads((folder / "scores.json").read_text())]


@pytest.fixture(scope="module")
def uninterrupted(eurusd_store, tmp_path_factory):
    root = tmp_path_factory.mktemp("whole")
    res = cli("backtest", "--year", "2019", *stores(eurusd_store, root), *TINY_ARGS)
    assert res.returncode == 0, res.stderr
    return root


def test_sigkill_in_expert_train_resumes_identically(uninterrupted, eurusd_store, tmp_path):
    args = ("expert", "train", *stores(eurusd_store, tmp_path), *TINY_ARGS)
    killed = cli(*args, kill_at="FQI iteration 2/4")
    assert killed.returncode == -signal.SIGKILL
    assert not _expert(tmp_path).exists()  # nothing looks finished
    assert resume_path(_expert(tmp_path)).is_dir()
    again = cli(*args)
    assert again.returncode == 0, again.stderr
    assert "resuming FQI after iteration 2" in again.stderr
    assert "FQI iteration 1/4" not in again.stderr and "FQI iteration 3/4" in again.stderr
    assert not resume_path(_expert(tmp_path)).exists()
    whole, resumed = _expert(uninterrupted), _expert(tmp_path)
    assert _hashes(resumed, ".ubj") == _hashes(whole, ".ubj")  # byte-identical boosters
    assert _validation(resumed) == _validation(whole)
    assert (
        read_verified(resumed)["selected_iteration"] == read_verified(whole)["selected_iteration"]
    )


def test_sigkill_in_dida_train_resumes_identically(uninterrupted, eurusd_store, tmp_path):
    args = ("dida", "train", *stores(eurusd_store, tmp_path), *TINY_ARGS)
    killed = cli(*args, kill_at="delay 10s: iteration 2/4")
    assert killed.returncode == -signal.SIGKILL
    assert _expert(tmp_path).is_dir() and not _dida(tmp_path).exists()
    again = cli(*args)
    assert again.returncode == 0, again.stderr
    assert "resuming after iteration 2" in again.stderr
    assert "iteration 2/4" not in again.stderr and "iteration 3/4" in again.stderr
    whole, resumed = _dida(uninterrupted), _dida(tmp_path)
    a, b = _tables(whole), _tables(resumed)
    assert a.keys() == b.keys() and all((a[k] == b[k]).all() for k in a)
    assert _hashes(resumed, ".ubj") == _hashes(whole, ".ubj")
    assert _validation(resumed) == _validation(whole)
    assert (
        read_verified(resumed)["selected_iteration"] == read_verified(whole)["selected_iteration"]
    )


def test_a_second_process_waits_for_the_lock_and_says_so(uninterrupted, eurusd_store, tmp_path):
    """The test holds the expert's lock; `expert train` says it waits, and finishes
    (reusing nothing, training once) when the lock is let go."""
    with stage_lock(_expert(tmp_path)):
        proc = cli("expert", "train", *stores(eurusd_store, tmp_path), *TINY_ARGS, wait=False)
        seen, deadline = "", time.monotonic() + 120
        while "waiting for another fxdelay process" not in seen and time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stderr], [], [], 1.0)
            if ready:
                seen += proc.stderr.readline()
        assert "waiting for another fxdelay process" in seen, seen
        assert str(_expert(tmp_path)) in seen
        assert proc.poll() is None  # still waiting while the lock is held
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert _hashes(_expert(tmp_path), ".ubj") == _hashes(_expert(uninterrupted), ".ubj")


def test_two_backtests_on_one_reports_folder(uninterrupted, eurusd_store, tmp_path):
    """Two `fxdelay backtest` at once: each stage is trained once (the other process
    waits, then reuses it), the report is whole, and the numbers are the same."""
    args = ("backtest", "--year", "2019", *stores(eurusd_store, tmp_path), *TINY_ARGS)
    procs = [cli(*args, wait=False) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    err = "".join(e for _, e in outs)
    assert err.count("training FQI") == 1
    assert err.count("delay 10s: 4 iterations on") == 1
    assert "is damaged" not in err
    expected = pd.read_csv(uninterrupted / "2019" / "stats.csv", index_col=0)
    got = pd.read_csv(tmp_path / "2019" / "stats.csv", index_col=0)
    pd.testing.assert_frame_equal(got, expected)
    read_verified(tmp_path / "2019")
    leftovers = [p.name for p in tmp_path.rglob(".*") if not p.name.endswith(".lock")]
    assert leftovers == [], leftovers


def test_backtest_killed_from_outside_resumes_identically(uninterrupted, eurusd_store, tmp_path):
    """`fxdelay backtest` SIGKILLed by another process the moment it reports DIDA's first
    iteration (wherever it has got to by then): no report, no DIDA folder that looks
    finished, and the rerun ends with the uninterrupted run's numbers."""
    args = ("backtest", "--year", "2019", *stores(eurusd_store, tmp_path), *TINY_ARGS)
    proc = cli(*args, wait=False)
    seen, deadline = "", time.monotonic() + 240
    while "delay 10s: iteration 1/4" not in seen and time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 1.0)
        if ready:
            seen += proc.stderr.readline()
    proc.kill()  # SIGKILL
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL, seen
    assert not (tmp_path / "2019").exists()
    assert not _dida(tmp_path).exists() or read_verified(_dida(tmp_path))
    again = cli(*args)
    assert again.returncode == 0, again.stderr
    assert "resuming after iteration" in again.stderr or "reusing" in again.stderr
    expected = pd.read_csv(uninterrupted / "2019" / "stats.csv", index_col=0)
    got = pd.read_csv(tmp_path / "2019" / "stats.csv", index_col=0)
    pd.testing.assert_frame_equal(got, expected)

"""The runner seam: an interrupted sweep reruns only unfinished trials; Ray runs the same
sweep (local instance, 2 CPUs) to the same files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from fxdelay.common.errors import ConfigError
from fxdelay.control.envs import LQG_ID, TaskSpec
from fxdelay.control.experiments import SweepConfig, run_sweep
from fxdelay.runners import Job, SequentialRunner, is_finished, make_runner
from fxdelay.runners.base import ray_available

TINY = {"iterations": 2, "steps_per_iter": 200, "n_envs": 2, "net_arch": (8,)}


def _sweep(seeds: tuple[int, ...] = (0, 1)) -> SweepConfig:
    return SweepConfig(
        tasks=(TaskSpec(LQG_ID, delay=1, episode_length=40),),
        methods=("dida",),
        seeds=seeds,
        dida=TINY,
        eval_episodes=2,
    )


def _write(config: dict, folder: Path) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "ran").write_text("x")
    (folder / "manifest.json").write_text("{}")
    return config["value"] * 10


def _read(folder: Path) -> str:
    return "loaded"


def test_sequential_runner_skips_finished_jobs(tmp_path: Path) -> None:
    jobs = [Job(f"j{v}", _write, {"value": v}, _read) for v in (1, 2)]
    assert SequentialRunner().run(jobs[:1], tmp_path) == [10]
    assert is_finished(tmp_path / "j1") and not is_finished(tmp_path / "j2")
    assert SequentialRunner().run(jobs, tmp_path) == ["loaded", 20]
    with pytest.raises(ConfigError, match="unique"):
        SequentialRunner().run([jobs[0], jobs[0]], tmp_path)


def test_interrupted_sweep_resumes_only_unfinished_trials(tmp_path: Path) -> None:
    run_sweep(_sweep(seeds=(0,)), tmp_path)  # "interrupted" after seed 0's trials
    done = tmp_path / "trials" / "LinearGaussian-d1" / "dida" / "seed0" / "manifest.json"
    stamp = done.stat().st_mtime_ns
    seen: list[str] = []
    run_sweep(_sweep(), tmp_path, log=seen.append)
    assert done.stat().st_mtime_ns == stamp  # seed 0 was read back, not rerun
    res = json.loads((tmp_path / "LinearGaussian-d1" / "results.json").read_text())
    assert res["methods"]["dida"]["seeds"] == [0, 1]
    assert len(seen) == 5  # header + 4 trial lines


def test_report_only_aggregates_what_finished(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no finished trials"):
        run_sweep(_sweep(), tmp_path, report_only=True)
    run_sweep(_sweep(seeds=(1,)), tmp_path)
    (tasks,) = run_sweep(_sweep(seeds=(0, 1)), tmp_path, report_only=True)
    assert tasks.seeds == (1,) and tasks.methods["dida"].seeds == (1,)
    assert not (tmp_path / "trials" / "LinearGaussian-d1" / "dida" / "seed0").exists()


def test_runner_registry() -> None:
    assert make_runner("sequential").name == "sequential"
    assert make_runner("auto").name == ("ray" if ray_available() else "sequential")
    with pytest.raises(ConfigError):
        make_runner("slurm")


def test_sweep_on_local_ray_with_two_cpus(tmp_path: Path) -> None:
    if not ray_available():
        import os

        if os.environ.get("CI") == "true":
            pytest.fail("Ray is missing; CI installs the [ray] extra")
        pytest.skip("Ray is not installed (pip install -e '.[ray]')")
    seq = tmp_path / "seq"
    ray_root = tmp_path / "ray"
    run_sweep(_sweep(), seq)
    run_sweep(_sweep(), ray_root, runner=make_runner("ray", num_cpus=2))
    a = json.loads((seq / "LinearGaussian-d1" / "results.json").read_text())
    b = json.loads((ray_root / "LinearGaussian-d1" / "results.json").read_text())
    # the same trials, each with one torch thread: the same numbers, whichever backend
    for res in (a, b):
        res["methods"]["dida"].pop("seconds")
    assert a["methods"] == b["methods"] and a["references"] == b["references"]
    assert (ray_root / "LinearGaussian-d1" / "returns_vs_steps.png").exists()
    # the manifest says where the trials ran: the local instance of 2 CPUs, one node
    runner = json.loads((ray_root / "manifest.json").read_text())["runner"]
    assert runner["name"] == "ray" and runner["address"] == "local"
    assert runner["nodes"] == 1 and runner["cluster_cpus"] == 2.0
    assert json.loads((seq / "manifest.json").read_text())["runner"] == {"name": "sequential"}

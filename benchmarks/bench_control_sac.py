"""Delayed-baseline training speed on one delayed MuJoCo task, side by side in one run.

Run: ``python benchmarks/bench_control_sac.py [--env HalfCheetah-v5] [--sac-steps 1000]
[--sbx-python PATH]``. One thread per implementation (the box is shared). Measured:

- **SB3 SAC**, the baselines' implementation (``train_freq=1``, one gradient step per env
  step, SB3's defaults: ``[256, 256]``, batch 256);
- **SB3 SAC, "train every 50 steps"** (``train_freq=50, gradient_steps=50``): the same
  number of gradient steps in bursts, as the paper's baselines were run;
- **SBX SAC** (JAX, ``sbx-rl``) with SB3's default hyper-parameters, when ``--sbx-python``
  names an interpreter that has it. It is not a dependency of fxdelay: ``sbx-rl`` 0.28 pulls
  jax/jaxlib 0.10, flax, optax, tfp-nightly and orbax-checkpoint (which brings gcsfs and the
  Google Cloud storage clients), about 45 packages, no CUDA and no second torch. The
  measured run used a separate venv (``python -m venv``, a ``.pth`` line pointing at the
  project venv's site-packages for torch/SB3, then ``pip install sbx-rl``);
- **SB3-contrib TRPO** (SB3's defaults, 2,048-step rollouts).

Each SAC variant first collects ``learning_starts`` = 500 random steps (not timed), then
times ``--sac-steps`` training steps; TRPO times ``--trpo-steps`` steps (whole rollouts and
updates). All act on the A- (augmented-state) form of the delayed task at delay 5.

``--repeats`` rounds (default 3) time every implementation once each, in an order that
rotates from round to round, so that a change in the box's load falls on all of them
alike. Each round's timings are kept (``runs``), and the figures the docs print are
derived from them: the mean rate per CPU-second and, per round, the ratio to SB3 SAC of
the same round (paired, so a t interval over rounds says whether a speed-up is more than
the box's noise). The numbers and the machine's facts (CPU, cores, load average,
versions) go to ``docs/results/bench/control_sac.json`` (``--out`` to change).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

LEARNING_STARTS = 500


def _env(env_id: str) -> Any:
    from fxdelay.control.envs import TaskSpec, make_delayed_env

    env = make_delayed_env(TaskSpec(env_id, delay=5))
    env.reset(seed=0)
    return env


def _time_sac(module: str, env_id: str, steps: int, **kwargs: Any) -> dict[str, Any]:
    """Steps/s of ``module``'s SAC over ``steps`` training steps after the random warm-up."""
    if module == "sbx":
        from sbx import SAC
    else:
        from stable_baselines3 import SAC
    env = _env(env_id)
    extra = {"device": "cpu"} if module == "sb3" else {}
    model = SAC(
        "MlpPolicy", env, seed=0, verbose=0, learning_starts=LEARNING_STARTS, **extra, **kwargs
    )
    model.learn(total_timesteps=LEARNING_STARTS + 50)  # warm-up (and JAX's compilation)
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps, reset_num_timesteps=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "steps": steps,
        "seconds": wall,
        "cpu_seconds": cpu,
        "steps_per_s": steps / wall,
        "steps_per_cpu_s": steps / cpu,
        "kwargs": kwargs,
    }


def _time_trpo(env_id: str, steps: int) -> dict[str, Any]:
    from sb3_contrib import TRPO

    env = _env(env_id)
    model = TRPO("MlpPolicy", env, seed=0, verbose=0, device="cpu")
    t0, c0 = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=steps)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {
        "steps": int(model.num_timesteps),
        "seconds": wall,
        "cpu_seconds": cpu,
        "steps_per_s": model.num_timesteps / wall,
        "steps_per_cpu_s": model.num_timesteps / cpu,
    }


def _time_sbx(python: str, env_id: str, steps: int) -> dict[str, Any]:
    """SBX's timing, from a child process on ``python`` (sbx-rl is not a dependency)."""
    cmd = [python, __file__, "--only-sbx", "--env", env_id, "--sac-steps", str(steps)]
    out = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ})
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1:]}
    result: dict[str, Any] = json.loads(out.stdout.strip().splitlines()[-1])
    return result


def _sbx_versions(python: str) -> dict[str, str]:
    cmd = [python, "-c", "import sbx, jax; print(sbx.__version__, jax.__version__)"]
    ver = subprocess.run(cmd, capture_output=True, text=True).stdout.split()
    return {"sbx-rl": ver[0], "jax": ver[1]} if len(ver) == 2 else {}


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One implementation's rounds and their means (the rounds stay, for the intervals)."""
    ok = [r for r in runs if "steps" in r]
    if not ok:
        return {"runs": runs}
    return {
        "steps": ok[0]["steps"],
        "repeats": len(ok),
        "steps_per_cpu_s": sum(r["steps_per_cpu_s"] for r in ok) / len(ok),
        "steps_per_s": sum(r["steps_per_s"] for r in ok) / len(ok),
        **({"kwargs": ok[0]["kwargs"]} if "kwargs" in ok[0] else {}),
        "runs": runs,
    }


def _one_thread() -> None:
    os.environ.setdefault(
        "XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    )
    import torch

    torch.set_num_threads(1)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--env", default="HalfCheetah-v5", help="delayed MuJoCo task (default HalfCheetah-v5)"
    )
    p.add_argument(
        "--sac-steps", type=int, default=1000, help="timed SAC training steps (default 1000)"
    )
    p.add_argument("--trpo-steps", type=int, default=8192, help="timed TRPO steps (default 8192)")
    p.add_argument(
        "--sbx-python", help="python interpreter with sbx-rl installed (default: skip SBX)"
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=3,
        help="rounds, each timing every implementation once (default 3; intervals need >= 2)",
    )
    p.add_argument("--only-sbx", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--out", default="docs/results/bench/control_sac.json", help="output JSON")
    a = p.parse_args(argv)
    _one_thread()
    if a.only_sbx:  # child process: print SBX's timing as JSON
        print(json.dumps(_time_sac("sbx", a.env, a.sac_steps)))
        return 0
    from fxdelay.common.machine import git_commit, machine_facts
    from fxdelay.common.manifest import library_versions, write_json_atomic

    load_before = os.getloadavg()
    cases: dict[str, Callable[[], dict[str, Any]]] = {
        "sb3_sac": lambda: _time_sac("sb3", a.env, a.sac_steps),
        "sb3_sac_train_every_50": lambda: _time_sac(
            "sb3", a.env, a.sac_steps, train_freq=50, gradient_steps=50
        ),
        "sb3_trpo": lambda: _time_trpo(a.env, a.trpo_steps),
    }
    if a.sbx_python:
        cases["sbx_sac"] = lambda: _time_sbx(a.sbx_python, a.env, a.sac_steps)
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in cases}
    names = list(cases)
    for r in range(a.repeats):
        for key in names[r % len(names) :] + names[: r % len(names)]:  # rotate the order
            runs[key].append(cases[key]())
            last = runs[key][-1]
            rate = f"{last['steps_per_cpu_s']:.1f} steps per CPU-s" if "steps" in last else last
            print(f"round {r + 1}/{a.repeats} {key}: {rate}", flush=True)
    rows = {k: _summary(v) for k, v in runs.items()}
    if a.sbx_python and "steps" in runs["sbx_sac"][0]:
        rows["sbx_sac"]["versions"] = _sbx_versions(a.sbx_python)
    payload = {
        "what": f"training steps/s on the delayed (d=5, augmented-state) {a.env}, one thread each",
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": git_commit(),
        "measured_at_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "machine": {**machine_facts(), "load_average_before": load_before},
        "versions": library_versions(),
        "results": rows,
    }
    write_json_atomic(Path(a.out), payload)
    base = rows["sb3_sac"].get("steps_per_cpu_s")
    for key, row in rows.items():
        if base and "steps_per_cpu_s" in row:
            rate = row["steps_per_cpu_s"]
            print(f"{key}: {rate:,.1f} steps per CPU-s, {rate / base:.2f}x SB3 SAC (means)")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

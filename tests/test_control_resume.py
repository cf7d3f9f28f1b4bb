"""A DIDA run SIGKILLed mid-way and rerun ends with exactly the uninterrupted curve."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

# one small DIDA run; with KILL_AFTER set it SIGKILLs itself once that iteration is saved
SCRIPT = """
import json, os, signal, sys
from pathlib import Path
import torch
torch.set_num_threads(1)
from fxdelay.control.dida import DIDA, DIDAConfig
from fxdelay.control.envs import LQG_ID, TaskSpec
from fxdelay.control.experts import load_expert

kill_after = int(os.environ.get("KILL_AFTER", "0"))
cfg = DIDAConfig(iterations=4, steps_per_iter=300, n_envs=3, net_arch=(16,), eval_episodes=2,
                 buffer_iterations=2, batch_size=32, betas=(1.0, 0.5, 0.0))
algo = DIDA(TaskSpec(LQG_ID, delay=2, episode_length=40), load_expert(LQG_ID), cfg, seed=7)

def stop(res):
    if res.iteration == kill_after:
        os.kill(os.getpid(), signal.SIGKILL)

res = algo.learn(stop, checkpoint=Path(sys.argv[1]))
print(json.dumps([[h.score, h.train_loss, h.env_steps] for h in res.history]))
"""


def _run(ckpt: Path, kill_after: int = 0) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "KILL_AFTER": str(kill_after), "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-c", SCRIPT, str(ckpt)], capture_output=True, text=True, env=env
    )


def test_killed_run_resumes_to_the_same_curve(tmp_path: Path) -> None:
    whole = _run(tmp_path / "whole.pt")
    assert whole.returncode == 0, whole.stderr
    killed = _run(tmp_path / "run.pt", kill_after=2)
    assert killed.returncode == -9  # SIGKILL: no cleanup, no chance to flush anything
    assert (tmp_path / "run.pt").is_file()
    resumed = _run(tmp_path / "run.pt")
    assert resumed.returncode == 0, resumed.stderr
    curve = json.loads(resumed.stdout)
    assert len(curve) == 4
    assert curve == json.loads(whole.stdout)  # bit-identical: scores, losses, steps


def test_checkpoint_of_another_config_is_refused(tmp_path: Path) -> None:
    from fxdelay.common.errors import ModelError
    from fxdelay.control.dida import DIDA, DIDAConfig
    from fxdelay.control.envs import LQG_ID, TaskSpec
    from fxdelay.control.experts import load_expert

    task = TaskSpec(LQG_ID, delay=1, episode_length=20)
    cfg = DIDAConfig(iterations=1, steps_per_iter=60, n_envs=3, net_arch=(4,), eval_episodes=1)
    DIDA(task, load_expert(LQG_ID), cfg).learn(checkpoint=tmp_path / "c.pt")
    other = DIDAConfig(iterations=1, steps_per_iter=60, n_envs=3, net_arch=(5,), eval_episodes=1)
    with pytest.raises(ModelError, match="different task, config or seed"):
        DIDA(task, load_expert(LQG_ID), other).learn(checkpoint=tmp_path / "c.pt")
    with pytest.raises(ModelError, match="different task, config or seed"):
        DIDA(task, load_expert(LQG_ID), cfg, seed=1).learn(checkpoint=tmp_path / "c.pt")
    # more iterations of the same run: it is extended from where it stopped
    longer = dataclasses.replace(cfg, iterations=2)
    res = DIDA(task, load_expert(LQG_ID), longer).learn(checkpoint=tmp_path / "c.pt")
    assert [h.iteration for h in res.history] == [1, 2]

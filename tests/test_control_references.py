"""The control references (expert undelayed, expert naive under the delay, random), pinned.

Why: every normalised control score is ``(score - random) / (undelayed - random)`` with the
references of its folder's ``expert`` trials, and ``run_ctrl.sh`` copies the committed
trials into new folders instead of measuring them again. On 2026-12-21 a fresh HalfCheetah
measurement no longer matched the committed one with the same code: the venv had been
rebuilt with a newer MuJoCo, and a 1,000-step HalfCheetah return is chaotic in the
simulator's last bits (docs/control.md, "Reference scores"). These tests fail on such a
change, in three ways that each hold across machines:

* the random reference needs no expert, so it is exact on any CPU: the committed
  measurement made under the pinned MuJoCo (``refs-mujoco-4.2.0/``) is repeated bit for bit;
* the expert's float32 actions differ in the last bits between CPUs (its 1,000-step
  HalfCheetah returns then diverge), so the expert half is pinned where that cannot grow:
  Pendulum (no MuJoCo, not chaotic) against the 2026-12-12 measurement made on another
  machine, and HalfCheetah over 20-step episodes, where another BLAS kernel moves a return
  by < 0.005 and a protocol change (delay, first actions, persistence, reset seeds) by units.
"""

from __future__ import annotations

from importlib import metadata
from pathlib import Path

import pytest
import torch
from control_fixtures import experts_available

from fxdelay.common.manifest import read_json
from fxdelay.control.envs import TaskSpec, eval_seed
from fxdelay.control.experts import ExpertSpec, expert_scores, load_expert, random_scores

CONTROL = Path(__file__).resolve().parents[1] / "docs" / "results" / "control"
#: The references measured under the pinned libraries (``fxdelay control expert eval``).
FRESH = CONTROL / "refs-mujoco-4.2.0"


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def _committed(folder: Path, task: str, seed: int) -> dict[str, list[float]]:
    return read_json(folder / "trials" / task / "expert" / f"seed{seed}" / "result.json")["detail"][
        "returns"
    ]


def test_fresh_references_were_measured_under_the_installed_mujoco() -> None:
    recorded = read_json(FRESH / "manifest.json")["versions"]
    assert recorded.get("mujoco") == metadata.version("mujoco"), (
        "the committed references were measured under another MuJoCo: pin it back in "
        "pyproject.toml, or re-measure them (docs/control.md, 'Reference scores')"
    )
    assert recorded.get("gymnasium") == metadata.version("gymnasium")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_halfcheetah_random_reference_is_the_committed_one_bit_for_bit(seed: int) -> None:
    task = TaskSpec(env_id="HalfCheetah-v5", delay=5.0)
    measured = random_scores(task, n_episodes=10, seed=eval_seed(seed))
    assert measured == _committed(FRESH, "HalfCheetah-v5-d5", seed)["random"]


def test_pendulum_expert_references_match_another_machines() -> None:
    """Pendulum has no MuJoCo and is not chaotic: the 2026-12-12 references (another
    machine, another MuJoCo) are met to float32 rounding; random exactly."""
    experts_available()
    task = TaskSpec(env_id="Pendulum-v1", delay=5.0)
    got = expert_scores(task, load_expert(task.env_id), n_episodes=10, seed=eval_seed(0))
    ref = _committed(CONTROL / "pendulum-dida", "Pendulum-v1-d5", 0)
    assert got["random"] == ref["random"]
    assert got["undelayed"] == pytest.approx(ref["undelayed"], abs=1e-3)
    assert got["naive"] == pytest.approx(ref["naive"], abs=0.5)


def test_halfcheetah_expert_references_over_short_episodes() -> None:
    """The zoo SAC expert's references over 20-step episodes, seed 0's first 5 test resets.

    Measured here with mujoco 4.2.0; mujoco 4.0.1 gives the same to 1e-9, MKL's
    ``MKL_CBWR=COMPATIBLE`` kernels move a return by at most 0.0034. A delay of 4, the
    ``d`` first actions or a persistence of 2 move the naive returns by 0.3 to 14.
    """
    experts_available()
    task = TaskSpec(env_id="HalfCheetah-v5", delay=5.0, episode_length=20)
    expert = load_expert(task.env_id, ExpertSpec("zoo", "sac"))
    got = expert_scores(task, expert, n_episodes=5, seed=eval_seed(0))
    assert got["undelayed"] == pytest.approx(
        [28.660553, 28.497258, 32.028428, 29.588018, 32.092388], abs=0.01
    )
    assert got["naive"] == pytest.approx(
        [-2.613846, -10.00049, 2.159397, 5.335865, 7.004314], abs=0.01
    )
    assert got["random"] == pytest.approx(
        [-8.80042, -4.597825, 1.572384, -7.208197, -5.92975], rel=1e-6
    )

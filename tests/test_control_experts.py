"""Experts: where they are found, how the zoo agents load, and their measured scores."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from control_fixtures import experts_available

from fxdelay.common.errors import ModelError
from fxdelay.common.manifest import read_json
from fxdelay.control.envs import TaskSpec, make_base_env
from fxdelay.control.experts import (
    ExpertSpec,
    ExpertTrainConfig,
    expert_scores,
    experts_dir,
    load_expert,
    train_expert,
    zoo_env_name,
    zoo_paths,
    zoo_training_steps,
)


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


def test_experts_dir_resolution(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("FXDELAY_EXPERTS", raising=False)
    repo = Path(__file__).resolve().parents[1]
    assert experts_dir() == repo.parent / "shared" / "experts"
    monkeypatch.setenv("FXDELAY_EXPERTS", str(tmp_path))
    assert experts_dir() == tmp_path
    assert experts_dir("/x") == Path("/x")


def test_zoo_names_and_steps(tmp_path: Path) -> None:
    assert zoo_env_name("HalfCheetah-v5") == "HalfCheetah-v3"
    assert zoo_env_name("Pendulum-v1") == "Pendulum-v1"
    cfg = tmp_path / "c.yml"
    cfg.write_text("- - - n_timesteps\n    - 1000000.0\n  - - policy\n    - MlpPolicy\n")
    assert zoo_training_steps(cfg) == 1_000_000


def test_missing_expert_says_how_to_get_one(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="expert train"):
        load_expert("Reacher-v5", ExpertSpec("zoo", "sac"), experts_root=tmp_path)
    with pytest.raises(ModelError, match="expert train"):
        load_expert("Reacher-v5", ExpertSpec("trained", seed=7), reports_root=tmp_path)


@pytest.mark.parametrize("algo", ["sac", "tqc"])
@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetah-v5", "Swimmer-v5", "Walker2d-v5"])
def test_zoo_agents_load_and_act(env_id: str, algo: str) -> None:
    root = experts_available()
    zip_path, cfg = zoo_paths(env_id, algo, root)
    expert = load_expert(env_id, ExpertSpec("zoo", algo), experts_root=root)
    env = make_base_env(env_id)
    obs = np.stack([env.reset(seed=i)[0] for i in range(3)])
    act = expert.predict_batch(obs)
    assert act.shape == (3, *env.action_space.shape)
    assert env.action_space.contains(act[0].astype(env.action_space.dtype))
    assert expert.training_steps == zoo_training_steps(cfg) > 0


def test_pendulum_expert_scores_and_naive_gap() -> None:
    root = experts_available()
    expert = load_expert("Pendulum-v1", ExpertSpec("zoo", "sac"), experts_root=root)
    s = expert_scores(TaskSpec("Pendulum-v1", 5), expert, n_episodes=5, seed=10_000)
    # SOURCES.md: about -170 undelayed, about -720 under a 5-step delay
    assert np.mean(s["undelayed"]) > -300
    assert np.mean(s["naive"]) < np.mean(s["undelayed"]) - 200
    # random torques are far worse than either (the floor of the normalised score)
    assert np.mean(s["random"]) < np.mean(s["naive"])


def test_train_expert_writes_model_and_scores(tmp_path: Path) -> None:
    """The measured return saved with a trained expert is its mean undelayed return on the
    test seeds 10,000 and 10,001, recomputed here by a plain Gymnasium loop with the
    model read back from disk, acting through SB3's own ``predict``."""
    trained = train_expert(
        ExpertTrainConfig("Pendulum-v1", steps=200, learning_starts=100, eval_episodes=2),
        reports_root=tmp_path,
    )
    folder = Path(trained.source)
    assert (folder / "model.zip").exists() and (folder / "manifest.json").exists()
    expert = load_expert("Pendulum-v1", ExpertSpec("trained", seed=0), reports_root=tmp_path)
    assert expert.training_steps == 200
    returns = []
    for seed in (10_000, 10_001):  # eval_seed(0) + i: the held-out test resets
        env = gym.make("Pendulum-v1")  # no delay, 200 steps
        obs, _ = env.reset(seed=seed)
        total, done = 0.0, False
        while not done:
            action = expert.model.predict(obs, deterministic=True)[0]  # SB3's own path
            obs, r, term, trunc, _ = env.step(action)
            total += float(r)
            done = term or trunc
        returns.append(total)
    # to 1e-6: the library acts on both episodes in one batch; the returns differ at 1e-8
    assert read_json(folder / "expert.json")["returns"] == pytest.approx(returns, rel=1e-6)
    assert expert.measured_return == pytest.approx(sum(returns) / 2, rel=1e-6)
    assert trained.measured_return == pytest.approx(sum(returns) / 2, rel=1e-6)
    # an expert this short-trained is far from the zoo's ~-150, but a real Pendulum score
    assert -2_000 < expert.measured_return < 0

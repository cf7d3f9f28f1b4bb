"""Undelayed experts: the RL-Zoo agents in ``shared/experts`` and SAC agents trained here.

:class:`Expert` is one class, as on the trading side (``fxdelay.learning.expert.Expert``):
a trained model acting deterministically on *batches* (so DIDA labels a whole vector of
environments in one network call), plus where it came from. :func:`train_expert` returns
an :class:`Expert`, like the trading side's; :func:`load_expert` reads one back.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.manifest import read_json, write_json_atomic, write_manifest
from fxdelay.common.paths import reports_dir
from fxdelay.control.envs import (
    LQG_ID,
    TaskSpec,
    eval_seed,
    evaluate,
    make_base_env,
    make_delayed_env,
    random_policy,
)
from fxdelay.control.lqg import LinearGaussianExpert
from fxdelay.control.sb3_io import load_sb3

ZOO_ALGOS = ("sac", "tqc")


def experts_dir(override: str | os.PathLike[str] | None = None) -> Path:
    """Pretrained agents: ``override``, else ``$FXDELAY_EXPERTS``, else ``<repo>/../shared/experts``."""
    if override is not None:
        return Path(override)
    env = os.environ.get("FXDELAY_EXPERTS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2].parent / "shared" / "experts"


def zoo_env_name(env_id: str) -> str:
    """Name of the zoo file for ``env_id``: MuJoCo agents were saved for the v3 tasks."""
    family = env_id.split("-v")[0]
    return env_id if family == "Pendulum" else f"{family}-v3"


def zoo_paths(env_id: str, algo: str, root: Path) -> tuple[Path, Path]:
    base = root / "sb3-zoo" / f"{algo}_{zoo_env_name(env_id)}"
    return base.with_suffix(".zip"), Path(f"{base}.config.yml")


def zoo_training_steps(config_yml: Path) -> int:
    """``n_timesteps`` of a zoo ``config.yml`` (it holds python tags, so no yaml.safe_load)."""
    text = config_yml.read_text()
    m = re.search(r"n_timesteps\s*\n\s*-\s*([0-9.eE+]+)", text)
    if not m:
        raise ModelError(f"no n_timesteps in {config_yml}")
    return int(float(m.group(1)))


class Expert:
    """An undelayed expert: deterministic batched actions, and where it came from.

    :param act: maps a batch of true states ``(n, obs_dim)`` to a batch of actions.
    :param training_steps: environment steps the expert was trained for (DIDA's curve
        starts there, as in the paper); 0 for the exact LQG expert.
    :param source: the file or folder it was loaded from (or ``"exact"``).
    :param measured_return: its mean test return when it was trained here (else None).
    :param model: the underlying SB3 model, when there is one.
    """

    def __init__(
        self,
        act: Any,
        *,
        training_steps: int,
        source: str,
        measured_return: float | None = None,
        model: Any = None,
    ) -> None:
        self._act = act
        self.training_steps = int(training_steps)
        self.source = source
        self.measured_return = measured_return
        self.model = model

    @classmethod
    def from_sb3(cls, model: Any, **kwargs: Any) -> Expert:
        """Wrap an SB3 actor-critic; actions come from one batched forward pass.

        ``model.predict`` costs ~3x a bare forward pass on small batches (input checks,
        training-mode toggles on every call); this calls the policy's ``_predict`` directly
        under ``inference_mode`` and applies the same unscaling (or clipping) as ``predict``.
        """
        policy = model.policy
        policy.set_training_mode(False)
        space = policy.action_space
        low = np.asarray(space.low, dtype=np.float32)
        high = np.asarray(space.high, dtype=np.float32)
        squash = bool(policy.squash_output)

        def act(obs: np.ndarray) -> np.ndarray:
            with torch.inference_mode():
                x = torch.as_tensor(np.asarray(obs, dtype=np.float32))
                a = policy._predict(x, deterministic=True).numpy().reshape(-1, *space.shape)
            if squash:
                return low + 0.5 * (a + 1.0) * (high - low)
            return np.clip(a, low, high)

        return cls(act, model=model, **kwargs)

    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self._act(obs))


@dataclass(frozen=True)
class ExpertSpec:
    """Which expert to use: ``zoo`` (pretrained, ``algo`` sac/tqc) or ``trained`` (here, ``seed``)."""

    kind: str = "zoo"
    algo: str = "sac"
    seed: int = 0

    def __post_init__(self) -> None:
        if self.kind not in ("zoo", "trained"):
            raise ConfigError(f"expert kind must be 'zoo' or 'trained', got {self.kind!r}")
        if self.algo not in ZOO_ALGOS:
            raise ConfigError(f"zoo algo must be one of {ZOO_ALGOS}, got {self.algo!r}")


def trained_dir(env_id: str, seed: int, root: Path | None = None) -> Path:
    return (root or reports_dir()) / "control" / "experts" / f"{env_id}-sac-seed{seed}"


def load_expert(
    env_id: str,
    spec: ExpertSpec = ExpertSpec(),
    *,
    experts_root: Path | None = None,
    reports_root: Path | None = None,
) -> Expert:
    """Load the expert for ``env_id``; raises ModelError with the fix when it is missing."""
    if env_id == LQG_ID:
        return Expert(LinearGaussianExpert().predict_batch, training_steps=0, source="exact")
    env = make_base_env(env_id)
    custom = {
        "observation_space": env.observation_space,
        "action_space": env.action_space,
        # old pickled schedules do not load with current cloudpickle; they are unused here
        "lr_schedule": lambda _: 0.0,
        "learning_rate": 0.0,
    }
    if spec.kind == "zoo":
        if spec.algo not in ZOO_ALGOS:
            raise ConfigError(f"zoo algo must be one of {ZOO_ALGOS}, got {spec.algo!r}")
        root = experts_root or experts_dir()
        zip_path, cfg = zoo_paths(env_id, spec.algo, root)
        if not zip_path.exists():
            raise ModelError(
                f"no pretrained {spec.algo} agent for {env_id} at {zip_path}; "
                f"train one with `fxdelay control expert train --env {env_id}`"
            )
        if spec.algo == "sac":
            from stable_baselines3 import SAC as algo
        else:
            from sb3_contrib import TQC as algo  # type: ignore[assignment]  # one SB3 class or the other
        model = load_sb3(algo, zip_path, custom, device="cpu")
        steps = zoo_training_steps(cfg) if cfg.exists() else 0
        return Expert.from_sb3(model, training_steps=steps, source=str(zip_path))
    if spec.kind == "trained":
        from stable_baselines3 import SAC

        folder = trained_dir(env_id, spec.seed, reports_root)
        if not (folder / "model.zip").exists():
            raise ModelError(
                f"no trained expert for {env_id} seed {spec.seed} in {folder}; run "
                f"`fxdelay control expert train --env {env_id} --seed {spec.seed} --steps N`"
            )
        meta = read_json(folder / "expert.json")
        model = load_sb3(SAC, folder / "model.zip", custom, device="cpu")
        return Expert.from_sb3(
            model,
            training_steps=int(meta["steps"]),
            source=str(folder),
            measured_return=float(meta["mean_return"]),
        )
    raise ConfigError(f"expert kind must be 'zoo' or 'trained', got {spec.kind!r}")


def default_expert_spec(env_id: str) -> ExpertSpec:
    """Zoo SAC where one exists; Reacher (no zoo agent) uses the SAC trained here, seed 0."""
    if env_id.startswith("Reacher"):
        return ExpertSpec(kind="trained", seed=0)
    return ExpertSpec(kind="zoo", algo="sac")


@dataclass(frozen=True)
class ExpertTrainConfig:
    """SAC expert training on the undelayed env (SB3 defaults otherwise)."""

    env_id: str
    steps: int = 30_000
    seed: int = 0
    learning_rate: float = 3e-4
    learning_starts: int = 1_000
    eval_episodes: int = 10

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ConfigError(f"expert training steps must be >= 1, got {self.steps}")
        if self.eval_episodes < 1:
            raise ConfigError(f"eval_episodes must be >= 1, got {self.eval_episodes}")


def train_expert(config: ExpertTrainConfig, *, reports_root: Path | None = None) -> Expert:
    """Train SAC undelayed; save ``model.zip``, its measured return and a manifest (last)."""
    from stable_baselines3 import SAC

    folder = trained_dir(config.env_id, config.seed, reports_root)
    folder.mkdir(parents=True, exist_ok=True)
    env = make_base_env(config.env_id)
    model = SAC(
        "MlpPolicy",
        env,
        learning_rate=config.learning_rate,
        learning_starts=min(config.learning_starts, config.steps),
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    t0 = time.perf_counter()
    model.learn(total_timesteps=config.steps)
    elapsed = time.perf_counter() - t0
    model.save(folder / "model.zip")
    expert = Expert.from_sb3(model, training_steps=config.steps, source=str(folder))
    task = TaskSpec(config.env_id)
    returns = evaluate(
        lambda: make_delayed_env(task, delay=0),
        expert.predict_batch,
        n_episodes=config.eval_episodes,
        seed=eval_seed(0),
    )
    expert.measured_return = float(np.mean(returns))
    payload = {
        "env_id": config.env_id,
        "steps": config.steps,
        "seed": config.seed,
        "train_seconds": elapsed,
        "episode_length": task.horizon,
        "returns": returns,
        "mean_return": float(np.mean(returns)),
    }
    write_json_atomic(folder / "expert.json", payload)
    write_manifest(folder, kind="control-expert", config=config, train_seconds=elapsed)
    return expert


def expert_scores(
    task: TaskSpec, expert: Expert, *, n_episodes: int, seed: int
) -> dict[str, list[float]]:
    """Test returns of the expert undelayed, of the expert acting naively (on the delayed
    state) under the delay, and of uniform random actions (the floor of the normalised
    score ``(alg - random) / (undelayed - random)``)."""
    undelayed = evaluate(
        lambda: make_delayed_env(task, delay=0),
        expert.predict_batch,
        n_episodes=n_episodes,
        seed=seed,
    )
    naive = evaluate(
        lambda: make_delayed_env(task, memoryless=True),
        expert.predict_batch,
        n_episodes=n_episodes,
        seed=seed,
    )
    rand = random_scores(task, n_episodes=n_episodes, seed=seed)
    return {"undelayed": undelayed, "naive": naive, "random": rand}


def random_scores(task: TaskSpec, *, n_episodes: int, seed: int) -> list[float]:
    """Test returns of uniform random actions, undelayed: the floor of the normalised score.

    Its own function because it needs no expert: it depends on the env, numpy's sampling
    and the simulator alone, so it is the part of the references that reproduces bit for
    bit on any machine with the same libraries (``tests/test_control_references.py``).
    """
    probe = make_base_env(task.env_id)
    return evaluate(
        lambda: make_delayed_env(task, delay=0),
        random_policy(probe.action_space, seed),
        n_episodes=n_episodes,
        seed=seed,
    )

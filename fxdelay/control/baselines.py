"""Delayed RL baselines trained directly on the delayed env: M-/A-SAC and M-/A-TRPO.

``M-`` (memoryless) agents see only the delayed state ``s_{t-d}``; ``A-`` (augmented)
agents see the full augmented state (delayed state plus the ``d`` pending actions). Both
are scored with the same protocol as DIDA (:func:`fxdelay.control.envs.evaluate`).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback

from fxdelay.common.errors import ConfigError
from fxdelay.common.manifest import read_json, write_json_atomic
from fxdelay.control.envs import TaskSpec, eval_seed, evaluate, make_delayed_env
from fxdelay.control.sb3_io import load_replay_buffer, load_sb3, save_replay_buffer

BASELINES: tuple[str, ...] = ("m-sac", "a-sac", "m-trpo", "a-trpo")


@dataclass(frozen=True)
class BaselineConfig:
    """One baseline run: ``name`` in :data:`BASELINES`, ``steps`` of environment interaction.

    Every ``eval_every`` steps the policy is scored on ``eval_episodes`` test episodes.
    With a checkpoint folder, the model (and SAC's replay buffer) is saved every
    ``checkpoint_every`` steps. ``algo_kwargs`` go to the SB3 constructor.
    """

    name: Literal["m-sac", "a-sac", "m-trpo", "a-trpo"] = "a-sac"
    steps: int = 20_000
    eval_every: int = 2_000
    eval_episodes: int = 10
    checkpoint_every: int = 10_000
    algo_kwargs: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.name not in BASELINES:
            raise ConfigError(f"unknown baseline {self.name!r}; choose from {', '.join(BASELINES)}")
        for k in ("steps", "eval_every", "eval_episodes", "checkpoint_every"):
            if int(getattr(self, k)) < 1:
                raise ConfigError(f"baseline {k} must be >= 1, got {getattr(self, k)}")


@dataclass(frozen=True)
class BaselineResult:
    steps: tuple[int, ...] = ()
    scores: tuple[float, ...] = ()
    train_seconds: float = 0.0

    @property
    def final_score(self) -> float:
        return self.scores[-1]


class _EvalCallback(BaseCallback):
    """Score the policy every ``every`` steps with the shared protocol (deterministic actions)."""

    def __init__(
        self, task: TaskSpec, memoryless: bool, every: int, n_episodes: int, seed: int
    ) -> None:
        super().__init__()
        self.seed = seed
        self.task, self.memoryless, self.every, self.n_episodes = (
            task,
            memoryless,
            every,
            n_episodes,
        )
        self.steps: list[int] = []
        self.scores: list[float] = []
        self._next = every

    def score(self) -> None:
        def act(obs: np.ndarray) -> np.ndarray:
            return self.model.predict(obs.astype(np.float32), deterministic=True)[0]

        returns = evaluate(
            lambda: make_delayed_env(self.task, memoryless=self.memoryless),
            act,
            n_episodes=self.n_episodes,
            seed=eval_seed(self.seed),
        )
        self.steps.append(int(self.num_timesteps))
        self.scores.append(float(np.mean(returns)))

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self.score()
            self._next += self.every
        return True


def _make_model(task: TaskSpec, config: BaselineConfig, seed: int, env: Any) -> Any:
    kwargs = dict(config.algo_kwargs)
    if config.name.endswith("sac"):
        from stable_baselines3 import SAC

        kwargs.setdefault("learning_starts", min(1_000, config.steps))
        if task.env_id.startswith("Pendulum"):
            # RL-Zoo's tuned Pendulum SAC (lr 1e-3, [64, 64]): ~3x cheaper per step than the
            # SB3 default [256, 256], which matters on a shared 2-core box
            kwargs.setdefault("learning_rate", 1e-3)
            kwargs.setdefault("policy_kwargs", {"net_arch": [64, 64]})
        return SAC("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)
    from sb3_contrib import TRPO

    if task.env_id.startswith("Pendulum"):
        # RL-Zoo's tuned Pendulum TRPO; SB3's defaults barely move in 30k steps
        for k, v in {
            "gamma": 0.9,
            "n_steps": 1024,
            "gae_lambda": 0.95,
            "learning_rate": 1e-3,
            "use_sde": True,
            "sde_sample_freq": 4,
        }.items():
            kwargs.setdefault(k, v)
    return TRPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **kwargs)


def train_baseline(
    task: TaskSpec, config: BaselineConfig, *, seed: int = 0, checkpoint: Path | None = None
) -> BaselineResult:
    """Train one baseline on the delayed task and return its learning curve.

    With ``checkpoint`` (a folder), training runs in chunks of ``checkpoint_every`` steps
    and after each chunk saves the model, SAC's replay buffer and the curve so far; a
    rerun continues from there. Unlike DIDA's, this resume is not bit-exact: the env's
    episode in progress and SB3's sampling RNG are not part of an SB3 save, so a resumed
    run starts a fresh episode and draws different exploration noise.
    """
    memoryless = config.name.startswith("m-")
    env = make_delayed_env(task, memoryless=memoryless)
    env.reset(seed=seed)
    cb = _EvalCallback(task, memoryless, config.eval_every, config.eval_episodes, seed)
    torch.manual_seed(seed)
    model = None
    elapsed = 0.0
    if checkpoint is not None and (checkpoint / "model.zip").is_file():
        model, elapsed = _load(task, config, checkpoint, env, cb)
    if model is None:
        model = _make_model(task, config, seed, env)
    while model.num_timesteps < config.steps:
        chunk = min(config.checkpoint_every, config.steps - model.num_timesteps)
        t0 = time.perf_counter()
        model.learn(total_timesteps=chunk, callback=cb, reset_num_timesteps=False)
        elapsed += time.perf_counter() - t0
        if checkpoint is not None:
            _save(model, checkpoint, cb, elapsed)
    if not cb.steps or cb.steps[-1] < model.num_timesteps:
        cb.init_callback(model)
        cb.score()
    return BaselineResult(tuple(cb.steps), tuple(cb.scores), elapsed)


def _save(model: Any, folder: Path, cb: _EvalCallback, elapsed: float) -> None:
    """Model, replay buffer, then the curve; ``state.json`` (written last) marks them whole."""
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "model.tmp.zip")
    os.replace(folder / "model.tmp.zip", folder / "model.zip")
    if getattr(model, "replay_buffer", None) is not None:
        save_replay_buffer(model.replay_buffer, folder / "replay.npz")
    write_json_atomic(
        folder / "state.json",
        {
            "num_timesteps": int(model.num_timesteps),
            "steps": cb.steps,
            "scores": cb.scores,
            "next": cb._next,
            "elapsed": elapsed,
        },
    )


def _load(
    task: TaskSpec, config: BaselineConfig, folder: Path, env: Any, cb: _EvalCallback
) -> tuple[Any, float]:
    state_path = folder / "state.json"
    if not state_path.is_file():
        return None, 0.0
    state = read_json(state_path)
    if config.name.endswith("sac"):
        from stable_baselines3 import SAC as algo
    else:
        from sb3_contrib import TRPO as algo  # type: ignore[assignment]  # one SB3 class or the other
    model = load_sb3(algo, folder / "model.zip", env=env, device="cpu")
    if int(model.num_timesteps) != int(state["num_timesteps"]):
        return None, 0.0  # the model and its curve come from different saves: start over
    if getattr(model, "replay_buffer", None) is not None:
        if not (folder / "replay.npz").is_file():
            return None, 0.0  # an older fxdelay's pickled buffer is never read: start over
        load_replay_buffer(model.replay_buffer, folder / "replay.npz")
    cb.steps, cb.scores, cb._next = list(state["steps"]), list(state["scores"]), state["next"]
    return model, float(state["elapsed"])

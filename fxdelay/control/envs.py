"""Building the control tasks and scoring policies on them, the same way for every method.

Every score in ``fxdelay control`` is the mean *undelayed* episode return (the rewards the
true process earned, the random fill actions at reset included) over ``n_episodes`` test
episodes (default 10) run in lock-step with one batched policy call per step, on reset
seeds that no training episode uses (:func:`eval_seed`, :func:`train_seed`). Episodes last
200 steps on Pendulum and 1,000 on MuJoCo (Gymnasium's default, so MuJoCo scores compare
with published numbers).
"""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from fxdelay.common.errors import ConfigError
from fxdelay.control.lqg import LinearGaussianEnv
from fxdelay.control.noise import StochasticActionWrapper
from fxdelay.control.wrappers import DelayWrapper, InitActions, ObsFormat

LQG_ID = "LinearGaussian"
#: Tasks of the paper, and the v5 ids used here (the zoo agents were trained on v3).
MUJOCO_TASKS: tuple[str, ...] = ("HalfCheetah-v5", "Swimmer-v5", "Walker2d-v5", "Reacher-v5")
PENDULUM = "Pendulum-v1"

Policy = Callable[[np.ndarray], np.ndarray]


def default_episode_length(env_id: str) -> int:
    """200 steps for Pendulum (its Gymnasium limit), 1,000 for MuJoCo (Gymnasium's limit,
    the length published delayed-RL scores are quoted per)."""
    if env_id.startswith("Pendulum") or env_id == LQG_ID:
        return 200
    return 1_000


def eval_seed(seed: int) -> int:
    """First reset seed of run ``seed``'s test episodes (``eval_seed(s) + i``, i < 100).

    Test seeds live in [10,000, 10,000 + 100 * n_seeds); training resets use
    :func:`train_seed`, which starts at 1,000,000, so no test episode is ever trained on.
    """
    return 10_000 + 100 * seed


def train_seed(seed: int, iteration: int, reset_index: int) -> int:
    """Reset seed of the ``reset_index``-th training episode of DIDA iteration ``iteration``.

    Derived from (seed, iteration, reset count) alone, so a run resumed at an iteration
    boundary replays exactly the episodes an uninterrupted run would have played.
    """
    return 1_000_000 + seed * 100_000_000 + iteration * 100_000 + reset_index


@contextlib.contextmanager
def quiet_mujoco_deprecation() -> Iterator[None]:
    """Drop MuJoCo's ``settotalmass`` deprecation notice while a model compiles.

    Gymnasium's HalfCheetah/Walker2d XML uses ``settotalmass``; MuJoCo prints a notice from
    C (not through :mod:`warnings`) for every env built, i.e. dozens of identical lines per
    run. Only that message is dropped; any other MuJoCo warning is still printed.
    """
    try:
        import mujoco
    except ImportError:  # pragma: no cover - mujoco is a dependency
        yield
        return
    previous = mujoco.get_mju_user_warning()

    def handler(msg: str) -> None:
        if "settotalmass" in msg:
            return
        if previous is not None:
            previous(msg)
        else:
            print(f"WARNING: {msg}", file=sys.stderr)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def is_mujoco(env_id: str) -> bool:
    return not (env_id.startswith("Pendulum") or env_id == LQG_ID)


@dataclass(frozen=True)
class TaskSpec:
    """What makes one delayed task: env id, episode length, delay and optional noise."""

    env_id: str
    delay: float = 5.0
    episode_length: int | None = None
    persistence: int = 1
    noise: str | None = None
    init_actions: InitActions = "d-1"

    @property
    def horizon(self) -> int:
        return self.episode_length or default_episode_length(self.env_id)


def task_tag(task: TaskSpec) -> str:
    """Folder name of a task: ``<env>-d<delay>[-<noise>]`` (a fractional delay's point
    becomes ``p``). Here beside :class:`TaskSpec`, so that readers of committed folders
    (``control.references``) name tasks without importing the experiment runner."""
    delay = f"{task.delay:g}".replace(".", "p")
    return f"{task.env_id}-d{delay}" + (f"-{task.noise}" if task.noise else "")


def make_base_env(env_id: str, episode_length: int | None = None) -> gym.Env:
    """The undelayed env with a time limit of ``episode_length`` steps (None: env default)."""
    if env_id == LQG_ID:
        return gym.wrappers.TimeLimit(LinearGaussianEnv(), episode_length or 200)
    try:
        with quiet_mujoco_deprecation():
            if episode_length is None:
                return gym.make(env_id)
            return gym.make(env_id, max_episode_steps=episode_length)
    except gym.error.Error as exc:
        raise ConfigError(f"cannot make env {env_id!r}: {exc}") from exc


def make_delayed_env(
    task: TaskSpec,
    *,
    memoryless: bool = False,
    obs_format: ObsFormat = "flat",
    delay: float | None = None,
) -> DelayWrapper:
    """Base env, then the task's action noise, then the delay (``delay`` overrides the task's)."""
    env = make_base_env(task.env_id, task.horizon)
    if task.noise:
        env = StochasticActionWrapper(env, task.noise)
    return DelayWrapper(
        env,
        task.delay if delay is None else delay,
        persistence=task.persistence,
        obs_format=obs_format,
        memoryless=memoryless,
        init_actions=task.init_actions,
    )


def evaluate(
    make_env: Callable[[], gym.Env],
    policy: Policy,
    *,
    n_episodes: int,
    seed: int,
) -> list[float]:
    """Undelayed returns of ``n_episodes`` episodes, stepped in lock-step with batched actions.

    ``policy`` maps a batch of observations (as the env emits them) to a batch of actions.
    Episode ``i`` is reset with seed ``seed + i``, so scores of different policies on the
    same seed face the same initial states.
    """
    envs = [make_env() for _ in range(n_episodes)]
    obs, returns, alive = [], np.zeros(n_episodes), np.ones(n_episodes, dtype=bool)
    for i, env in enumerate(envs):
        o, info = env.reset(seed=seed + i)
        obs.append(o)
        returns[i] += float(info.get("fill_return", 0.0))
    obs_arr = np.stack(obs)
    while alive.any():
        idx = np.flatnonzero(alive)
        actions = policy(obs_arr[idx])
        for j, i in enumerate(idx.tolist()):
            o, r, term, trunc, info = envs[i].step(actions[j])
            returns[i] += float(info.get("undelayed_reward", r))
            obs_arr[i] = o
            if term or trunc:
                alive[i] = False
    for env in envs:
        env.close()
    return returns.tolist()


def random_policy(action_space: gym.Space, seed: int) -> Policy:
    """Uniform random actions (the "random" of the normalised score), seeded."""
    space = action_space
    space.seed(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        return np.stack([space.sample() for _ in range(len(obs))])

    return act


def state_part(obs: np.ndarray, state_dim: int) -> np.ndarray:
    """The delayed-state block of flat augmented observations (what a naive agent uses)."""
    return obs[:, :state_dim]

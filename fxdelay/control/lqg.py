"""The paper's linear-Gaussian lower-bound MDP (docs/design.md §5): a check with an exact answer.

``s' = s + a / L + eps`` with ``eps ~ N(0, sigma^2)`` and ``r(s, a) = -L_r |s + a / L|``.
Undelayed, ``a = -L s`` earns 0 per step. Under a constant delay of ``d`` steps the best
delayed policy acts on the belief's mean and earns ``-L_r * sigma * sqrt(2 d / pi)`` per
step, because ``s_t + a_t / L`` is then a sum of ``d`` unseen noises.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


def optimal_delayed_reward(delay: int, *, sigma: float = 1.0, lipschitz_r: float = 1.0) -> float:
    """Expected reward per step of the best policy under a delay of ``delay`` steps."""
    return -lipschitz_r * sigma * math.sqrt(2.0 * delay / math.pi)


class LinearGaussianEnv(gym.Env[np.ndarray, np.ndarray]):
    """One-dimensional linear-Gaussian MDP with unbounded state and action.

    :param lipschitz: ``L`` of the transition (``a / L`` moves the state).
    :param lipschitz_r: ``L_r`` of the reward.
    :param sigma: standard deviation of the transition noise.
    :param init_std: standard deviation of the initial state.
    :param state_bound: optional clip of the state to ``[-state_bound, state_bound]`` (None:
        no clip, the exact MDP). A clip keeps an unstable early imitator finite but makes the
        dynamics non-linear at the bound; the exact-answer check runs without it.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        lipschitz: float = 1.0,
        lipschitz_r: float = 1.0,
        sigma: float = 1.0,
        init_std: float = 1.0,
        state_bound: float | None = None,
    ) -> None:
        self.lipschitz = float(lipschitz)
        self.lipschitz_r = float(lipschitz_r)
        self.sigma = float(sigma)
        self.init_std = float(init_std)
        self.state_bound = None if state_bound is None else float(state_bound)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64)
        self.action_space = spaces.Box(-np.inf, np.inf, shape=(1,), dtype=np.float64)
        self._s = np.zeros(1)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._s = self.np_random.normal(0.0, self.init_std, size=1)
        return self._s.copy(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(1)
        mean = self._s + a / self.lipschitz
        reward = -self.lipschitz_r * float(np.abs(mean[0]))
        noisy = mean + self.np_random.normal(0.0, self.sigma, size=1)
        if self.state_bound is not None:
            noisy = np.clip(noisy, -self.state_bound, self.state_bound)
        self._s = noisy
        return self._s.copy(), reward, False, False, {}


class LinearGaussianExpert:
    """The exact undelayed optimum ``a = -L s`` (batched, deterministic)."""

    def __init__(self, lipschitz: float = 1.0) -> None:
        self.lipschitz = float(lipschitz)

    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        return -self.lipschitz * np.asarray(obs, dtype=np.float64).reshape(len(obs), 1)

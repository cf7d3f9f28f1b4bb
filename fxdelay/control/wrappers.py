"""Constant-delay wrappers for Gymnasium environments.

:class:`DelayWrapper` turns an undelayed MDP into the delayed one DIDA studies: the agent
at decision time sees the state of ``d`` steps ago plus the actions it has taken since
(the *augmented state*), its action acts on the true, current state at once, and rewards
arrive with the observation they belong to. A non-integer delay is handled through action
persistence as in the paper: each agent action is held for ``persistence`` base steps, so
a base delay of ``D`` steps is a delay of ``D / persistence`` agent steps, with
``ceil(D / persistence)`` pending actions in the augmented state.

:class:`ActionDelayWrapper` is the equivalent action-delay form (the environment applies
the action chosen ``d`` steps earlier, the agent sees the current state and the pending
actions); it exists so that both readings of "a delay of ``d`` steps" can be checked.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from fxdelay.common.delay import Delay
from fxdelay.common.errors import ConfigError

ObsFormat = Literal["flat", "dict"]
InitActions = Literal["d", "d-1"]


def _action_width(space: spaces.Space) -> int:
    """Number of floats one action takes in the flat augmented state (one-hot if discrete)."""
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape))
    raise ConfigError(f"unsupported action space {type(space).__name__}; use Box or Discrete")


def encode_actions(space: spaces.Space, actions: np.ndarray) -> np.ndarray:
    """Flatten a stack of actions ``(..., k, *act_shape)`` to ``(..., k * width)`` floats.

    Discrete actions become one-hot vectors so that a network sees no fake ordering.
    """
    actions = np.asarray(actions)
    if isinstance(space, spaces.Discrete):
        n = int(space.n)
        idx = actions.astype(np.int64) - int(space.start)
        onehot = np.eye(n, dtype=np.float32)[idx]
        return onehot.reshape(*onehot.shape[:-2], -1)
    assert space.shape is not None  # a Box: every non-discrete action space here
    k_shape = actions.shape[: actions.ndim - len(space.shape)]
    return actions.reshape(*k_shape[:-1], -1).astype(np.float32)


def _zero_action(space: spaces.Space) -> Any:
    """A neutral placeholder action (zero, or the first discrete action) for padding."""
    if isinstance(space, spaces.Discrete):
        return np.int64(space.start)
    assert isinstance(space, spaces.Box)
    return np.clip(np.zeros(space.shape, dtype=space.dtype), space.low, space.high)


class DelayWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Observation-delay form of a constant delay: the agent sees ``s_{t-d}`` and ``a_{t-d..t-1}``.

    :param env: the undelayed environment (Box observations; Box or Discrete actions).
    :param delay: delay in agent steps; may be non-integer if ``delay * persistence`` is an integer.
    :param persistence: base steps each agent action is held for (1: no persistence).
    :param obs_format: ``"flat"`` (one Box: state then pending actions) or ``"dict"``
        (``{"state", "actions"}``).
    :param memoryless: expose only the delayed state, not the pending actions (M-SAC, M-TRPO).
    :param init_actions: ``"d-1"`` (the paper's reset: ``ceil(d) - 1`` random actions, the
        oldest pending slot padded with a zero action applied to ``s_0``) or ``"d"``
        (``ceil(d)`` random actions, a full queue).

    ``info`` carries ``undelayed_obs`` (the true current state), ``undelayed_reward`` (the
    reward of this step's own transition) and, at reset, ``fill_return`` (the reward earned by
    the random fill actions). A reward is paid with the observation of the state it led to
    (so the fill's rewards come first); at the episode's end the rewards still in flight are
    paid in the last step, so the delayed episode return equals the undelayed one.
    """

    def __init__(
        self,
        env: gym.Env,
        delay: float,
        *,
        persistence: int = 1,
        obs_format: ObsFormat = "flat",
        memoryless: bool = False,
        init_actions: InitActions = "d-1",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self,
            delay=delay,
            persistence=persistence,
            obs_format=obs_format,
            memoryless=memoryless,
            init_actions=init_actions,
        )
        super().__init__(env)
        if delay < 0:
            raise ConfigError(f"delay must be >= 0, got {delay}")
        if persistence < 1:
            raise ConfigError(f"persistence must be >= 1, got {persistence}")
        base = delay * persistence
        if abs(base - round(base)) > 1e-9:
            raise ConfigError(
                f"delay {delay} x persistence {persistence} is not a whole number of base steps"
            )
        if obs_format not in ("flat", "dict"):
            raise ConfigError(f"obs_format must be 'flat' or 'dict', got {obs_format!r}")
        if init_actions not in ("d", "d-1"):
            raise ConfigError(f"init_actions must be 'd' or 'd-1', got {init_actions!r}")
        if not isinstance(env.observation_space, spaces.Box):
            raise ConfigError("DelayWrapper needs a Box observation space")
        self.delay = float(delay)
        self.persistence = int(persistence)
        self.base_delay = int(round(base))
        self.n_pending = Delay(steps=self.delay).n_pending
        self.obs_format: ObsFormat = obs_format
        self.memoryless = bool(memoryless)
        self.init_actions: InitActions = init_actions
        self._act_space = env.action_space
        self._act_width = _action_width(env.action_space)
        self.observation_space = self._make_obs_space()
        # base-level histories: states s_{tau-D..tau}, rewards of the last D transitions
        self._states: deque[np.ndarray] = deque(maxlen=self.base_delay + 1)
        self._inflight: deque[float] = deque()
        self._actions: deque[Any] = deque(maxlen=max(self.n_pending, 1))

    # ------------------------------------------------------------------ spaces
    def _make_obs_space(self) -> spaces.Space:
        s = self.env.observation_space
        assert isinstance(s, spaces.Box)
        if self.memoryless:
            return s
        k = self.n_pending
        a = self._act_space
        if self.obs_format == "dict":
            act: spaces.Space
            if isinstance(a, spaces.Discrete):
                act = spaces.MultiDiscrete(np.full(k, a.n), start=np.full(k, a.start))
            else:
                assert isinstance(a, spaces.Box)
                act = spaces.Box(
                    np.broadcast_to(a.low, (k, *a.shape)).copy(),
                    np.broadcast_to(a.high, (k, *a.shape)).copy(),
                    dtype=np.float32,
                )
            return spaces.Dict({"state": s, "actions": act})
        if isinstance(a, spaces.Discrete):
            lo_a, hi_a = np.zeros(k * a.n), np.ones(k * a.n)
        else:
            assert isinstance(a, spaces.Box)
            lo_a = np.tile(a.low.ravel(), k)
            hi_a = np.tile(a.high.ravel(), k)
        low = np.concatenate([s.low.ravel(), lo_a]).astype(np.float32)
        high = np.concatenate([s.high.ravel(), hi_a]).astype(np.float32)
        return spaces.Box(low, high, dtype=np.float32)

    # ------------------------------------------------------------------ helpers
    def _pending(self) -> np.ndarray:
        if self.n_pending == 0:
            return np.zeros((0, *np.shape(_zero_action(self._act_space))))
        return np.stack([np.asarray(a) for a in self._actions])

    def _stored(self, action: Any) -> Any:
        """The action as the augmented state records it (clipped to the space for Box)."""
        a = self._act_space
        if isinstance(a, spaces.Box):
            return np.clip(np.asarray(action, dtype=a.dtype).reshape(a.shape), a.low, a.high)
        return np.int64(action)

    def _observe(self) -> Any:
        state = self._states[0].astype(self.env.observation_space.dtype, copy=True)
        if self.memoryless:
            return state
        if self.obs_format == "flat" and isinstance(self._act_space, spaces.Box):
            # hot path of every collection step: one concatenate, no intermediate stack
            parts = (
                [state.ravel(), *(np.ravel(a) for a in self._actions)]
                if self.n_pending
                else [state.ravel()]
            )
            return np.concatenate(parts, dtype=np.float32)
        pending = self._pending()
        if self.obs_format == "dict":
            if isinstance(self._act_space, spaces.Discrete):
                acts = pending.astype(np.int64)
            else:
                acts = pending.astype(np.float32)
            return {"state": state, "actions": acts}
        flat = encode_actions(self._act_space, pending[None])[0] if self.n_pending else []
        return np.concatenate([state.ravel(), flat]).astype(np.float32)

    def _base_step(self, action: Any) -> tuple[float, float, bool, bool, dict[str, Any]]:
        """Hold ``action`` for ``persistence`` base steps.

        Returns (undelayed reward, reward now due, terminated, truncated, info): a reward
        falls due when the observed state (``D`` base steps back) passes its transition.
        """
        total = due = 0.0
        terminated = truncated = False
        info: dict[str, Any] = {}
        for _ in range(self.persistence):
            s, r, terminated, truncated, info = self.env.step(action)
            self._states.append(np.asarray(s))
            self._inflight.append(float(r))
            total += float(r)
            while len(self._inflight) > self.base_delay:
                due += self._inflight.popleft()
            if terminated or truncated:
                break
        return total, due, bool(terminated), bool(truncated), info

    def pending_states(self) -> np.ndarray:
        """The true states ``s_{t-d+1}, ..., s_t`` that the pending actions led to, oldest
        first, shape ``(n_pending, *obs_shape)``: the k-th is the state after the k-th
        pending action. Training-time supervision (DIDA's ``rollout`` loss): the agent's
        observation never contains them. Right after a reset with ``init_actions="d-1"``
        the first is ``s_0`` again (the padded zero action "applied" to ``s_0``).

        Only for a whole number of pending actions (base delay = pending x persistence).
        """
        p = self.persistence
        if self.n_pending == 0 or self.base_delay != self.n_pending * p:
            raise ConfigError(
                "pending_states needs a delay of whole agent steps >= 1 "
                f"(delay {self.delay}, persistence {p})"
            )
        return np.stack(list(self._states)[p::p])

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        s0, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._act_space.seed(seed)
        s0 = np.asarray(s0)
        self._states.clear()
        self._actions.clear()
        # pad the histories as if the env had sat at s_0 under a zero action, earning nothing
        for _ in range(self.base_delay + 1):
            self._states.append(s0)
        self._inflight = deque([0.0] * self.base_delay)
        zero = _zero_action(self._act_space)
        for _ in range(self.n_pending):
            self._actions.append(zero)
        n_fill = self.n_pending if self.init_actions == "d" else max(self.n_pending - 1, 0)
        fill_return = 0.0
        for _ in range(n_fill):
            a = self._act_space.sample()
            if self.n_pending:
                self._actions.append(a)
            r, _, term, trunc, _ = self._base_step(a)
            fill_return += r
            if term or trunc:  # the fill ended the episode: start again
                return self.reset(options=options)
        info = dict(info)
        info["undelayed_obs"] = self._states[-1].copy()
        info["fill_return"] = fill_return
        return self._observe(), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.n_pending:
            self._actions.append(self._stored(action))
        undelayed_r, reward, terminated, truncated, info = self._base_step(action)
        if terminated or truncated:  # pay what is still in flight: nothing is lost
            reward += float(sum(self._inflight))
            self._inflight.clear()
        info = dict(info)
        info["undelayed_obs"] = self._states[-1].copy()
        info["undelayed_reward"] = undelayed_r
        return self._observe(), reward, terminated, truncated, info


class ActionDelayWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Action-delay form: the env applies the action chosen ``d`` steps ago; the agent sees
    the current state and the ``d`` actions not yet applied (flat Box). Integer delays only.

    At reset the queue holds ``d`` random actions (``init_actions="d"``) or ``d - 1`` random
    actions behind one zero action (``"d-1"``).
    """

    def __init__(self, env: gym.Env, delay: int, *, init_actions: InitActions = "d") -> None:
        gym.utils.RecordConstructorArgs.__init__(self, delay=delay, init_actions=init_actions)
        super().__init__(env)
        if int(delay) != delay or delay < 0:
            raise ConfigError(f"ActionDelayWrapper needs an integer delay >= 0, got {delay}")
        self.delay = int(delay)
        self.init_actions: InitActions = init_actions
        self._queue: deque[Any] = deque()
        s = env.observation_space
        a = env.action_space
        assert isinstance(s, spaces.Box)
        width = _action_width(a)
        if isinstance(a, spaces.Discrete):
            lo_a, hi_a = np.zeros(self.delay * width), np.ones(self.delay * width)
        else:
            assert isinstance(a, spaces.Box)
            lo_a, hi_a = np.tile(a.low.ravel(), self.delay), np.tile(a.high.ravel(), self.delay)
        self.observation_space = spaces.Box(
            np.concatenate([s.low.ravel(), lo_a]).astype(np.float32),
            np.concatenate([s.high.ravel(), hi_a]).astype(np.float32),
            dtype=np.float32,
        )

    def _observe(self, s: np.ndarray) -> np.ndarray:
        if self.delay == 0:
            return np.asarray(s, dtype=np.float32).ravel()
        acts = encode_actions(self.env.action_space, np.stack(list(self._queue))[None])[0]
        return np.concatenate([np.asarray(s).ravel(), acts]).astype(np.float32)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        s, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self.env.action_space.seed(seed)
        self._queue.clear()
        n_random = self.delay if self.init_actions == "d" else max(self.delay - 1, 0)
        for _ in range(self.delay - n_random):
            self._queue.append(_zero_action(self.env.action_space))
        for _ in range(n_random):
            self._queue.append(self.env.action_space.sample())
        return self._observe(s), dict(info)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        self._queue.append(action)
        applied = self._queue.popleft()
        s, r, terminated, truncated, info = self.env.step(applied)
        info = dict(info)
        info["applied_action"] = applied
        return self._observe(s), float(r), terminated, truncated, info

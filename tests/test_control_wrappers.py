"""Delay wrappers: exact timing of observations, actions and rewards; spaces; env_checker."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from control_fixtures import ClockEnv
from gymnasium.utils.env_checker import check_env

from fxdelay.common.errors import ConfigError
from fxdelay.control.lqg import LinearGaussianEnv
from fxdelay.control.wrappers import ActionDelayWrapper, DelayWrapper


def _action(env: gym.Env, k: int):
    return (
        (k % 5)
        if isinstance(env.action_space, gym.spaces.Discrete)
        else np.array([k % 7 - 3.0], np.float32)
    )


@pytest.mark.parametrize("delay", [1, 3, 5])
@pytest.mark.parametrize("discrete", [False, True], ids=["box", "discrete"])
@pytest.mark.parametrize("init_actions", ["d", "d-1"])
def test_observation_is_state_of_t_minus_d(delay: int, discrete: bool, init_actions: str) -> None:
    env = DelayWrapper(ClockEnv(discrete), delay, obs_format="dict", init_actions=init_actions)
    obs, info = env.reset(seed=0)
    n_fill = delay if init_actions == "d" else delay - 1
    assert info["undelayed_obs"][0] == n_fill
    chosen = []
    for k in range(1, 25):
        a = _action(env, k)
        chosen.append(a)
        obs, _, _, _, info = env.step(a)
        now = info["undelayed_obs"][0]
        # the observed state is exactly the one of d steps ago (padded with s_0 at the start)
        assert obs["state"][0] == max(now - delay, 0)
        # ...and the pending actions are exactly the last d actions applied
        if k >= delay:
            expect = np.array([np.asarray(c).reshape(-1)[0] for c in chosen[-delay:]])
            assert np.allclose(np.asarray(obs["actions"]).reshape(delay, -1)[:, 0], expect)
            # the observed state records the action chosen d steps before this one
            if k > delay:
                assert obs["state"][1] == pytest.approx(
                    float(np.asarray(chosen[k - delay - 1]).reshape(-1)[0])
                )


@pytest.mark.parametrize("delay", [1, 2, 4])
@pytest.mark.parametrize("discrete", [False, True], ids=["box", "discrete"])
def test_action_delay_applies_action_of_t_minus_d(delay: int, discrete: bool) -> None:
    env = ActionDelayWrapper(ClockEnv(discrete), delay)
    obs, _ = env.reset(seed=1)
    chosen = []
    for k in range(20):
        a = _action(env, k)
        chosen.append(a)
        obs, _, _, _, info = env.step(a)
        if k >= delay:
            assert np.allclose(
                np.asarray(info["applied_action"]).reshape(-1),
                np.asarray(chosen[k - delay]).reshape(-1),
            )
        assert obs[0] == k + 1  # the state itself is current


@pytest.mark.parametrize("delay", [0, 2, 5])
@pytest.mark.parametrize("init_actions", ["d", "d-1"])
def test_rewards_follow_observations_and_nothing_is_lost(delay: int, init_actions: str) -> None:
    env = DelayWrapper(ClockEnv(horizon=30), delay, init_actions=init_actions)
    obs, info = env.reset(seed=0)
    total_delayed, total_true = 0.0, info["fill_return"]
    done = False
    while not done:
        obs, r, term, trunc, info = env.step(np.array([1.0], np.float32))
        total_true += info["undelayed_reward"]
        total_delayed += r
        done = term or trunc
        if not done and obs[0] > 0:
            assert r == obs[0]  # ClockEnv's reward of the transition into s_t is t
    assert total_delayed == pytest.approx(total_true)
    assert total_true == pytest.approx(sum(range(1, 31)))


def test_non_integer_delay_through_persistence() -> None:
    env = DelayWrapper(
        ClockEnv(horizon=200), 2.5, persistence=2, obs_format="dict", init_actions="d"
    )
    assert env.n_pending == 3 and env.base_delay == 5
    obs, info = env.reset(seed=0)
    for k in range(10):
        obs, _, _, _, info = env.step(np.array([float(k)], np.float32))
        now = info["undelayed_obs"][0]
        assert now % 2 == 0  # each agent action is held for two base steps
        assert obs["state"][0] == now - 5
        assert obs["actions"].shape == (3, 1)
        assert obs["actions"][-1, 0] == k


def test_flat_and_memoryless_layouts() -> None:
    base = ClockEnv(discrete=True)
    flat = DelayWrapper(base, 3, init_actions="d")
    obs, _ = flat.reset(seed=0)
    assert obs.shape == (2 + 3 * 5,)
    assert np.allclose(obs[2:].reshape(3, 5).sum(1), 1.0)  # one-hot pending actions
    mem = DelayWrapper(ClockEnv(), 3, memoryless=True)
    obs, _ = mem.reset(seed=0)
    assert obs.shape == (2,)


def test_bad_delays_are_config_errors() -> None:
    with pytest.raises(ConfigError):
        DelayWrapper(ClockEnv(), 2.5)
    with pytest.raises(ConfigError):
        DelayWrapper(ClockEnv(), -1)


@pytest.mark.parametrize(
    "make",
    [
        lambda: DelayWrapper(gym.make("Pendulum-v1"), 5),
        lambda: DelayWrapper(gym.make("Pendulum-v1"), 5, obs_format="dict"),
        lambda: DelayWrapper(gym.make("Pendulum-v1"), 5, memoryless=True),
        lambda: DelayWrapper(gym.make("Pendulum-v1"), 1.5, persistence=2),
        lambda: DelayWrapper(gym.make("CartPole-v1"), 3),
        lambda: DelayWrapper(gym.make("CartPole-v1"), 3, obs_format="dict"),
        lambda: DelayWrapper(LinearGaussianEnv(), 2),
        lambda: ActionDelayWrapper(gym.make("Pendulum-v1"), 4),
    ],
    ids=[
        "pendulum-flat",
        "pendulum-dict",
        "pendulum-memoryless",
        "pendulum-1.5",
        "cartpole-flat",
        "cartpole-dict",
        "lqg",
        "action-delay",
    ],
)
def test_env_checker(make) -> None:
    check_env(make(), skip_render_check=True)


def test_pending_count_is_ceil_of_delay() -> None:
    for delay, pers in [(0.5, 2), (1.5, 2), (2.0, 1), (1 / 3, 3)]:
        env = DelayWrapper(ClockEnv(), delay, persistence=pers)
        assert env.n_pending == math.ceil(delay - 1e-9)


# -- mutation survivors (issue 14): padding, init_actions, delay 0, clipping, spaces ---------


class NegativeBoxClock(ClockEnv):
    """ClockEnv whose Box actions lie in [-3, -1]: the zero action is outside the space."""

    def __init__(self, horizon: int = 40) -> None:
        super().__init__(horizon=horizon)
        self.action_space = gym.spaces.Box(-3.0, -1.0, shape=(1,), dtype=np.float32)


class TerminatingClock(ClockEnv):
    """ClockEnv that terminates (not truncates) when t reaches the horizon."""

    def step(self, action):
        s, r, _, _, info = super().step(action)
        return s, r, self.t >= self.horizon, False, info


@pytest.mark.parametrize("delay", [1, 2])
def test_action_delay_d_minus_1_applies_the_clipped_zero_first(delay: int) -> None:
    """init_actions="d-1": the queue holds one zero action (clipped into [-3, -1]: -1)
    behind delay - 1 random ones; the action chosen at step k is applied at step k + delay."""
    env = ActionDelayWrapper(NegativeBoxClock(), delay, init_actions="d-1")
    env.reset(seed=0)
    chosen, applied = [], []
    for k in range(6):
        a = np.array([-1.5 - 0.25 * k], np.float32)
        chosen.append(a)
        obs, _, _, _, info = env.step(a)
        applied.append(info["applied_action"])
        assert env.action_space.contains(info["applied_action"])  # float32, inside [-3, -1]
        assert obs[1] == pytest.approx(float(applied[-1][0]))  # ClockEnv records it
    assert applied[0].tolist() == [-1.0]
    for k in range(1, delay):  # the random fill, never one of the chosen actions
        assert float(applied[k][0]) not in {float(c[0]) for c in chosen}
    for k in range(delay, 6):
        assert applied[k].tolist() == chosen[k - delay].tolist()


def test_action_delay_default_queue_is_all_random() -> None:
    env = ActionDelayWrapper(ClockEnv(), 3)
    assert env.init_actions == "d"
    env.reset(seed=0)
    applied = [env.step(np.array([5.0], np.float32))[4]["applied_action"] for _ in range(4)]
    fill = [float(np.asarray(a).reshape(-1)[0]) for a in applied[:3]]
    assert len(set(fill)) == 3 and 0.0 not in fill and 5.0 not in fill  # no zero padding
    assert all(-10.0 <= v <= 10.0 for v in fill)
    assert float(applied[3][0]) == 5.0


def test_action_delay_zero_is_the_undelayed_env() -> None:
    env = ActionDelayWrapper(ClockEnv(), 0)
    assert env.observation_space.shape == (2,)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.tolist() == [0.0, -99.0]
    assert env.observation_space.contains(obs)
    obs, r, _, _, info = env.step(np.array([4.0], np.float32))
    assert obs.dtype == np.float32 and obs.tolist() == [1.0, 4.0] and r == 1.0
    assert info["applied_action"].tolist() == [4.0]


def test_wrappers_build_float32_spaces_without_precision_warnings() -> None:
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # gymnasium warns when a float64 bound is cast down
        for env in (ActionDelayWrapper(ClockEnv(), 2), DelayWrapper(ClockEnv(), 2)):
            space = env.observation_space
            assert space.dtype == np.float32
            assert space.low.tolist() == [-1e6, -1e6, -10.0, -10.0]
            assert space.high.tolist() == [1e6, 1e6, 10.0, 10.0]


def test_delay_wrapper_errors_say_what_is_wrong() -> None:
    with pytest.raises(ConfigError, match=r"^delay must be >= 0, got -1$"):
        DelayWrapper(ClockEnv(), -1)

    class DiscreteObsClock(ClockEnv):
        def __init__(self) -> None:
            super().__init__()
            self.observation_space = gym.spaces.Discrete(3)

    with pytest.raises(ConfigError, match=r"^DelayWrapper needs a Box observation space$"):
        DelayWrapper(DiscreteObsClock(), 1)


def test_persistence_stops_holding_at_the_episode_end() -> None:
    """Horizon 5, each action held 2 base steps, one random fill: base steps 1-2 (fill),
    3-4, then 5 ends the episode halfway through the hold; nothing past t = 5 is stepped."""
    env = DelayWrapper(ClockEnv(horizon=5), 1, persistence=2, init_actions="d")
    _, info = env.reset(seed=0)
    assert info["undelayed_obs"][0] == 2 and info["fill_return"] == 1 + 2
    total = 0.0  # the delayed rewards, the fill's included, sum to the undelayed return
    ts, done = [], False
    while not done:
        _, r, term, trunc, info = env.step(np.array([1.0], np.float32))
        total += r
        ts.append(info["undelayed_obs"][0])
        done = term or trunc
    assert ts == [4, 5] and trunc and not term
    assert info["undelayed_reward"] == 5.0  # the half hold: one base step
    assert total == 1 + 2 + 3 + 4 + 5


def test_termination_passes_through_the_delay() -> None:
    env = DelayWrapper(TerminatingClock(horizon=4), 2, persistence=2)
    env.reset(seed=0)  # one random fill action held 2 base steps: t = 2
    _, _, term, trunc, info = env.step(np.array([1.0], np.float32))
    assert info["undelayed_obs"][0] == 4 and term is True and trunc is False


@pytest.mark.parametrize("discrete", [False, True], ids=["box", "discrete"])
def test_no_delay_has_no_pending_actions(discrete: bool) -> None:
    env = DelayWrapper(ClockEnv(discrete), 0, obs_format="dict")
    obs, _ = env.reset(seed=0)
    assert obs["state"].tolist() == [0.0, -99.0]
    assert obs["actions"].shape == ((0,) if discrete else (0, 1))
    assert env.observation_space.contains(obs)
    flat = DelayWrapper(ClockEnv(discrete), 0)
    obs, _ = flat.reset(seed=0)
    assert obs.dtype == np.float32 and obs.tolist() == [0.0, -99.0]
    obs, *_ = flat.step(3 if discrete else np.array([3.0], np.float32))
    assert obs.tolist() == [1.0, 3.0]


def test_pending_actions_are_recorded_as_the_space_holds_them() -> None:
    """Box actions enter the augmented state clipped to the bounds and in the space's dtype."""
    env = DelayWrapper(ClockEnv(), 2, obs_format="dict")
    env.reset(seed=0)
    env.step(np.array([-20.0], np.float32))
    obs, *_ = env.step(np.array([25.0], np.float32))
    assert obs["actions"][:, 0].tolist() == [-10.0, 10.0]
    flat = DelayWrapper(ClockEnv(), 2)
    flat.reset(seed=0)
    flat.step(np.array([-20.0], np.float32))
    obs, *_ = flat.step(np.array([25.0], np.float32))
    assert obs[2:].tolist() == [-10.0, 10.0]

    class HalfPrecisionClock(ClockEnv):
        def __init__(self) -> None:
            super().__init__()
            self.action_space = gym.spaces.Box(-10.0, 10.0, shape=(1,), dtype=np.float16)

    half = DelayWrapper(HalfPrecisionClock(), 1)
    half.reset(seed=0)
    obs, *_ = half.step(np.array([0.1]))
    assert obs[2] == np.float32(np.float16(0.1)) != np.float32(0.1)


def test_encode_actions_by_hand() -> None:
    from fxdelay.control.wrappers import encode_actions

    disc = gym.spaces.Discrete(3, start=1)
    got = encode_actions(disc, np.array([[1, 3], [2, 2]]))
    assert got.dtype == np.float32
    assert got.tolist() == [[1, 0, 0, 0, 0, 1], [0, 1, 0, 0, 1, 0]]
    box = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    k3 = np.array([[0.5, -0.5], [0.25, 0.0], [1.0, -1.0]], np.float32)  # three pending, no batch
    assert encode_actions(box, k3).tolist() == [0.5, -0.5, 0.25, 0.0, 1.0, -1.0]
    batched = np.stack([k3[None], -k3[None]])  # (2, 1, 3, 2)
    got = encode_actions(box, batched)
    assert got.shape == (2, 1, 6)
    assert got[1, 0].tolist() == [-0.5, 0.5, -0.25, 0.0, -1.0, 1.0]


@pytest.mark.parametrize("delay,persistence", [(1, 1), (3, 1), (5, 1), (2, 3)])
def test_pending_states_are_the_true_intermediate_states(delay: int, persistence: int) -> None:
    """On the clock (state ``[t, last applied action]``) the k-th pending state is the true
    state right after the k-th pending action, ``[t - d*p + k*p, a_k]``, and its last is
    the true current state; the observation never contains any of them but the oldest's
    predecessor."""
    env = DelayWrapper(ClockEnv(horizon=200), delay, persistence=persistence, init_actions="d")
    obs, info = env.reset(seed=0)
    for k in range(1, 15):
        a = np.array([k % 7 - 3.0], np.float32)
        obs, _, _, _, info = env.step(a)
        got = env.pending_states()
        assert got.shape == (delay, 2)
        np.testing.assert_array_equal(got[-1], info["undelayed_obs"])
        pending = obs[2:]  # the augmented state's pending actions, oldest first
        t_now = info["undelayed_obs"][0]
        for j in range(delay):
            np.testing.assert_array_equal(
                got[j], [t_now - (delay - 1 - j) * persistence, pending[j]]
            )
        # the delayed state is the one before the first pending action
        assert obs[0] == got[0][0] - persistence


def test_pending_states_right_after_a_d_minus_1_reset() -> None:
    """The paper's reset pads the oldest slot with a zero action "applied" to ``s_0``: the
    first pending state is ``s_0`` again, then the fill's states."""
    env = DelayWrapper(ClockEnv(), 3, init_actions="d-1")
    obs, info = env.reset(seed=0)
    got = env.pending_states()
    np.testing.assert_array_equal(got[0], [0.0, -99.0])  # s_0 of the clock
    np.testing.assert_array_equal(got[1:, 0], [1.0, 2.0])
    np.testing.assert_array_equal(got[1:, 1], obs[3:])  # the two random fill actions
    np.testing.assert_array_equal(got[-1], info["undelayed_obs"])


@pytest.mark.parametrize("delay,persistence", [(0, 1), (1.5, 2)])
def test_pending_states_needs_whole_agent_steps(delay: float, persistence: int) -> None:
    env = DelayWrapper(ClockEnv(), delay, persistence=persistence)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="whole agent steps"):
        env.pending_states()

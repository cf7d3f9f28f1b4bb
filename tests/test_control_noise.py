"""Stochastic-action noises: sampled moments against the exact ones; the uniform replacement."""

from __future__ import annotations

import numpy as np
import pytest
from control_fixtures import ClockEnv

from fxdelay.common.errors import ConfigError
from fxdelay.control.noise import NOISES, StochasticActionWrapper

N = 400_000


@pytest.mark.parametrize("name", sorted(NOISES))
def test_base_moments_match_the_distribution(name: str) -> None:
    spec = NOISES[name]
    x = spec.sample(np.random.default_rng(0), (N,))
    se_mean = np.sqrt(spec.var / N)
    assert abs(x.mean() - spec.mean) < 6 * se_mean
    # variance to 3 % (the lognormal(0, 1) tail makes its sample variance noisy: 10 %)
    tol = 0.10 if name == "lognormal1" else 0.03
    assert x.var() == pytest.approx(spec.var, rel=tol)


# Each noise written out by hand, independently of NoiseSpec: the numpy draw of its base
# variable X, the shift (X's mean) and the scale, and the standard deviation of the noise
# scale * (X - shift) worked out from the textbook variance of X.
#   Beta(a, b): var = a b / ((a + b)^2 (a + b + 1)); triangular(l, m, r): var =
#   (l^2 + m^2 + r^2 - lm - lr - mr) / 18; lognormal(0, s): mean e^(s^2/2),
#   var (e^(s^2) - 1) e^(s^2).
BY_HAND = {
    # name: (draw one X, shift, scale, std of the noise)
    "beta82": (lambda g: g.beta(8, 2, (1,)), 0.8, 2.0, 2 * np.sqrt(16 / (100 * 11))),  # 0.2412
    "beta22": (lambda g: g.beta(2, 2, (1,)), 0.5, 2.0, 2 * np.sqrt(4 / (16 * 5))),  # 0.4472
    "ushaped": (lambda g: g.beta(0.5, 0.5, (1,)), 0.5, 2.0, 2 * np.sqrt(0.25 / 2)),  # 0.7071
    "triangular": (
        lambda g: g.triangular(-2, 1, 2, (1,)),
        1 / 3,
        1.0,
        np.sqrt((4 + 1 + 4 + 2 + 4 - 2) / 18),  # 0.8498
    ),
    "lognormal1": (
        lambda g: g.lognormal(0, 1, (1,)),
        np.exp(0.5),
        1.0,
        np.sqrt((np.e - 1) * np.e),  # 2.1612
    ),
    "lognormal01": (
        lambda g: g.lognormal(0, 0.1, (1,)),
        np.exp(0.005),
        1.0,
        np.sqrt((np.exp(0.01) - 1) * np.exp(0.01)),  # 0.1003
    ),
}


def _applied(name: str, steps: int, seed: int = 3) -> np.ndarray:
    env = StochasticActionWrapper(ClockEnv(), name, seed=seed)
    env.reset(seed=seed)
    applied = []
    for _ in range(steps):
        _, _, _, trunc, info = env.step(np.array([0.0], np.float32))
        applied.append(info["applied"])
        if trunc:
            env.reset()  # no seed: the noise's generator runs on
    return np.asarray(applied)


def test_every_noise_is_written_out_by_hand() -> None:
    assert set(BY_HAND) == set(NOISES)


@pytest.mark.parametrize("name", sorted(BY_HAND))
def test_wrapper_applies_exactly_the_hand_written_draws(name: str) -> None:
    """reset(seed=s) seeds the noise generator with s + 7919; each step adds one draw
    scale * (X - shift) to the action (0 here) and clips it to ClockEnv's [-10, 10]."""
    draw, shift, scale, _ = BY_HAND[name]
    rng = np.random.default_rng(3 + 7_919)
    expected = [np.float32(np.clip(scale * (draw(rng)[0] - shift), -10, 10)) for _ in range(500)]
    np.testing.assert_array_equal(_applied(name, 500), np.asarray(expected, np.float64))


@pytest.mark.parametrize("name", sorted(BY_HAND))
def test_wrapper_noise_has_the_hand_worked_moments(name: str) -> None:
    _, _, _, std = BY_HAND[name]
    a = _applied(name, 20_000)
    # centred: the shift removes X's mean (dropping it would move the mean by >= 1/3)
    assert abs(a.mean()) < 6 * std / np.sqrt(len(a))
    # ClockEnv's bounds (±10) never clip these noises in practice, so the std carries over
    assert a.std() == pytest.approx(std, rel=0.15 if name == "lognormal1" else 0.05)


def test_known_base_parameters() -> None:
    assert NOISES["beta82"].mean == pytest.approx(0.8)
    assert NOISES["ushaped"].var == pytest.approx(0.125)
    assert NOISES["triangular"].mean == pytest.approx(1 / 3)
    assert NOISES["lognormal01"].mean == pytest.approx(np.exp(0.005))


def test_uniform_replaces_ten_percent() -> None:
    env = StochasticActionWrapper(ClockEnv(horizon=10**6), "uniform", seed=0)
    env.reset(seed=0)
    applied = np.array([env.step(np.array([0.0], np.float32))[4]["applied"] for _ in range(20_000)])
    replaced = applied != 0.0
    assert replaced.mean() == pytest.approx(0.1, abs=0.01)
    # replacements are uniform on [-10, 10]: mean 0, variance 100 / 3
    assert applied[replaced].var() == pytest.approx(100 / 3, rel=0.1)


def test_unknown_noise_is_a_config_error() -> None:
    with pytest.raises(ConfigError):
        StochasticActionWrapper(ClockEnv(), "cauchy")

"""The delay's one home: ``Delay`` (seconds on the trading side, steps on the control
side) and the one rule for ``n_pending``; the CLI spellings ``--delay-s`` and
``--delay-steps`` with the deprecated ``--delay``; cache keys unchanged by the move."""

from __future__ import annotations

from pathlib import Path

import pytest

from fxdelay.cli.main import build_parser
from fxdelay.common.delay import Delay
from fxdelay.common.errors import ConfigError
from fxdelay.market import MarketConfig


@pytest.mark.parametrize(
    "seconds, pending", [(0.0, 1), (10.0, 1), (60.0, 1), (60.5, 2), (120.0, 2), (121.0, 3)]
)
def test_trading_delay_in_bars_at_least_one(seconds, pending):
    assert Delay(seconds=seconds).n_pending == pending
    assert MarketConfig(delay_s=seconds).n_pending == pending
    assert MarketConfig().with_delay(seconds).delay == Delay(seconds=seconds)


@pytest.mark.parametrize("steps, pending", [(0, 0), (1, 1), (2.5, 3), (5, 5)])
def test_control_delay_in_steps(steps, pending):
    import gymnasium as gym

    from fxdelay.control.wrappers import DelayWrapper

    assert Delay(steps=steps).n_pending == pending
    wrapped = DelayWrapper(gym.make("Pendulum-v1"), delay=steps, persistence=2)
    assert wrapped.n_pending == pending  # 2.5 steps of 2 base steps each: 5 base steps


@pytest.mark.parametrize(
    "kw", [{}, {"seconds": 1.0, "steps": 1.0}, {"seconds": -1.0}, {"steps": float("nan")}]
)
def test_bad_delays_are_one_sentence(kw):
    with pytest.raises(ConfigError, match="^a delay is given|^delay must be"):
        Delay(**kw)


def test_str_names_the_unit():
    assert str(Delay(seconds=10)) == "10s" and str(Delay(steps=5)) == "5 steps"


def test_cache_keys_are_unchanged():
    """The Delay value changes no stage folder: the paper configuration's folders are the
    ones they were before it (its settings are the paper's, so they do not drift with the
    product defaults), and a DIDA run's key holds its delay once, in seconds, beside an
    expert key without one."""
    from fxdelay.pipeline import RunConfig

    p = RunConfig.paper()
    assert p.expert.folder_name() == "expert-0f3e057277a3"
    assert p.dida_run(0).folder(Path("R")).parent.name == "dida-f3152cca0377"
    run = RunConfig().dida_run(0, 20.0)
    key = run.key()
    assert set(key) == {"expert", "dida", "delay_s", "seed"} and key["delay_s"] == 20.0
    assert "delay_s" not in key["expert"]["market"]
    assert run.n_pending == run.market.n_pending == run.delay.n_pending == 1


@pytest.mark.parametrize(
    "argv, new",
    [
        (["backtest", "--year", "2019"], "--delay-s"),
        (["control", "dida", "--env", "LinearGaussian"], "--delay-steps"),
    ],
)
def test_delay_options_and_the_deprecated_spelling(argv, new, capsys):
    parser = build_parser(argv[0])
    assert parser.parse_args([*argv, new, "7"]).delay == 7.0
    assert "deprecated" not in capsys.readouterr().err
    assert parser.parse_args([*argv, "--delay", "3"]).delay == 3.0
    err = capsys.readouterr().err.strip()
    assert err == (
        f"fxdelay: warning: --delay is deprecated and will be removed in the next release; "
        f"use {new}"
    )

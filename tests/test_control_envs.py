"""Task building: MuJoCo's settotalmass notice is dropped, other warnings stay; seeds."""

from __future__ import annotations

import pytest

from fxdelay.control.envs import eval_seed, make_base_env, quiet_mujoco_deprecation, train_seed


def test_settotalmass_notice_is_dropped_and_other_warnings_kept(
    capfd: pytest.CaptureFixture[str],
) -> None:
    mujoco = pytest.importorskip("mujoco")
    make_base_env("HalfCheetah-v5").close()
    assert "settotalmass" not in capfd.readouterr().err
    with quiet_mujoco_deprecation():
        handler = mujoco.get_mju_user_warning()
        handler("compiler attribute 'settotalmass' is deprecated")
        handler("some other MuJoCo warning")
    err = capfd.readouterr().err
    assert "settotalmass" not in err and "some other MuJoCo warning" in err
    assert mujoco.get_mju_user_warning() is None  # the previous handler is back


def test_test_seeds_never_meet_training_seeds() -> None:
    test = {eval_seed(s) + i for s in range(50) for i in range(100)}
    train = {train_seed(s, it, k) for s in range(50) for it in (0, 399) for k in (0, 99_999)}
    assert max(test) < min(train)
    assert len({train_seed(0, 1, 0), train_seed(0, 0, 100_000 - 1), train_seed(1, 0, 0)}) == 3

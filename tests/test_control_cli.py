"""``fxdelay control ...`` end to end on the tiny linear-Gaussian task; help; error exits."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from fxdelay.cli.main import build_parser, main


def _run(args: list[str]) -> int:
    return main(["control", *args])


TINY = ["--iterations", "2", "--steps-per-iter", "400", "--n-envs", "4", "--eval-episodes", "2"]


def test_dida_command_writes_results_and_plot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = _run(
        ["dida", "--env", "LinearGaussian", "--delay-steps", "2", "--seeds", "0", "1", *TINY]
        + ["--reports-dir", str(tmp_path)]
    )
    assert rc == 0
    folder = tmp_path / "control" / "dida" / "LinearGaussian-d2"
    for name in ("results.json", "curves.csv", "manifest.json", "returns_vs_steps.png"):
        assert (folder / name).exists(), name
    res = json.loads((folder / "results.json").read_text())
    dida = res["methods"]["dida"]
    assert dida["seeds"] == [0, 1] and len(dida["curves"][0]) == 2
    assert res["summary"]["dida"]["final"]["n"] == 2
    assert len(res["references"]["random"]) == 2
    trial = tmp_path / "control/dida/trials/LinearGaussian-d2/dida/seed1"
    assert (trial / "policy.pt").exists() and (trial / "checkpoint.pt").exists()
    rows = list(csv.DictReader(open(tmp_path / "control/dida/summary.csv")))
    assert {r["method"] for r in rows} == {"dida"} and len(rows) == 2
    assert "DIDA" in capsys.readouterr().out


def test_delay_sweep_and_noise_commands(tmp_path: Path) -> None:
    common = ["--iterations", "1", *TINY[2:], "--seeds", "0", "--reports-dir", str(tmp_path)]
    assert _run(["delay-sweep", "--env", "LinearGaussian", "--delays", "0", "2", *common]) == 0
    root = tmp_path / "control/delay-sweep"
    assert (root / "LinearGaussian-d0/results.json").exists()
    assert (root / "LinearGaussian-d2/results.json").exists()
    assert (root / "LinearGaussian-return_vs_delay.png").exists()
    noises = ["--noises", "beta82", "triangular"]
    assert _run(["noise", "--env", "LinearGaussian", *noises, *common]) == 0
    assert (tmp_path / "control/noise/LinearGaussian-noises.png").exists()


def _options(parser) -> list:
    """Every option action of every (sub)parser below ``parser``."""
    out = []
    for action in parser._actions:
        if action.option_strings and action.dest != "help":
            out.append((parser.prog, action))
        choices = getattr(action, "choices", None)
        if isinstance(choices, dict):
            for sub in choices.values():
                out += _options(sub)
    return out


def test_every_control_option_has_help_text() -> None:
    parser = build_parser()
    control = next(a.choices["control"] for a in parser._actions if isinstance(a.choices, dict))
    missing = [f"{prog} {a.option_strings[0]}" for prog, a in _options(control) if not a.help]
    assert missing == []


@pytest.mark.parametrize(
    "args",
    [
        ["dida", "--env", "LinearGaussian", "--baselines", "x-sac", "--iterations", "1"],
        ["dida", "--env", "NoSuchEnv-v0", "--iterations", "1"],
        ["dida", "--env", "LinearGaussian", "--delay-steps", "2.5", "--iterations", "1"],
        ["dida", "--env", "LinearGaussian", "--eval-episodes", "0"],
        ["noise", "--env", "LinearGaussian", "--noises", "cauchy"],
        ["sweep", "--envs", "LinearGaussian", "--runner", "sequential", "--address", "auto"],
    ],
    ids=["bad-baseline", "bad-env", "fractional-delay", "no-episodes", "bad-noise", "address"],
)
def test_user_errors_exit_2(
    args: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run([*args, "--reports-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fxdelay: error:") and "Traceback" not in err
    assert not (tmp_path / "control" / "dida" / "LinearGaussian-d2p5").exists()


def test_algo_alone_picks_the_zoo_agent() -> None:
    """``--algo tqc`` without ``--expert`` imitates the zoo's TQC (it was once dropped
    silently, and the task's default SAC ran); with ``--expert trained`` it is refused."""
    from fxdelay.cli.control import _spec
    from fxdelay.common.errors import ConfigError
    from fxdelay.control.experts import ExpertSpec

    def spec(*argv: str):  # noqa: ANN202
        return _spec(build_parser().parse_args(["control", "sweep", *argv]))

    assert spec() is None  # the task's default expert (zoo SAC; Reacher's trained SAC)
    assert spec("--algo", "tqc") == ExpertSpec(kind="zoo", algo="tqc")
    assert spec("--expert", "zoo") == ExpertSpec(kind="zoo", algo="sac")
    assert spec("--expert", "trained", "--expert-seed", "3") == ExpertSpec("trained", "sac", 3)
    with pytest.raises(ConfigError, match="--algo picks a zoo agent"):
        spec("--expert", "trained", "--algo", "tqc")

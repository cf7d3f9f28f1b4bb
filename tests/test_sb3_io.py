"""SB3 archives are read without letting SB3 unpickle (docs/security.md): the zoo
experts load through the trusted unpickler and act exactly as SB3's own loader makes
them act; an archive whose pickled field would create a marker file is refused naming
the file and the field, by the library and by the CLI (exit 2), and the marker never
appears."""

from __future__ import annotations

import base64
import json
import pickle
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fxdelay.common.integrity import UnsafeFileError
from fxdelay.control.sb3_io import trusted_loads

ZOO = Path(__file__).resolve().parents[2] / "shared" / "experts" / "sb3-zoo"


class Payload:
    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _zoo(name: str) -> Path:
    path = ZOO / name
    if not path.is_file():
        pytest.skip(f"{path} is not here")
    return path


@pytest.mark.parametrize("algo", ["sac", "tqc"])
def test_zoo_experts_act_as_with_sb3s_own_loader(algo):
    from sb3_contrib import TQC
    from stable_baselines3 import SAC

    from fxdelay.control.envs import make_base_env
    from fxdelay.control.experts import ExpertSpec, load_expert

    path = _zoo(f"{algo}_Pendulum-v1.zip")
    cls = SAC if algo == "sac" else TQC
    env = make_base_env("Pendulum-v1")
    custom = {
        "observation_space": env.observation_space,
        "action_space": env.action_space,
        "lr_schedule": lambda _: 0.0,
        "learning_rate": 0.0,
    }
    plain = cls.load(path, custom_objects=custom, device="cpu")  # SB3 unpickles the rest
    ours = load_expert("Pendulum-v1", ExpertSpec(kind="zoo", algo=algo), experts_root=ZOO.parent)
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 3)).astype(np.float32)
    want, _ = plain.predict(obs, deterministic=True)
    assert np.array_equal(ours.predict_batch(obs), want)


def test_the_trusted_unpickler_builds_data_and_refuses_code(tmp_path):
    from collections import deque

    assert trusted_loads(pickle.dumps(deque([np.float64(1.5)], maxlen=3)))[0] == 1.5
    assert np.array_equal(trusted_loads(pickle.dumps(np.arange(4))), np.arange(4))
    marker = tmp_path / "marker"
    with pytest.raises(Exception, match="io.open"):
        trusted_loads(pickle.dumps(Payload(marker)))
    assert not marker.exists()


def _crafted(tmp_path: Path, marker: Path) -> Path:
    """The zoo Pendulum SAC with one pickled field swapped for the payload."""
    src = _zoo("sac_Pendulum-v1.zip")
    root = tmp_path / "experts"
    dest = root / "sb3-zoo" / src.name
    dest.parent.mkdir(parents=True)
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dest, "w") as zout:
        for item in zin.infolist():
            body = zin.read(item.filename)
            if item.filename == "data":
                data = json.loads(body)
                blob = base64.b64encode(pickle.dumps(Payload(marker))).decode()
                data["policy_kwargs"] = {":type:": "<class 'dict'>", ":serialized:": blob}
                body = json.dumps(data).encode()
            zout.writestr(item, body)
    return root


def test_a_crafted_expert_archive_is_refused(tmp_path):
    from fxdelay.control.experts import ExpertSpec, load_expert

    marker = tmp_path / "marker"
    root = _crafted(tmp_path, marker)
    zip_path = root / "sb3-zoo" / "sac_Pendulum-v1.zip"
    probe = json.loads(zipfile.ZipFile(zip_path).read("data"))["policy_kwargs"]
    code = f"import base64, pickle; pickle.loads(base64.b64decode({probe[':serialized:']!r}))"
    subprocess.run([sys.executable, "-c", code], check=False, capture_output=True)
    assert marker.exists(), "the payload would not run: the test could not catch anything"
    marker.unlink()
    with pytest.raises(UnsafeFileError) as err:
        load_expert("Pendulum-v1", ExpertSpec(kind="zoo", algo="sac"), experts_root=root)
    msg = str(err.value)
    assert msg.startswith(f"{zip_path} is refused (") and "'policy_kwargs'" in msg
    assert "io.open" in msg and not marker.exists()


def test_the_cli_refuses_a_crafted_experts_dir_with_exit_2(tmp_path, capsys):
    from fxdelay.cli.main import main

    marker = tmp_path / "marker"
    root = _crafted(tmp_path, marker)
    args = ["control", "dida", "--env", "Pendulum-v1", "--delay-steps", "2", "--seeds", "0"]
    args += ["--iterations", "1", "--steps-per-iter", "60", "--n-envs", "3", "--eval-episodes"]
    args += ["1", "--runner", "sequential", "--experts-dir", str(root)]
    assert main([*args, "--reports-dir", str(tmp_path / "out")]) == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(errors) == 1 and errors[0].startswith("fxdelay: error:"), errors
    assert "sac_Pendulum-v1.zip is refused" in errors[0] and not marker.exists()

"""No pickle runs on load (issue 23): a forest or a control DIDA checkpoint whose payload
would create a marker file if it were unpickled is refused in one sentence naming the
file, and the marker never appears. Each payload is first shown to be live: unpickled
on purpose, it does create the marker, so these tests would catch a loader that
unpickles."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from fxdelay.common.checkpoint import Checkpoint
from fxdelay.common.integrity import DamagedFileError, UnsafeFileError, file_record
from fxdelay.common.manifest import write_json_atomic, write_manifest
from fxdelay.common.stage import load_or_build
from fxdelay.learning.dida import DIDAConfig
from fxdelay.learning.dida_run import DIDARunConfig, read_dida_run
from fxdelay.learning.expert import ExpertConfig
from fxdelay.learning.imitators import ExtraTreesImitator, ExtraTreesParams, FeatureBlock


class Payload:
    """Unpickling this creates ``marker``: what a crafted file could do as the reader."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _is_live(write, marker: Path, tmp_path: Path) -> None:
    """Unpickle a copy of the payload in a fresh interpreter: the marker appears."""
    probe = tmp_path / "probe.bin"
    write(probe)
    code = f"import pickle, torch; torch.load({str(probe)!r}, weights_only=False)"
    if probe.read_bytes()[:1] == b"\x80":
        code = f"import pickle; pickle.load(open({str(probe)!r}, 'rb'))"
    subprocess.run([sys.executable, "-c", code], check=False, capture_output=True)
    assert marker.exists(), "the payload would not run: the test could not catch anything"
    marker.unlink()


PARAMS = ExtraTreesParams(n_estimators=4, threads=1)


def _fitted() -> ExtraTreesImitator:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, 3)).astype(np.float32)
    h = rng.integers(0, 3, 600)
    y = np.sign(x[:, 0]).astype(np.int8)
    im = ExtraTreesImitator(PARAMS, 0, 1)
    im.fit(1, x, h, y, np.ones(600))
    return im


def test_a_forest_that_would_need_pickle_is_refused(tmp_path):
    marker = tmp_path / "marker"
    im = _fitted()
    folder = tmp_path / "run"
    folder.mkdir()
    im.save(folder)
    back = ExtraTreesImitator.load(folder, PARAMS, 0, 1, 1)  # the npz layout loads
    block = FeatureBlock(np.random.default_rng(1).normal(size=(2, 50, 3)), 1)
    assert (back.table(block) == im.table(block)).all()

    def write(p: Path) -> None:
        p.write_bytes(pickle.dumps(Payload(marker)))

    _is_live(write, marker, tmp_path)
    # an older fxdelay's layout: forest.joblib instead of forest.npz
    (folder / "forest.npz").unlink()
    write(folder / "forest.joblib")
    with pytest.raises(UnsafeFileError) as err:
        ExtraTreesImitator.load(folder, PARAMS, 0, 1, 1)
    msg = str(err.value)
    assert str(folder / "forest.joblib") in msg and "pickle" in msg and "\n" not in msg
    assert not marker.exists()


def _received_dida_folder(tmp_path: Path, marker: Path) -> tuple[DIDARunConfig, Path]:
    """A DIDA run folder as someone could send it: an old-layout forest holding the
    payload, and a manifest rewritten so that every hash matches."""
    cfg = DIDARunConfig(
        ExpertConfig(), DIDAConfig(iterations=2, imitator="extra-trees", params=PARAMS), 10.0, 0
    )
    folder = cfg.folder(tmp_path)
    folder.mkdir(parents=True)
    (folder / "forest.json").write_text(json.dumps({"iteration": 1}))
    (folder / "forest.joblib").write_bytes(pickle.dumps(Payload(marker)))
    write_json_atomic(folder / "scores.json", [])
    write_manifest(folder, kind="dida", config=cfg, key=cfg.key(), selected_iteration=1, years=[])
    return cfg, folder


def test_a_received_dida_run_with_a_pickled_forest_is_refused_or_rebuilt(tmp_path, capsys):
    marker = tmp_path / "marker"
    cfg, folder = _received_dida_folder(tmp_path, marker)
    with pytest.raises(UnsafeFileError, match="forest.joblib is refused"):
        read_dida_run(cfg, folder)
    # a command that cannot rebuild: one sentence naming the file (the CLI's exit 2)
    with pytest.raises(UnsafeFileError) as err:
        load_or_build(
            folder, what="DIDA", load=lambda f, m: read_dida_run(cfg, f, m), build=None, say=print
        )
    assert str(folder / "forest.joblib") in str(err.value)
    # one that can (the user's own old cache): one line naming it, then the stage is rebuilt
    said: list[str] = []
    out = load_or_build(
        folder,
        what="DIDA seed 0",
        load=lambda f, m: read_dida_run(cfg, f, m),
        build=lambda: "rebuilt",
        say=said.append,
    )
    assert out == "rebuilt" and len(said) == 1
    assert str(folder / "forest.joblib") in said[0] and "rebuilding DIDA seed 0" in said[0]
    assert not marker.exists()


# -- control DIDA checkpoints ------------------------------------------------------------


@pytest.fixture(scope="module")
def control_checkpoint(tmp_path_factory):
    from fxdelay.control.dida import DIDA, DIDAConfig
    from fxdelay.control.envs import LQG_ID, TaskSpec
    from fxdelay.control.experts import load_expert

    folder = tmp_path_factory.mktemp("ctrl")
    task = TaskSpec(LQG_ID, delay=1, episode_length=20)
    cfg = DIDAConfig(iterations=1, steps_per_iter=60, n_envs=3, net_arch=(4,), eval_episodes=1)
    DIDA(task, load_expert(LQG_ID), cfg).learn(checkpoint=folder / "checkpoint.pt")
    return folder, lambda: DIDA(task, load_expert(LQG_ID), cfg)


def _copy(src: Path, dest: Path) -> Path:
    dest.mkdir()
    for p in src.iterdir():
        (dest / p.name).write_bytes(p.read_bytes())
    return dest / "checkpoint.pt"


def test_a_control_checkpoint_loads_without_pickle(control_checkpoint, tmp_path):
    folder, make = control_checkpoint
    path = _copy(folder, tmp_path / "c")
    index = json.loads(path.read_text())  # the index is JSON
    tensors = path.parent / index["tensors"]
    assert index["files"][tensors.name] == file_record(tensors)
    algo = make()
    algo.load_checkpoint(path)
    assert algo.iteration == 1 and len(algo.history) == 1


def test_a_pickled_control_checkpoint_is_refused(control_checkpoint, tmp_path):
    """The old layout (one torch pickle at checkpoint.pt) holding the payload."""
    marker = tmp_path / "marker"
    folder, make = control_checkpoint

    def write(p: Path) -> None:
        torch.save({"policy": Payload(marker)}, p)

    _is_live(write, marker, tmp_path)
    path = _copy(folder, tmp_path / "c")
    write(path)
    with pytest.raises(UnsafeFileError) as err:
        make().learn(checkpoint=path)
    msg = str(err.value)
    assert msg.startswith(f"{path} is refused (") and "never unpickled" in msg
    assert "\n" not in msg and not marker.exists()


def test_a_crafted_tensors_file_with_rewritten_hashes_is_refused(control_checkpoint, tmp_path):
    """The new layout, its tensors file swapped for the payload and the index's SHA-256
    rewritten to match: the hash passes, ``weights_only=True`` refuses."""
    marker = tmp_path / "marker"
    folder, make = control_checkpoint
    path = _copy(folder, tmp_path / "c")
    index = json.loads(path.read_text())
    tensors = path.parent / index["tensors"]
    torch.save({"policy": Payload(marker)}, tensors)
    index["files"][tensors.name] = file_record(tensors)
    path.write_text(json.dumps(index))
    with pytest.raises(UnsafeFileError) as err:
        make().learn(checkpoint=path)
    assert str(tensors) in str(err.value) and not marker.exists()


def test_a_damaged_control_checkpoint_is_named(control_checkpoint, tmp_path):
    folder, make = control_checkpoint
    path = _copy(folder, tmp_path / "c")
    tensors = path.parent / json.loads(path.read_text())["tensors"]
    tensors.write_bytes(tensors.read_bytes()[:100])
    with pytest.raises(DamagedFileError, match=f"{tensors.name} is damaged"):
        make().learn(checkpoint=path)


def test_checkpoint_index_is_written_last_and_names_only_whole_files(tmp_path):
    ckpt = Checkpoint(tmp_path, {"key": {"a": (1, 2)}, "seed": 3})
    (tmp_path / "a.npz").write_bytes(b"one")
    ckpt.commit({"iteration": 1}, written=["a.npz"])
    (tmp_path / "b.npz").write_bytes(b"two")
    ckpt.commit({"iteration": 2}, written=["b.npz"], drop=["a.npz"])
    assert not (tmp_path / "a.npz").exists()
    again = Checkpoint(tmp_path, {"key": {"a": [1, 2]}, "seed": 3})
    assert again.read() == {"iteration": 2} and set(again.files) == {"b.npz"}
    assert Checkpoint(tmp_path, {"key": {"a": [1, 2]}, "seed": 4}).read() is None
    (tmp_path / "b.npz").write_bytes(b"TWO")
    with pytest.raises(DamagedFileError, match="b.npz is damaged"):
        again.read()


def test_the_cli_refuses_a_pickled_checkpoint_in_one_sentence_with_exit_2(tmp_path, capsys):
    """`fxdelay control dida` finding the payload where its trial's checkpoint goes: exit
    2, one line on stderr naming the file, the marker never created."""
    from fxdelay.cli.main import main

    marker = tmp_path / "marker"
    trial = tmp_path / "control/dida/trials/LinearGaussian-d2/dida/seed0"
    trial.mkdir(parents=True)
    torch.save({"policy": Payload(marker)}, trial / "checkpoint.pt")
    args = ["control", "dida", "--env", "LinearGaussian", "--delay-steps", "2", "--seeds", "0"]
    args += ["--iterations", "1", "--steps-per-iter", "60", "--n-envs", "3"]
    args += ["--eval-episodes", "1", "--runner", "sequential", "--reports-dir", str(tmp_path)]
    assert main(args) == 2
    errors = [ln for ln in capsys.readouterr().err.splitlines() if "error" in ln]
    assert len(errors) == 1 and errors[0].startswith("fxdelay: error:"), errors
    assert str(trial / "checkpoint.pt") in errors[0] and "never unpickled" in errors[0]
    assert not marker.exists()

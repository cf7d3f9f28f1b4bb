"""The generic integrity machinery: manifests that list files, checks, locks, staging."""

from __future__ import annotations

import fcntl
import json
import os

import pytest

from fxdelay.common import integrity
from fxdelay.common.integrity import DamagedFileError, check_listed, read_verified
from fxdelay.common.lock import lock_path, resume_path, stage_lock
from fxdelay.common.manifest import read_json, staged_dir, write_manifest
from fxdelay.common.stage import load_or_build


def _stage(folder, payload=b"0123456789" * 100):
    with staged_dir(folder) as tmp:
        (tmp / "model.bin").write_bytes(payload)
        (tmp / "sub").mkdir()
        (tmp / "sub" / "table.npy").write_bytes(b"abc")
        write_manifest(tmp, kind="test", config={"a": 1})
    return folder


def test_manifest_lists_every_file_with_size_and_hash(tmp_path):
    folder = _stage(tmp_path / "s")
    man = read_verified(folder, kind="test")
    assert set(man["files"]) == {"model.bin", "sub/table.npy"}
    assert man["files"]["model.bin"]["size"] == 1000
    assert man["files"]["model.bin"]["hashed_bytes"] == 1000
    assert len(man["files"]["model.bin"]["sha256"]) == 64


def test_a_sub_stage_is_listed_by_its_own_manifest(tmp_path):
    """A root over finished sub-stages (a control sweep over its trials) lists each one by
    its manifest's size and SHA-256 (worked with hashlib here), not by its files; a
    sub-folder without a manifest still has each file hashed. Damage is still caught:
    a changed sub-manifest by the root's check, a damaged file of the sub-stage by the
    sub-manifest when it is reached through the root (``check_listed``)."""
    import hashlib

    root = tmp_path / "sweep"
    trial = root / "trials" / "t" / "seed0"
    trial.mkdir(parents=True)
    (trial / "ckpt.pt").write_bytes(b"x" * 500)
    write_manifest(trial, kind="trial", config={})
    (root / "loose").mkdir()
    (root / "loose" / "part.bin").write_bytes(b"abc")
    (root / "summary.csv").write_text("a,b\n")
    write_manifest(root, kind="sweep", config={})

    files = read_verified(root, kind="sweep")["files"]
    assert set(files) == {"trials/t/seed0/manifest.json", "loose/part.bin", "summary.csv"}
    sub = (trial / "manifest.json").read_bytes()
    assert files["trials/t/seed0/manifest.json"] == {
        "size": len(sub),
        "sha256": hashlib.sha256(sub).hexdigest(),
        "hashed_bytes": len(sub),
        "sub_manifest": True,
    }
    assert files["loose/part.bin"]["sha256"] == hashlib.sha256(b"abc").hexdigest()
    assert "sub_manifest" not in files["loose/part.bin"]

    man = read_verified(root)
    assert check_listed(root, man, "trials/t/seed0/ckpt.pt") == trial / "ckpt.pt"
    with pytest.raises(DamagedFileError, match="not listed"):
        check_listed(root, man, "trials/t/seed0/other.pt")
    (trial / "ckpt.pt").write_bytes(b"y" * 500)  # the sub-stage's file: its manifest sees it
    with pytest.raises(DamagedFileError, match="SHA-256") as info:
        check_listed(root, man, "trials/t/seed0/ckpt.pt")
    assert info.value.path == trial / "ckpt.pt"
    (trial / "ckpt.pt").write_bytes(b"x" * 500)
    (trial / "manifest.json").write_bytes(sub.replace(b'"trial"', b'"tria1"'))  # same size
    with pytest.raises(DamagedFileError, match="SHA-256") as info:
        read_verified(root)
    assert info.value.path == trial / "manifest.json"
    with pytest.raises(DamagedFileError, match="SHA-256") as info:
        check_listed(root, man, "trials/t/seed0/ckpt.pt")
    assert info.value.path == trial / "manifest.json"
    (trial / "manifest.json").write_bytes(sub)
    (root / "loose" / "part.bin").write_bytes(b"abd")  # no manifest of its own: hashed here
    with pytest.raises(DamagedFileError, match="SHA-256") as info:
        read_verified(root)
    assert info.value.path == root / "loose" / "part.bin"


@pytest.mark.parametrize(
    "damage, reason",
    [
        (lambda f: (f / "model.bin").write_bytes(b"0123"), "4 bytes where 1000"),
        (lambda f: (f / "model.bin").write_bytes(b"x" * 1000), "SHA-256"),
        (lambda f: (f / "sub" / "table.npy").unlink(), "missing"),
        (lambda f: (f / "manifest.json").write_text("{not json"), "not valid JSON"),
        (lambda f: (f / "manifest.json").unlink(), "missing"),
        (lambda f: (f / "manifest.json").write_text('{"kind": "test"}'), "lists no files"),
    ],
)
def test_each_kind_of_damage_names_the_file(tmp_path, damage, reason):
    folder = _stage(tmp_path / "s")
    damage(folder)
    with pytest.raises(DamagedFileError, match=reason) as info:
        read_verified(folder)
    assert info.value.path.parent in (folder, folder / "sub")
    assert str(info.value).count("\n") == 0


def test_large_files_hash_a_bounded_prefix(tmp_path, monkeypatch):
    monkeypatch.setattr(integrity, "FULL_HASH_BYTES", 100)
    monkeypatch.setattr(integrity, "PREFIX_HASH_BYTES", 10)
    folder = _stage(tmp_path / "s")
    rec = read_json(folder / "manifest.json")["files"]["model.bin"]
    assert rec["hashed_bytes"] == 10 and rec["size"] == 1000
    data = bytearray((folder / "model.bin").read_bytes())
    data[500] ^= 1  # beyond the prefix: accepted, as documented
    (folder / "model.bin").write_bytes(bytes(data))
    read_verified(folder)
    data[5] ^= 1  # inside it: caught
    (folder / "model.bin").write_bytes(bytes(data))
    with pytest.raises(DamagedFileError, match="SHA-256"):
        read_verified(folder)
    (folder / "model.bin").write_bytes(bytes(data[:999]))  # truncated: the size catches it
    with pytest.raises(DamagedFileError, match="999 bytes"):
        read_verified(folder)


def test_read_json_names_the_bad_file(tmp_path):
    p = tmp_path / "scores.json"
    p.write_text("[1, 2")
    with pytest.raises(DamagedFileError, match="scores.json is damaged"):
        read_json(p)


def test_staged_dir_replaces_whole_and_lock_cleans_leftovers(tmp_path):
    folder = _stage(tmp_path / "s")
    _stage(folder, payload=b"new")
    assert (folder / "model.bin").read_bytes() == b"new"
    # what a writer killed mid-way leaves: a hidden temporary folder, never the stage
    (tmp_path / ".s.abc123").mkdir()
    resume_path(folder).mkdir()
    with stage_lock(folder):
        pass
    assert not (tmp_path / ".s.abc123").exists()
    assert resume_path(folder).exists() and lock_path(folder).exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".s.lock", ".s.resume", "s"]


def test_a_failed_build_leaves_nothing_that_looks_finished(tmp_path):
    with pytest.raises(RuntimeError), staged_dir(tmp_path / "s") as tmp:
        (tmp / "half.bin").write_bytes(b"x")
        raise RuntimeError("killed")
    assert not (tmp_path / "s").exists()


def test_load_or_build_rebuilds_damage_and_says_so(tmp_path):
    folder = _stage(tmp_path / "s")
    (folder / "model.bin").write_bytes(b"")
    said: list[str] = []
    built = load_or_build(
        folder,
        what="the test stage",
        load=lambda f, m: "loaded",
        build=lambda: _stage(folder) and "built",
        say=said.append,
    )
    assert built == "built"
    assert len(said) == 1 and "model.bin is damaged (0 bytes where 1000" in said[0]
    assert "rebuilding the test stage" in said[0]
    again = load_or_build(folder, what="x", load=lambda f, m: "loaded", build=None, say=said.append)
    assert again == "loaded" and len(said) == 1


def test_load_or_build_without_a_builder_is_one_sentence(tmp_path):
    folder = _stage(tmp_path / "s")
    (folder / "manifest.json").write_text("")
    with pytest.raises(DamagedFileError) as info:
        load_or_build(
            folder, what="x", load=lambda f, m: 1, build=None, say=print, hint="retrain it"
        )
    msg = str(info.value)
    assert "manifest.json is damaged" in msg and msg.endswith("retrain it") and "\n" not in msg


def _held_elsewhere(folder) -> bool:
    """Whether the stage's flock is held: a second open file description (what a second
    process sees) cannot take it without waiting. Closing it lets go of what it took."""
    fd = os.open(lock_path(folder), os.O_RDWR)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def test_load_or_build_rebuild_builds_a_whole_stage_under_its_lock(tmp_path):
    """``rebuild`` (``--force``): the whole stage is neither verified nor loaded but built,
    while the stage's flock is held (a second open file description cannot take it)."""
    folder = _stage(tmp_path / "s")
    said: list[str] = []

    def build():
        assert _held_elsewhere(folder)
        return "built"

    def load(f, m):
        raise AssertionError("a rebuild must not load the stage")

    assert (
        load_or_build(folder, what="x", load=load, build=build, say=said.append, rebuild=True)
        == "built"
    )
    assert said == []
    with pytest.raises(ValueError, match="cannot rebuild x"):
        load_or_build(folder, what="x", load=load, build=None, say=said.append, rebuild=True)


def test_lock_is_reentrant_in_one_process(tmp_path):
    with stage_lock(tmp_path / "s"), stage_lock(tmp_path / "s"):
        pass


def test_a_held_lock_makes_another_holder_wait(tmp_path):
    """The lock is an flock: a second open file description cannot take it while held
    (what a second process sees), and gets it as soon as the first lets go."""
    folder = tmp_path / "s"
    with stage_lock(folder):
        assert _held_elsewhere(folder)
    assert not _held_elsewhere(folder)


def test_manifest_is_written_last_and_json(tmp_path):
    folder = _stage(tmp_path / "s")
    man = json.loads((folder / "manifest.json").read_text())
    assert man["kind"] == "test" and "versions" in man and "config_hash" in man


def test_staged_folders_follow_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        folder = _stage(tmp_path / "s")
    finally:
        os.umask(old)
    assert folder.stat().st_mode & 0o777 == 0o755
    assert (folder / "manifest.json").stat().st_mode & 0o777 == 0o644

"""Which committed control folders carry which references, and what a re-measurement moves.

Every normalised control score is ``(score - random) / (undelayed expert - random)`` with the
references of its own folder's ``expert`` trials (:func:`fxdelay.control.experiments.aggregate`),
and ``run_ctrl.sh`` copies the committed reference trials of a task into a new folder
instead of measuring them again. So many folders carry one measurement, made once under
the libraries and machine of that day. A MuJoCo task's 1,000-step return is chaotic in the
simulator's last bits: a MuJoCo release (4.0.1 -> 4.1.0 moved HalfCheetah's random
reference) or another CPU's float32 kernels (the expert's actions) re-draws the references
without any change to the protocol. This module makes that visible from the committed files
alone; the published block ``control.references`` (docs/control.md) renders it:

* :func:`reference_sets`: per task and expert, each distinct set of references (exact
  floats of every test episode), the folders carrying it, when it was first committed,
  the MuJoCo version its folder recorded, and which other sets share its random episodes
  bit for bit (the random reference needs no expert, so it depends on the simulator alone);
* :func:`renormalised_rows`: the committed folders' final normalised scores recomputed with
  another reference set of the same task and expert (a fresh measurement), and the change.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fxdelay.control.envs import TaskSpec, task_tag

REFERENCES = ("undelayed", "naive", "random")


@dataclass
class ReferenceSet:
    """One measurement of a task's references: per seed, the mean test return of each."""

    task: str
    expert: str
    returns: dict[int, dict[str, float]]
    folders: list[str] = field(default_factory=list)
    created: list[str] = field(default_factory=list)
    mujoco: set[str] = field(default_factory=set)

    def mean(self, seed: int, ref: str) -> float:
        return self.returns[seed][ref]

    def normalised(self, seed: int, value: float) -> float:
        """``value`` on this set's scale for ``seed``: 0 = random, 1 = undelayed expert."""
        u, r = self.mean(seed, "undelayed"), self.mean(seed, "random")
        return (value - r) / (u - r)

    @property
    def first(self) -> str:
        return min(self.created) if self.created else "?"


def _expert_label(e: Mapping[str, Any]) -> str:
    return f"{e['kind']} {e['algo']}" if e["kind"] == "zoo" else f"trained sac seed {e['seed']}"


def _read_references(folder: Path) -> dict[tuple[str, str], dict[int, dict[str, float]]]:
    """Per (task, expert) of a sweep folder, per seed, its references (each task's
    ``results.json``, which the sweep writes from its ``expert`` trials)."""
    out: dict[tuple[str, str], dict[int, dict[str, float]]] = {}
    for res in sorted(folder.glob("*/results.json")):
        d = json.loads(res.read_text())
        refs = d["references"]
        out[(res.parent.name, _expert_label(d["expert"]))] = {
            int(seed): {r: float(refs[r][i]) for r in REFERENCES}
            for i, seed in enumerate(d["seeds"])
        }
    return out


def _manifest(folder: Path) -> dict[str, Any]:
    p = folder / "manifest.json"
    return json.loads(p.read_text()) if p.is_file() else {}


def reference_sets(root: Path) -> list[ReferenceSet]:
    """Every distinct reference measurement under ``root`` (``docs/results/control``).

    Two folders carry the same set when every seed they both have holds the same three
    references to the last bit (copied trials: a mean of 10 chaotic returns never repeats
    otherwise); the set keeps the union of their seeds.
    """
    sets: list[ReferenceSet] = []
    folders = {p: _manifest(p) for p in root.iterdir() if any(p.glob("*/results.json"))}
    # oldest first, so each set's first folder is the one that measured it
    for folder in sorted(folders, key=lambda p: (folders[p].get("created_utc", "~"), p)):
        man = folders[folder]
        for (task, expert), by_seed in _read_references(folder).items():
            match = None
            for s in sets:
                common = set(s.returns) & set(by_seed)
                if s.task == task and s.expert == expert and common:
                    if all(s.returns[k] == by_seed[k] for k in common):
                        match = s
                        break
            if match is None:
                match = ReferenceSet(task, expert, {})
                sets.append(match)
            for k, v in by_seed.items():
                match.returns.setdefault(k, v)
            match.folders.append(folder.name)
            if man.get("created_utc"):
                match.created.append(man["created_utc"][:10])
            match.mujoco.add(man.get("versions", {}).get("mujoco", "not recorded"))
    return sorted(sets, key=lambda s: (s.task, s.expert, s.first))


def same_random(s: ReferenceSet, others: Sequence[ReferenceSet]) -> list[str]:
    """First folders of the other sets of ``s``'s task whose random reference equals ``s``'s
    to the last bit on every common seed (the same simulator, whatever the expert or the
    machine)."""
    out = []
    for o in others:
        if o.task != s.task or (o.expert, o.folders) == (s.expert, s.folders):
            continue
        common = set(o.returns) & set(s.returns)
        if common and all(o.returns[k]["random"] == s.returns[k]["random"] for k in common):
            out.append(o.folders[0])
    return out


def _summary_rows(folder: Path) -> list[dict[str, str]]:
    p = folder / "summary.csv"
    if not p.is_file():
        return []
    with p.open() as f:
        return list(csv.DictReader(f))


def renormalised_rows(root: Path, fresh: str) -> list[dict[str, Any]]:
    """Each folder's final normalised scores with its own references and with ``fresh``'s.

    ``fresh`` names a folder holding only expert trials (a new measurement). For every other
    folder of the same task and expert whose references differ, each method's mean final
    normalised score over the seeds ``fresh`` also has is recomputed with ``fresh``'s
    per-seed references; ``naive`` is the expert acting naively, normalised the same way.
    """
    sets = reference_sets(root)
    found = [s for s in sets if fresh in s.folders]
    if not found:
        raise FileNotFoundError(f"no expert trials in {root / fresh}: measure them first")
    new = found[0]
    rows = []
    for s in sets:
        if s is new or s.task != new.task or s.expert != new.expert:
            continue
        for name in s.folders:
            by_method: dict[str, dict[int, float]] = {}
            for r in _summary_rows(root / name):
                if r["noise"] or task_tag(TaskSpec(r["env"], float(r["delay"]))) != s.task:
                    continue
                by_method.setdefault(r["method"], {})[int(r["seed"])] = float(r["final"])
            if not by_method:  # a folder of references only (another measurement)
                continue
            naive = {k: s.mean(k, "naive") for k in s.returns}
            for method, finals in [*sorted(by_method.items()), ("expert naive", naive)]:
                seeds = sorted(set(finals) & set(new.returns) & set(s.returns))
                if not seeds or (method == "expert naive" and name != s.folders[0]):
                    continue
                own = [s.normalised(k, finals[k]) for k in seeds]
                if method == "expert naive":
                    again = [new.normalised(k, new.mean(k, "naive")) for k in seeds]
                else:
                    again = [new.normalised(k, finals[k]) for k in seeds]
                rows.append(
                    {
                        "folder": name,
                        "method": method,
                        "seeds": seeds,
                        "own": float(np.mean(own)),
                        "fresh": float(np.mean(again)),
                    }
                )
    return rows

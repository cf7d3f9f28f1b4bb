"""The paper's control comparison from committed sweep folders: DIDA against the delayed
baselines at equal environment steps, the delay sweep, and DIDA's imitation variants.

The published blocks ``control.comparison``, ``control.delays``, ``control.variants`` and
``control.comparison_summary`` (:mod:`fxdelay.reports.publish`) are these tables.

Everything here reads the small files the sweeps commit under ``docs/results/control/``
(``<folder>/<task>/curves.csv`` and ``results.json``) and writes tables (Markdown and
JSON) and figures beside them; nothing is trained. :data:`COMPARISON` names, per task and
method, the folder whose trials represent it, so one command rebuilds everything::

    python -m fxdelay.control.compare render [--root docs/results/control]

Conventions: scores are the mean undelayed return of the 10 held-out test episodes at a
given number of the method's **own** environment steps; normalised per seed with that
seed's own references, ``(score - random) / (undelayed expert - random)``; spreads are
standard deviations over seeds (ddof = 1); a difference ``DIDA - baseline`` is paired by
seed (same test episodes, same references) with a two-sided 95 % t interval over the
paired seeds. "no detectable difference" means the interval contains 0.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from fxdelay.common.figures import finish, save
from fxdelay.common.manifest import write_json_atomic
from fxdelay.common.markdown import md_table

#: Per task: method -> (sweep folder, method name in it). The curated set the comparison
#: uses (other folders hold variants or extensions, compared separately).
COMPARISON: dict[str, dict[str, tuple[str, str]]] = {
    "Pendulum-v1-d5": {
        "DIDA": ("pendulum-dida10", "dida"),
        # 3 fresh seeds each to the 100k target (issue 13's 50k runs in pendulum-dida/ kept
        # no checkpoint; they stay committed and feed the delay sweep's delay-5 point)
        "A-SAC": ("asac-Pendulum-v1-100000", "a-sac"),
        "M-SAC": ("msac-Pendulum-v1-100000", "m-sac"),
        "A-TRPO": ("trpo-Pendulum-v1-100000", "a-trpo"),
        "M-TRPO": ("trpo-Pendulum-v1-100000", "m-trpo"),
    },
    "HalfCheetah-v5-d5": {
        "DIDA": ("halfcheetah-dida", "dida"),
        # 3 seeds to 200k (the 50k folder, issue 13's, stays committed beside it)
        "A-SAC": ("asac-HalfCheetah-v5-200000", "a-sac"),
        "M-SAC": ("msac-HalfCheetah-v5-200000", "m-sac"),
        # the 200k runs repeat the 100k folder's curves exactly up to 100k (same seeds)
        "A-TRPO": ("trpo-HalfCheetah-v5-200000", "a-trpo"),
        "M-TRPO": ("trpo-HalfCheetah-v5-200000", "m-trpo"),
    },
    "Walker2d-v5-d5": {
        "DIDA": ("walker2d-dida", "dida"),
        # 3 seeds to 200k: seeds 0-1 fresh, seed 2 the 50k folder's seed 2 continued
        "A-SAC": ("asac-Walker2d-v5-200000", "a-sac"),
        # 3 seeds to 200k: seed 2 ran on through msac-Walker2d-v5-100000/'s checkpoint
        "M-SAC": ("msac-Walker2d-v5-200000", "m-sac"),
        "A-TRPO": ("trpo-Walker2d-v5-200000", "a-trpo"),
        "M-TRPO": ("trpo-Walker2d-v5-200000", "m-trpo"),
    },
    "Swimmer-v5-d5": {
        "DIDA": ("swimmer-dida", "dida"),
        # 3 seeds to 50k own steps, a test every 5k: what fitted in the stop it ran
        "A-SAC": ("asac-Swimmer-v5-50000", "a-sac"),
        "M-SAC": ("msac-Swimmer-v5-50000", "m-sac"),
        "A-TRPO": ("trpo-Swimmer-v5-200000", "a-trpo"),
        "M-TRPO": ("trpo-Swimmer-v5-200000", "m-trpo"),
    },
    "Reacher-v5-d5": {
        "DIDA": ("reacher-dida", "dida"),
        # 3 seeds to 50k own steps, a test every 5k: what fitted in the stop it ran
        "A-SAC": ("asac-Reacher-v5-50000", "a-sac"),
        # 3 seeds to 50k own steps, a test every 5k (seed 0 resumed once at 15k)
        "M-SAC": ("msac-Reacher-v5-50000", "m-sac"),
        "A-TRPO": ("trpo-Reacher-v5-200000", "a-trpo"),
        "M-TRPO": ("trpo-Reacher-v5-200000", "m-trpo"),
    },
}
#: Other runs of a baseline on *some* of its seeds: per task and method label, folders whose
#: seeds are merged into the :data:`COMPARISON` folder's (same configuration, own steps
#: counted the same way), for runs that arrive a seed at a time. A seed there that the
#: COMPARISON folder also has replaces it, which is allowed only for a run at least as long
#: (TRPO to 1M runs the 200k configuration on, a test every 50k instead of every 25k, and
#: repeats it exactly, so the 200k run's finer tests are kept: :meth:`Curves.merged_with`); a
#: seed the COMPARISON folder lacks is added, however far it got (a SAC seed that reached
#: only part of its budget in the stop it ran: SAC to 200k costs one to three hours of a
#: core per seed here). A folder not committed yet is skipped.
EXTRA_RUNS: dict[str, dict[str, tuple[str, ...]]] = {
    "Walker2d-v5-d5": {
        "A-TRPO": ("trpo-Walker2d-v5-1000000",),
        "M-TRPO": ("trpo-Walker2d-v5-1000000",),
    },
    "Reacher-v5-d5": {
        "A-TRPO": ("trpo-Reacher-v5-1000000",),
        "M-TRPO": ("trpo-Reacher-v5-1000000",),
    },
    "Swimmer-v5-d5": {
        "A-TRPO": ("trpo-Swimmer-v5-1000000",),
        "M-TRPO": ("trpo-Swimmer-v5-1000000",),
    },
    "HalfCheetah-v5-d5": {
        "A-TRPO": ("trpo-HalfCheetah-v5-1000000",),
        "M-TRPO": ("trpo-HalfCheetah-v5-1000000",),
    },
    "Pendulum-v1-d5": {
        "A-TRPO": ("trpo-Pendulum-v1-1000000",),
        "M-TRPO": ("trpo-Pendulum-v1-1000000",),
    },
}
#: DIDA rerun to 1M own steps beside TRPO's 1M runs (``run_ctrl.sh dida``), with today's
#: code: not bit-identical to the 500k main folders of 2026-12-12 (the code has changed
#: since), so it is a second DIDA curve under its own label, never more tests of the first.
#: The baselines are paired with it too: at a budget the main run did not reach (1M) it is
#: the only pairing, and below that it shows whether a verdict survives a rerun of DIDA.
#: Reacher has none: its expert is a SAC trained here, not kept on this machine.
RERUN_LABEL = "DIDA, rerun to 1M"
DIDA_RERUNS: dict[str, str] = {
    "HalfCheetah-v5-d5": "halfcheetah-dida-100it",
    "Walker2d-v5-d5": "walker2d-dida-100it",
    "Swimmer-v5-d5": "swimmer-dida-100it",
}
#: Per env id, the folder of DIDA's main run (what the published control blocks use).
MAIN_DIDA: dict[str, str] = {
    task.rsplit("-d", 1)[0]: methods["DIDA"][0] for task, methods in COMPARISON.items()
}
BUDGETS: tuple[int, ...] = (50_000, 100_000, 200_000)
#: Budgets past :data:`BUDGETS` that only some baselines were run to (TRPO to 1M): a row
#: only where a baseline reached it, so that DIDA's own 500k result alone is not shown as
#: a comparison.
LONG_BUDGETS: tuple[int, ...] = (500_000, 1_000_000)
#: DIDA's imitation variants: per task, today's DIDA folder, the budget both are read at,
#: and label -> variant folder.
VARIANT_STUDIES: dict[str, tuple[str, int, dict[str, str]]] = {
    "HalfCheetah-v5-d5": (
        "halfcheetah-dida",
        200_000,
        {
            "mse, rerun with this code (fused Adam)": "hc-mse-20it",
            "critic (a)": "hc-critic-20it",
            "gaussian (b)": "hc-gaussian-20it",
            "belief (c)": "hc-belief-20it",
            "rollout (e)": "hc-rollout-20it",
        },
    ),
    "Pendulum-v1-d5": ("pendulum-dida10", 100_000, {"belief (c)": "pendulum-belief-10it"}),
    # the "does not lose elsewhere" checks of issue 22 (20 iterations, beside the main run)
    "Swimmer-v5-d5": ("swimmer-dida", 200_000, {"belief (c)": "swimmer-belief-20it"}),
    # Reacher's expert (trained here) was retrained and is not bit-identical to the one of
    # reacher-dida/, so today's DIDA was rerun beside belief with the same new expert
    "Reacher-v5-d5": ("reacher-mse-20it", 200_000, {"belief (c)": "reacher-belief-20it"}),
    "Walker2d-v5-d5": ("walker2d-dida", 200_000, {"belief (c)": "walker2d-belief-20it"}),
}
#: Every variant again at the issue's own budget (500k own steps, 50 iterations, 3 seeds),
#: against today's DIDA's main run at the same steps; these rows follow the studies above.
#: ``hc-rollout-50it`` continued the three ``hc-rollout-20it`` trials from their iteration-20
#: checkpoints (a checkpoint leaves the iteration count out of its identity, so this is the
#: same run carried on); the others ran from scratch.
VARIANT_LONG_STUDIES: dict[str, tuple[str, int, dict[str, str]]] = {
    "HalfCheetah-v5-d5": (
        "halfcheetah-dida",
        500_000,
        {
            "critic (a)": "hc-critic-50it",
            "gaussian (b)": "hc-gaussian-50it",
            "belief (c)": "hc-belief-50it",
            "rollout (e)": "hc-rollout-50it",
        },
    ),
    "Walker2d-v5-d5": (
        "walker2d-dida",
        500_000,
        {
            "critic (a)": "walker2d-critic-50it",
            "gaussian (b)": "walker2d-gaussian-50it",
            "belief (c)": "walker2d-belief-50it",
            "rollout (e)": "walker2d-rollout-50it",
        },
    ),
}
#: Variant (d) of issue 22, the expert's speed: the same DIDA (belief) imitating each
#: expert, per task and budget of own steps, label -> folder. Each run is normalised
#: against its *own* expert; the absolute returns are compared too, since a faster expert
#: can give a better delayed policy and a lower normalised score. HalfCheetah's other
#: experts at 500k carried their three 200k trials on from the iteration-20 checkpoints;
#: Walker2d's slower SAC (``run_ctrl.sh expert``) ran from scratch.
EXPERT_SPEED: dict[tuple[str, int], dict[str, str]] = {
    ("HalfCheetah-v5-d5", 200_000): {
        "SAC (the default expert)": "hc-belief-20it",
        "TQC (faster)": "hc-belief-tqc-20it",
        "SAC trained here, 60k steps (slower)": "hc-belief-trained0-20it",
    },
    ("HalfCheetah-v5-d5", 500_000): {
        "SAC (the default expert)": "hc-belief-50it",
        "TQC (faster)": "hc-belief-tqc-50it",
        "SAC trained here, 60k steps (slower)": "hc-belief-trained0-50it",
    },
    ("Walker2d-v5-d5", 500_000): {
        "SAC (the default expert)": "walker2d-belief-50it",
        "SAC trained here, 60k steps (slower)": "walker2d-belief-trained0-50it",
    },
}


#: label -> folder of every variant run and expert-speed run (they are never a task's main
#: DIDA run, and the expert-speed runs are normalised against another expert), and of
#: today's DIDA rerun beside them where a study's base is not the main run
VARIANTS: dict[str, str] = (
    {
        f"{label}, {task.split('-')[0]}": folder
        for task, (_, _, vs) in VARIANT_STUDIES.items()
        for label, folder in vs.items()
    }
    | {
        f"{label} at {budget // 1000}k, {task.split('-')[0]}": folder
        for task, (_, budget, vs) in VARIANT_LONG_STUDIES.items()
        for label, folder in vs.items()
    }
    | {
        f"belief (c) imitating {label} at {budget // 1000}k, {task.split('-')[0]}": folder
        for (task, budget), experts in EXPERT_SPEED.items()
        for label, folder in experts.items()
        if folder
        not in (VARIANT_STUDIES[task][2]["belief (c)"], VARIANT_LONG_STUDIES[task][2]["belief (c)"])
    }
    | {
        f"mse rerun beside the variants (retrained expert), {task.split('-')[0]}": base
        for task, (base, _, _) in VARIANT_STUDIES.items()
        if base != MAIN_DIDA[task.rsplit("-d", 1)[0]]
    }
)


#: The Pendulum delay sweep: each method's return at its own fixed budget of own steps,
#: with fixed hyper-parameters at every delay (the paper's figure). DIDA and the TRPO
#: baselines are read at 100k; A-SAC, which converges by about 20k steps on Pendulum, at
#: 20k (its sweep ran to 20k). Delay 5 comes from the main Pendulum folders.
DELAY_BUDGET = 100_000
DELAY_BUDGETS: dict[str, int] = {
    "DIDA": DELAY_BUDGET,
    "A-TRPO": DELAY_BUDGET,
    "M-TRPO": DELAY_BUDGET,
    "A-SAC": 20_000,
    "M-SAC": 20_000,  # A-SAC's budget: the same fixed hyper-parameters and steps
}
DELAY_SWEEP_DELAYS: tuple[int, ...] = (0, 2, 5, 10, 15)


def delay_sources(delay: int) -> dict[str, tuple[str, str]]:
    """Method label -> (folder, method) of the delay-``delay`` trials."""
    if delay == 5:
        return {
            "DIDA": ("pendulum-dida10", "dida"),
            "A-TRPO": ("trpo-Pendulum-v1-100000", "a-trpo"),
            "M-TRPO": ("trpo-Pendulum-v1-100000", "m-trpo"),
            "A-SAC": ("pendulum-dida", "a-sac"),
            "M-SAC": ("pendulum-dida", "m-sac"),
        }
    return {m: ("pendulum-delays", m.lower()) for m in ("DIDA", "A-TRPO", "M-TRPO")} | {
        "A-SAC": ("pendulum-delays-asac", "a-sac"),
        "M-SAC": ("pendulum-delays-msac", "m-sac"),
    }


@dataclass(frozen=True)
class Curves:
    """One method on one task: per seed, its scores by own step, and the references."""

    folder: str
    method: str
    scores: Mapping[int, Mapping[int, float]]  # seed -> own steps -> score
    references: Mapping[int, Mapping[str, float]]  # seed -> undelayed/naive/random
    x_offset: int
    #: seed -> the folder(s) a seed was read from, where that is not just :attr:`folder`
    seed_folders: Mapping[int, tuple[str, ...]] = field(default_factory=dict)

    def folders(self, seeds: Sequence[int]) -> str:
        """The folder(s) the given seeds were read from, as the tables name them."""
        names = dict.fromkeys(
            n for s in sorted(seeds) for n in self.seed_folders.get(s, (self.folder,))
        )
        return " + ".join(f"{n}/" for n in names)

    def merged_with(self, other: Curves) -> Curves:
        """These curves with every seed of ``other`` (another run of the same method and
        configuration) taken from it: a seed these curves lack is added, one they have is
        replaced, and a replacement that stops sooner is refused (it would drop tests).
        The references are per seed, so they move with their seed.

        Where ``other`` repeats a seed's scores exactly at every test both made (a longer
        rerun of a deterministic configuration, such as TRPO's 1M runs with a test every
        50k beside the 200k runs with one every 25k), the seed keeps the tests only the
        shorter run made as well: replacing it would coarsen the curve and the first
        crossings for nothing. A seed whose scores differ at any shared test, or that shares
        no test, is replaced whole, so one curve never mixes two runs that disagree."""
        if other.method != self.method or other.x_offset != self.x_offset:
            raise ValueError(f"{other.folder} is not another run of {self.folder}")
        mine, theirs = self.reached(), other.reached()
        short = [s for s in theirs if s in mine and theirs[s] < mine[s]]
        if short:
            raise ValueError(
                f"{other.folder} stops sooner than {self.folder} on seed(s) "
                f"{', '.join(map(str, short))}: it would replace longer curves"
            )
        scores = dict(self.scores)
        seed_folders = dict(self.seed_folders)
        for s, theirs_s in other.scores.items():
            mine_s = self.scores.get(s, {})
            shared = [k for k in theirs_s if k in mine_s]
            repeats = bool(shared) and all(mine_s[k] == theirs_s[k] for k in shared)
            scores[s] = {**(mine_s if repeats else {}), **theirs_s}
            before = self.seed_folders.get(s, (self.folder,)) if repeats else ()
            seed_folders[s] = (other.folder, *before)
        return Curves(
            self.folder,
            self.method,
            scores,
            dict(self.references) | dict(other.references),
            self.x_offset,
            seed_folders,
        )

    @property
    def seeds(self) -> list[int]:
        return sorted(self.scores)

    def normalised(self, seed: int, score: float) -> float:
        r = self.references[seed]
        return (score - r["random"]) / (r["undelayed"] - r["random"])

    def returns_at(self, steps: int) -> dict[int, float]:
        """Raw score per seed at exactly ``steps`` own steps (seeds that reached it)."""
        return {s: c[steps] for s, c in sorted(self.scores.items()) if steps in c}

    def at(self, steps: int) -> dict[int, float]:
        """Normalised score per seed at exactly ``steps`` own steps (seeds that reached it)."""
        return {s: self.normalised(s, v) for s, v in self.returns_at(steps).items()}

    def reached(self) -> dict[int, int]:
        """The own steps of each seed's last test (how far that seed was run)."""
        return {s: max(c) for s, c in sorted(self.scores.items())}

    def normalised_curve(self, seed: int) -> dict[int, float]:
        """One seed's learning curve on the normalised scale, own steps -> score."""
        return {k: self.normalised(seed, v) for k, v in self.scores[seed].items()}


def read_curves(root: Path, folder: str, task: str, method: str) -> Curves | None:
    """The curves of ``method`` in ``root/folder/task`` (None when that folder is absent)."""
    base = root / folder / task
    if not (base / "curves.csv").is_file():
        return None
    res = json.loads((base / "results.json").read_text())
    refs = {
        int(s): {k: float(res["references"][k][i]) for k in ("undelayed", "naive", "random")}
        for i, s in enumerate(res["seeds"])
    }
    scores: dict[int, dict[int, float]] = {}
    offset = 0
    with open(base / "curves.csv", newline="") as fh:
        for row in csv.DictReader(fh):
            if row["method"] != method:
                continue
            seed = int(row["seed"])
            scores.setdefault(seed, {})[int(row["own_steps"])] = float(row["score"])
            offset = int(row["x_steps"]) - int(row["own_steps"])
    if not scores:
        return None
    return Curves(folder, method, scores, {s: refs[s] for s in scores}, offset)


def mean_std(values: Sequence[float]) -> tuple[float, float]:
    """Mean and standard deviation over seeds (ddof = 1; nan for a single seed)."""
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std(ddof=1)) if a.size > 1 else float("nan")


def paired_difference(a: Mapping[int, float], b: Mapping[int, float]) -> dict[str, Any]:
    """``a - b`` over the seeds both have: mean, ddof-1 std, a 95 % t interval, n."""
    seeds = sorted(set(a) & set(b))
    d = np.array([a[s] - b[s] for s in seeds], dtype=float)
    out: dict[str, Any] = {"seeds": seeds, "n": len(seeds)}
    if len(d) == 0:
        return out
    out["mean"] = float(d.mean())
    if len(d) > 1:
        sd = float(d.std(ddof=1))
        half = float(stats.t.ppf(0.975, len(d) - 1)) * sd / math.sqrt(len(d))
        out.update(std=sd, low=out["mean"] - half, high=out["mean"] + half)
    return out


def _fmt_ms(values: Sequence[float]) -> str:
    m, s = mean_std(values)
    return f"{m:.2f}" if math.isnan(s) else f"{m:.2f} ± {s:.2f}"


def _score_cells(task: str, steps: int, label: str, normalised: Mapping[int, float]) -> list[Any]:
    """The cells that open a score row: task, budget, method, seeds, mean ± std."""
    return [task, f"{steps:,}", label, len(normalised), _fmt_ms(list(normalised.values()))]


def _seeds(n: int) -> str:
    return f"{n} seed" + ("" if n == 1 else "s")


def _fmt_diff(d: Mapping[str, Any], spec: str = "+.2f") -> str:
    """A paired difference with its interval and verdict; ``spec`` formats the numbers
    (``"+,.0f"`` for returns, the default for normalised scores)."""
    if "mean" not in d:
        return "no common seeds"
    if "low" not in d:
        return f"{d['mean']:{spec}} (1 seed, no interval)"
    verdict = "no detectable difference" if d["low"] <= 0 <= d["high"] else "beyond noise"
    n = f", {d['n']} paired seeds" if "n" in d else ""
    return f"{d['mean']:{spec}} [{d['low']:{spec}}, {d['high']:{spec}}] ({verdict}{n})"


def load_comparison(root: Path) -> dict[str, dict[str, Curves]]:
    out: dict[str, dict[str, Curves]] = {}
    for task, methods in COMPARISON.items():
        got = {}
        for label, (folder, method) in methods.items():
            c = read_curves(root, folder, task, method)
            for more in EXTRA_RUNS.get(task, {}).get(label, ()):
                extra = read_curves(root, more, task, method)
                if extra is not None:
                    c = extra if c is None else c.merged_with(extra)
            if c is not None:
                got[label] = c
            rerun = DIDA_RERUNS.get(task) if label == "DIDA" else None
            if rerun and (r := read_curves(root, rerun, task, "dida")) is not None:
                got[RERUN_LABEL] = r  # beside DIDA's main run, in the tables and figures
        if got:
            out[task] = got
    return out


def equal_budget_rows(data: Mapping[str, Mapping[str, Curves]]) -> list[dict[str, Any]]:
    """One row per task, method and budget that the method reached, with DIDA - method."""
    rows = []
    for task, methods in data.items():
        dida = methods.get("DIDA")
        for budget in BUDGETS + LONG_BUDGETS:
            at = {label: c.at(budget) for label, c in methods.items()}  # seeds that got there
            if budget in LONG_BUDGETS and not any(
                v for k, v in at.items() if k not in ("DIDA", RERUN_LABEL)
            ):
                continue
            for label, c in methods.items():
                vals = at[label]
                if not vals:
                    continue
                row: dict[str, Any] = {
                    "task": task,
                    "method": label,
                    "own_steps": budget,
                    "seeds": sorted(vals),
                    "normalised": vals,
                    "folder": c.folders(list(vals)),
                }
                if dida is not None and label != "DIDA":
                    if at["DIDA"]:
                        row["dida_minus"] = paired_difference(at["DIDA"], vals)
                    rerun = at.get(RERUN_LABEL) if label != RERUN_LABEL else None
                    if rerun:
                        row["rerun_minus"] = paired_difference(rerun, vals)
                    if not at["DIDA"] and not rerun:  # nothing to pair, and the row says so
                        row["note"] = "DIDA not run to this budget"
                rows.append(row)
    return rows


def equal_budget_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    head = [
        "task",
        "own env steps (budget of this row)",
        "method",
        "seeds",
        "normalised score (mean ± std, ddof 1)",
        f"DIDA − method, paired by seed (95 % t interval); rerun: {RERUN_LABEL} − method",
        "folder",
    ]

    def diffs(r: Mapping[str, Any]) -> str:
        got = [_fmt_diff(r["dida_minus"])] if "dida_minus" in r else []
        got += [f"rerun: {_fmt_diff(r['rerun_minus'])}"] if "rerun_minus" in r else []
        return "; ".join(got) or r.get("note", "")

    cells = [
        [
            *_score_cells(r["task"], r["own_steps"], r["method"], r["normalised"]),
            diffs(r),
            f"`{r['folder']}`",
        ]
        for r in rows
    ]
    return md_table(head, cells) + "\n"


#: Fractions of the undelayed expert (normalised scores) whose first crossing
#: :func:`reach_rows` reports: the sample-efficiency question asked per method, not per budget.
REACH_THRESHOLDS: tuple[float, ...] = (0.5, 0.9)


def first_reach(curve: Mapping[int, float], threshold: float) -> int | None:
    """The first own-step count at which a (normalised) learning curve is at or above
    ``threshold``; None when it never is. A crossing of the noisy 10-episode test score, not
    a settled level: later points may dip below it again."""
    return next((k for k in sorted(curve) if curve[k] >= threshold), None)


def reach_rows(data: Mapping[str, Mapping[str, Curves]]) -> list[dict[str, Any]]:
    """Per task and method: for each of :data:`REACH_THRESHOLDS`, the own steps at which each
    seed first reached it (None = not within its run), with each seed's last tested step,
    so that a method that never got there states how far it was run."""
    rows = []
    for task, methods in data.items():
        for label, c in methods.items():
            norm = {s: c.normalised_curve(s) for s in c.seeds}
            last = c.reached()
            # the resolution of a crossing: the usual gap between two tests (the most common,
            # since a run's last test may sit off its grid), and the finest gap that recurs
            # in a seed's curve (a 200k run's every 25k merged with its 1M rerun's every 50k)
            per_seed = [Counter(np.diff(sorted(norm[s])).tolist()) for s in c.seeds]
            gaps = sum(per_seed, Counter())
            usual = max(gaps, key=lambda g: (gaps[g], g), default=max(last.values()))
            finest = min((g for n in per_seed for g, k in n.items() if k >= 2), default=usual)
            rows.append(
                {
                    "task": task,
                    "method": label,
                    "seeds": c.seeds,
                    "last_steps": last,
                    "test_every": int(usual),
                    "test_every_finest": int(min(finest, usual)),
                    "expert_steps": c.x_offset,
                    "reach": {
                        str(t): {s: first_reach(norm[s], t) for s in c.seeds}
                        for t in REACH_THRESHOLDS
                    },
                    "folder": c.folders(c.seeds),
                }
            )
    return rows


def reach_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """One line per task and method: per threshold, each seed's first crossing in own steps
    (``>N`` = not reached by its last test at N) and how many seeds got there."""
    head = [
        "task",
        "method",
        "seeds",
        "tested every (own steps)",
        *(f"first own steps at ≥ {t:g} (per seed)" for t in REACH_THRESHOLDS),
        "expert's training steps (the paper's convention adds them)",
        "folder",
    ]
    lines = []
    for r in rows:
        cells = []
        for t in REACH_THRESHOLDS:
            per = r["reach"][str(t)]
            vals = [
                f"{per[s]:,}" if per[s] is not None else f">{r['last_steps'][s]:,}"
                for s in r["seeds"]
            ]
            got = sum(v is not None for v in per.values())
            cells.append(f"{', '.join(vals)} ({got} of {len(per)})")
        expert = f"{r['expert_steps']:,}" if r["expert_steps"] else "none"
        finest, usual = r["test_every_finest"], r["test_every"]
        every = f"{usual:,}" if finest == usual else f"{finest:,} to {usual:,}"
        lines.append(
            [r["task"], r["method"], len(r["seeds"]), every, *cells, expert] + [f"`{r['folder']}`"]
        )
    return md_table(head, lines) + "\n"


#: Issue 21's budgets, own environment steps per seed: every SAC baseline to 200k on the
#: MuJoCo tasks (the issue's minimum on HalfCheetah and Walker2d, "as far as time allows" on
#: Swimmer and Reacher) and 100k on Pendulum; TRPO to 1M on MuJoCo ("wherever it fits").
TARGET_STEPS: dict[str, dict[str, int]] = {
    task: (
        {"A-SAC": 100_000, "M-SAC": 100_000, "A-TRPO": 100_000, "M-TRPO": 100_000}
        if task.startswith("Pendulum")
        else {"A-SAC": 200_000, "M-SAC": 200_000, "A-TRPO": 1_000_000, "M-TRPO": 1_000_000}
    )
    for task in COMPARISON
}
TARGET_SEEDS = 3


def coverage_rows(
    data: Mapping[str, Mapping[str, Curves]], steps_per_cpu_s: Mapping[str, float]
) -> list[dict[str, Any]]:
    """Per task and baseline of :data:`TARGET_STEPS`: how far each committed seed got, what
    is still missing against the target (seeds x own steps) and what the missing steps cost
    at the benchmarked training rate (``steps_per_cpu_s`` per algorithm, "sac"/"trpo").
    A baseline with no committed run is a row too, so a gap is never silent."""
    rows = []
    for task, targets in TARGET_STEPS.items():
        for label, target in targets.items():
            c = data.get(task, {}).get(label)
            reached = c.reached() if c is not None else {}
            seeds = list(range(TARGET_SEEDS))
            missing = sum(max(0, target - reached.get(s, 0)) for s in seeds)
            rate = steps_per_cpu_s["sac" if label.endswith("SAC") else "trpo"]
            rows.append(
                {
                    "task": task,
                    "method": label,
                    "reached": reached,
                    "target": target,
                    "seeds_at_target": sum(v >= target for v in reached.values()),
                    "missing_steps": missing,
                    "missing_cpu_hours": missing / rate / 3600,
                    "folder": c.folders(c.seeds) if c is not None else "",
                }
            )
    return rows


def coverage_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    """The coverage table: one line per task and baseline."""
    head = [
        "task",
        "baseline",
        "own steps reached, per seed",
        "target (own steps per seed)",
        f"seeds at target (of {TARGET_SEEDS})",
        "own steps missing",
        "CPU-hours to close (training only)",
        "folder",
    ]
    lines = [
        [
            r["task"],
            r["method"],
            ", ".join(f"seed {s}: {v:,}" for s, v in r["reached"].items()) or "not run",
            f"{r['target']:,}",
            r["seeds_at_target"],
            f"{r['missing_steps']:,}",
            f"{r['missing_cpu_hours']:.1f}",
            f"`{r['folder']}`" if r["folder"] else "",
        ]
        for r in rows
    ]
    return md_table(head, lines) + "\n"


def _segments(c: Curves) -> list[tuple[list[int], list[int]]]:
    """The stretches of a method's curve that one set of seeds covers, for the figure: all
    its seeds up to where the shortest stops, then the seeds that ran on (TRPO's 10 seeds
    to 200k, 3 of them to 1M), each stretch starting at the last test of the one before so
    that the line is continuous. A mean over a changing set of seeds would jump where a
    seed stops; a stretch per set shows where the seed count drops instead."""
    reach = c.reached()
    seeds, start, out = list(c.seeds), -1, []
    while seeds:
        stop = min(reach[s] for s in seeds)
        common = set.intersection(*(set(c.scores[s]) for s in seeds))
        steps = sorted(k for k in common if start <= k <= stop)
        if steps:
            out.append((seeds, steps))
            start = steps[-1]
        seeds = [s for s in seeds if reach[s] > stop]
    return out


def plot_comparison(task: str, methods: Mapping[str, Curves], path: Path) -> Path:
    """Two panels: x = own environment steps, and x = own + the expert's training steps
    (the paper's convention for DIDA; the baselines have no expert, so they do not move).
    Mean ± std (ddof 1) over seeds of the normalised score."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.3), sharey=True)
    for ax, shifted in zip(axes, (False, True), strict=True):
        for label, c in methods.items():
            colour = None
            for n, (seeds, steps) in enumerate(_segments(c)):
                curves = [c.normalised_curve(s) for s in seeds]
                ys = np.array([[curve[t] for t in steps] for curve in curves])
                x = np.asarray(steps, dtype=float) + (c.x_offset if shifted else 0)
                mean = ys.mean(0)
                std = ys.std(0, ddof=1) if len(ys) > 1 else np.zeros_like(mean)
                name = f"({len(ys)} seeds, to {steps[-1]:,})"
                (line,) = ax.plot(
                    x,
                    mean,
                    color=colour,
                    linestyle="--" if n else "-",
                    label=f"{label} {name}" if not n else f"{label}, the seeds run on {name}",
                )
                colour = line.get_color()
                ax.fill_between(x, mean - std, mean + std, color=colour, alpha=0.2)
        ax.axhline(1.0, color="black", linestyle="--", linewidth=1, label="expert, undelayed")
        naive = [
            next(iter(methods.values())).normalised(s, r["naive"])
            for s, r in next(iter(methods.values())).references.items()
        ]
        ax.axhline(float(np.mean(naive)), color="tab:red", linestyle=":", label="expert, naive")
        ax.set_xscale("log" if shifted else "linear")
        if not shifted:  # own steps in thousands ("200k"), not matplotlib's "1e6" offset
            ax.xaxis.set_major_formatter(
                matplotlib.ticker.FuncFormatter(lambda x, _: f"{x / 1000:,.0f}k")
            )
        ax.set_xlabel(
            "own + expert's training steps (paper's convention)" if shifted else "own env steps"
        )
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("normalised score (mean ± std over seeds)")
    axes[1].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"{task}: DIDA and the delayed baselines, held-out test episodes")
    save(fig, path, dpi=110)
    plt.close(fig)
    return path


def variant_rows(root: Path) -> list[dict[str, Any]]:
    """Per :data:`VARIANT_STUDIES` task: today's DIDA and each imitation variant that ran,
    at the study's budget, paired by seed."""
    rows: list[dict[str, Any]] = []
    for studies in (VARIANT_STUDIES, VARIANT_LONG_STUDIES):
        for task, (base_folder, budget, variants) in studies.items():
            rows += _variant_rows(root, task, base_folder, budget, variants)
    return rows


def _variant_rows(
    root: Path, task: str, base_folder: str, budget: int, variants: Mapping[str, str]
) -> list[dict[str, Any]]:
    base = read_curves(root, base_folder, task, "dida")
    rows: list[dict[str, Any]] = []
    if base is None or not base.at(budget):
        return rows
    ref = base.at(budget)
    common = {"task": task, "budget": budget}
    found: list[dict[str, Any]] = []
    for label, folder in variants.items():
        c = read_curves(root, folder, task, "dida")
        if c is None or not c.at(budget):
            continue
        vals = c.at(budget)
        found.append(
            {
                **common,
                "variant": label,
                "folder": folder,
                "normalised": vals,
                "minus_today": paired_difference(vals, ref),
                "final30": _final30(root / folder, c),
            }
        )
    if not found:
        return rows
    # the study's best variant (highest mean), read from the data rather than named: every
    # other variant is also paired with it, which says whether the ranking is beyond noise
    best = max(found, key=lambda r: float(np.mean(list(r["normalised"].values()))))
    for r in found:
        if len(found) > 1 and r is not best:
            r["best"] = best["variant"]
            r["minus_best"] = paired_difference(r["normalised"], best["normalised"])
    today = {**common, "variant": "mse (today's DIDA)", "folder": base.folder, "normalised": ref}
    return [today, *found]


def _final30(folder: Path, c: Curves) -> dict[int, float] | None:
    """Normalised final score per seed on 30 test episodes (``diagnose final``), if run."""
    f = folder / "final30.json"
    if not f.is_file():
        return None
    out = {}
    for v in json.loads(f.read_text()).values():
        out[int(v["seed"])] = c.normalised(int(v["seed"]), float(v["mean"]))
    return out


def variants_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    head = [
        "task, delay 5",
        "own env steps (budget of this row)",
        "imitation step",
        "seeds",
        "normalised (10 test episodes, mean ± std)",
        "variant − today's DIDA, paired (95 % t)",
        "variant − the study's best variant (highest mean), paired (95 % t)",
        "final policy on 30 test episodes, normalised",
        "folder",
    ]
    cells = []
    for r in rows:
        f30 = r.get("final30")
        cells.append(
            [
                *_score_cells(r["task"], r["budget"], r["variant"], r["normalised"]),
                _fmt_diff(r["minus_today"]) if "minus_today" in r else "",
                f"vs {r['best']}: {_fmt_diff(r['minus_best'])}" if "minus_best" in r else "",
                _fmt_ms(list(f30.values())) if f30 else "not run",
                f"`{r['folder']}/`",
            ]
        )
    return md_table(head, cells) + "\n"


def variants_summary(rows: Sequence[Mapping[str, Any]]) -> str:
    """One sentence per task of the variants table: each variant against today's DIDA at
    the study's budget, with its paired interval (for the README)."""
    parts = []
    for task, budget in dict.fromkeys((r["task"], r["budget"]) for r in rows):
        here = [r for r in rows if (r["task"], r["budget"]) == (task, budget)]
        bits = [
            f"{r['variant']} {_fmt_ms(list(r['normalised'].values()))} "
            f"({_seeds(len(r['normalised']))}), variant − today's DIDA "
            f"{_fmt_diff(r['minus_today'])}"
            for r in here
            if "minus_today" in r
        ]
        today = next(r for r in here if "minus_today" not in r)
        best = [r["best"] for r in here if "best" in r]
        parts.append(
            f"**{task.replace('-d5', '')}** at {today['budget'] // 1000}k own steps (today's "
            f"DIDA {_fmt_ms(list(today['normalised'].values()))}, "
            f"{_seeds(len(today['normalised']))}): "
            + "; ".join(bits)
            + (f"; highest mean of the variants: {best[0]}" if best else "")
            + "."
        )
    return " ".join(parts)


def expert_speed_rows(root: Path) -> list[dict[str, Any]]:
    """Per task, budget and expert of :data:`EXPERT_SPEED` that ran: its undelayed return,
    DIDA's return and normalised score per seed at the budget, and (after the budget's
    first) the paired difference from the first expert's run in return and in normalised
    score."""
    rows: list[dict[str, Any]] = []
    for (task, budget), experts in EXPERT_SPEED.items():
        first: dict[str, Any] | None = None
        for label, folder in experts.items():
            c = read_curves(root, folder, task, "dida")
            if c is None or not c.at(budget):
                continue
            ret = c.returns_at(budget)
            row: dict[str, Any] = {
                "expert": label,
                "task": task,
                "budget": budget,
                "folder": folder,
                "returns": ret,
                "normalised": c.at(budget),
                "undelayed": {s: c.references[s]["undelayed"] for s in ret},
                "final30": _final30(root / folder, c),
            }
            if first is None:
                first = row
            else:
                row["first"] = first["expert"]
                row["minus_first_return"] = paired_difference(ret, first["returns"])
                row["minus_first_normalised"] = paired_difference(
                    row["normalised"], first["normalised"]
                )
            rows.append(row)
    return rows


def expert_speed_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    firsts = list(dict.fromkeys(r["first"] for r in rows if "first" in r))
    first = firsts[0] if len(firsts) == 1 else "the budget's first expert"
    head = [
        "expert imitated (DIDA with belief)",
        "task, delay 5",
        "own env steps (budget of this row)",
        "seeds",
        "expert's undelayed return",
        "DIDA's return (mean ± std)",
        "normalised against its own expert",
        f"− {first}: return, paired (95 % t)",
        f"− {first}: normalised, paired (95 % t)",
        "final policy on 30 test episodes, normalised",
        "folder",
    ]
    cells = []
    for r in rows:
        m, sd = mean_std(list(r["returns"].values()))
        um, _ = mean_std(list(r["undelayed"].values()))
        f30 = r.get("final30")
        cells.append(
            [
                r["expert"],
                r["task"],
                f"{r['budget']:,}",
                len(r["returns"]),
                f"{um:,.0f}",
                f"{m:,.0f}" + ("" if math.isnan(sd) else f" ± {sd:,.0f}"),
                _fmt_ms(list(r["normalised"].values())),
                _fmt_diff(r["minus_first_return"], "+,.0f") if "minus_first_return" in r else "",
                _fmt_diff(r["minus_first_normalised"]) if "minus_first_normalised" in r else "",
                _fmt_ms(list(f30.values())) if f30 else "not run",
                f"`{r['folder']}/`",
            ]
        )
    return md_table(head, cells) + "\n"


def delay_rows(root: Path) -> list[dict[str, Any]]:
    """Per delay and method: the return at the method's :data:`DELAY_BUDGETS` own steps,
    per seed, and the references (undelayed, naive) of the same seeds."""
    rows: list[dict[str, Any]] = []
    for d in DELAY_SWEEP_DELAYS:
        task = f"Pendulum-v1-d{d}"
        for label, (folder, method) in delay_sources(d).items():
            c = read_curves(root, folder, task, method)
            if c is None:
                continue
            budget = DELAY_BUDGETS[label]
            raw = c.returns_at(budget)
            if not raw:
                continue
            rows.append(
                {
                    "delay": d,
                    "method": label,
                    "folder": folder,
                    "steps": budget,
                    "returns": raw,
                    "normalised": c.at(budget),
                    "naive": {s: c.references[s]["naive"] for s in raw},
                    "undelayed": {s: c.references[s]["undelayed"] for s in raw},
                }
            )
            dida = next((r for r in rows if r["delay"] == d and r["method"] == "DIDA"), None)
            if label != "DIDA" and dida is not None:
                rows[-1]["dida_minus"] = paired_difference(
                    dida["normalised"], rows[-1]["normalised"]
                )
    return rows


def delay_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    head = [
        "delay",
        "method",
        "own env steps",
        "seeds",
        "return (mean ± std)",
        "normalised",
        "DIDA − method, normalised, paired by seed, each at its row's budget (95 % t)",
        "expert, naive",
        "expert, undelayed",
        "folder",
    ]
    cells = []
    for r in rows:
        ret = list(r["returns"].values())
        m, sd = mean_std(ret)
        cells.append(
            [
                r["delay"],
                r["method"],
                f"{r['steps']:,}",
                len(ret),
                f"{m:.1f} ± {sd:.1f}",
                _fmt_ms(list(r["normalised"].values())),
                _fmt_diff(r["dida_minus"]) if "dida_minus" in r else "",
                f"{np.mean(list(r['naive'].values())):.1f}",
                f"{np.mean(list(r['undelayed'].values())):.1f}",
                f"`{r['folder']}/`",
            ]
        )
    return md_table(head, cells) + "\n"


def plot_delays(rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Return at the fixed budget against the delay, mean ± std (ddof 1) over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.3))
    for label in dict.fromkeys(r["method"] for r in rows):
        rs = [r for r in rows if r["method"] == label]
        x = [r["delay"] for r in rs]
        ms = [mean_std(list(r["returns"].values())) for r in rs]
        ax.errorbar(
            x,
            [m for m, _ in ms],
            yerr=[0 if math.isnan(s) else s for _, s in ms],
            marker="o",
            capsize=3,
            label=f"{label} ({DELAY_BUDGETS[label]:,} own steps)",
        )
    ref: dict[int, Mapping[str, Any]] = {}
    for r in rows:
        ref.setdefault(r["delay"], r)
    xs = sorted(ref)
    ax.plot(xs, [np.mean(list(ref[d]["naive"].values())) for d in xs], "r:", label="expert, naive")
    ax.plot(
        xs,
        [np.mean(list(ref[d]["undelayed"].values())) for d in xs],
        "k--",
        label="expert, undelayed",
    )
    finish(
        fig,
        ax,
        "delay (steps)",
        "mean episode return (held-out test episodes)",
        "Pendulum-v1: return vs delay, fixed hyper-parameters",
        path,
        dpi=110,
    )
    plt.close(fig)
    return path


def summary_paragraph(payload: Mapping[str, Any]) -> str:
    """One paragraph (Markdown) of the equal-budget verdicts, from :func:`render`'s payload:
    per task and baseline, DIDA − baseline at the largest budget both reached with an
    interval (at least 2 paired seeds), and also at the largest budget both reached at all
    when that is larger (a longer run on fewer seeds is stated, never left out)."""
    by_key = {(r["task"], r["method"], r["own_steps"]): r for r in payload["equal_budget"]}
    parts = []
    for task in dict.fromkeys(r["task"] for r in payload["equal_budget"]):
        bits = []
        for label in dict.fromkeys(
            r["method"] for r in payload["equal_budget"] if r["task"] == task
        ):
            if label in ("DIDA", RERUN_LABEL):  # the summary pairs with DIDA's main run
                continue
            budgets = [
                b
                for b in BUDGETS + LONG_BUDGETS
                if (task, label, b) in by_key and (task, "DIDA", b) in by_key
            ]
            if not budgets:
                continue
            with_interval = [b for b in budgets if "low" in by_key[(task, label, b)]["dida_minus"]]
            shown = list(dict.fromkeys([*with_interval[-1:], budgets[-1]]))
            for b in shown:
                r, dr = by_key[(task, label, b)], by_key[(task, "DIDA", b)]
                bits.append(
                    f"{label} {_fmt_ms(list(r['normalised'].values()))} "
                    f"({_seeds(len(r['seeds']))}) against DIDA "
                    f"{_fmt_ms(list(dr['normalised'].values()))} ({_seeds(len(dr['seeds']))}) "
                    f"at {b // 1000}k own steps, DIDA − {label} {_fmt_diff(r['dida_minus'])}"
                )
        if bits:
            parts.append(f"**{task.replace('-d5', '')}** (delay 5): " + "; ".join(bits) + ".")
    head = (
        "Normalised scores (0 = random actions, 1 = the undelayed expert; mean ± std over "
        "seeds, ddof 1), each method at its own environment steps; differences paired by "
        "seed with a 95 % t interval. "
    )
    return head + " ".join(parts)


def render(root: Path) -> dict[str, Any]:
    """Write ``comparison.md``, ``comparison.json`` and one figure per task under ``root``."""
    data = load_comparison(root)
    rows = equal_budget_rows(data)
    figs = {
        t: str(plot_comparison(t, m, root / f"comparison-{t}.png").name) for t, m in data.items()
    }
    vrows = variant_rows(root)
    drows = delay_rows(root)
    reach = reach_rows(data)
    md = ["## Equal-budget comparison (issue 21)", "", equal_budget_markdown(rows)]
    md += ["## Own steps to reach a fraction of the expert", "", reach_markdown(reach)]
    if drows:
        figs["delays"] = plot_delays(drows, root / "comparison-Pendulum-delays.png").name
        md += ["## Pendulum: return vs delay", "", delay_markdown(drows)]
    if vrows:
        md += ["## DIDA's imitation variants (issue 22)", "", variants_markdown(vrows)]
    erows = expert_speed_rows(root)
    if erows:
        md += ["## The expert's speed (issue 22, variant d)", "", expert_speed_markdown(erows)]
    (root / "comparison.md").write_text("\n".join(md))
    payload = {
        "equal_budget": rows,
        "reach": reach,
        "delays": drows,
        "variants": vrows,
        "expert_speed": erows,
        "figures": figs,
    }
    payload["paragraph"] = summary_paragraph(payload)
    write_json_atomic(root / "comparison.json", payload)
    return payload


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fxdelay.control.compare", description=__doc__)
    p.add_argument("command", choices=("render",), help="render: rebuild tables and figures")
    p.add_argument(
        "--root",
        default="docs/results/control",
        help="folder of the committed sweep folders (default docs/results/control)",
    )
    a = p.parse_args(argv)
    out = render(Path(a.root))
    print((Path(a.root) / "comparison.md").read_text())
    print(f"figures: {', '.join(out['figures'].values())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

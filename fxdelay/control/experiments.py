"""The control experiments: one grid of (task, delay, method, seed) trials, one runner.

Every ``fxdelay control`` experiment — DIDA with baselines at one delay, the delay sweep,
the noise study, a multi-task sweep — is a :class:`SweepConfig`. It expands into
:class:`TrialSpec` jobs (one per task x method x seed, plus one ``expert`` trial per task
and seed for the reference scores), which a runner from :mod:`fxdelay.runners` executes
(in process, or as Ray tasks). Each trial checkpoints as it goes and writes its typed
:class:`TrialResult` and a manifest (last) into its own folder, so an interrupted sweep
reruns only the unfinished trials, and those continue from their last checkpoint.
:func:`aggregate` turns the trial results into one :class:`TaskResult` per task, which
:func:`write_sweep` saves as ``results.json``, ``curves.csv`` and the mean ± std PNGs.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from fxdelay.common.errors import ConfigError
from fxdelay.common.manifest import read_json, to_jsonable, write_json_atomic, write_manifest
from fxdelay.common.progress import Progress
from fxdelay.control.baselines import BASELINES, BaselineConfig, train_baseline
from fxdelay.control.dida import DIDA, DIDAConfig
from fxdelay.control.envs import TaskSpec, eval_seed, is_mujoco, make_delayed_env, task_tag
from fxdelay.control.experts import ExpertSpec, default_expert_spec, expert_scores, load_expert
from fxdelay.control.noise import NOISE_NAMES
from fxdelay.control.plots import plot_bars, plot_curves, plot_vs_delay
from fxdelay.runners import Job, Runner, SequentialRunner, is_finished

Log = Callable[[str], None]

#: Methods a trial can run: the reference scores of the expert, DIDA, and the baselines.
METHODS: tuple[str, ...] = ("expert", "dida", *BASELINES)


def _quiet(_: str) -> None:
    return None


# ---------------------------------------------------------------------------- trials
@dataclass(frozen=True)
class TrialSpec:
    """One (task, method, seed) trial, with everything it needs to run anywhere."""

    task: TaskSpec
    method: str
    seed: int
    expert: ExpertSpec
    dida: DIDAConfig | None = None
    baseline: BaselineConfig | None = None
    eval_episodes: int = 10
    experts_dir: str | None = None
    expert_reports_dir: str | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"unknown method {self.method!r}; choose from {', '.join(METHODS)}")

    @property
    def name(self) -> str:
        return f"{task_tag(self.task)}/{self.method}/seed{self.seed}"


@dataclass(frozen=True)
class TrialResult:
    """What one trial produced: its learning curve (or reference scores) and timings.

    ``steps``/``scores``: the method's own environment steps at each test and the mean
    test return there (``expert``: empty). ``references``: for ``expert`` trials, the
    mean test return of the expert ``undelayed``, ``naive`` under the delay and of
    ``random`` actions. ``x_offset``: steps to add on the return-vs-steps plot (DIDA
    starts at the expert's training steps, as in the paper).
    """

    spec: TrialSpec
    steps: tuple[int, ...] = ()
    scores: tuple[float, ...] = ()
    references: Mapping[str, float] = field(default_factory=dict)
    x_offset: int = 0
    seconds: float = 0.0
    detail: Mapping[str, Any] = field(default_factory=dict)

    @property
    def final(self) -> float:
        return self.scores[-1]

    @property
    def best(self) -> float:
        return max(self.scores)


def _expert(spec: TrialSpec) -> Any:
    return load_expert(
        spec.task.env_id,
        spec.expert,
        experts_root=Path(spec.experts_dir) if spec.experts_dir else None,
        reports_root=Path(spec.expert_reports_dir) if spec.expert_reports_dir else None,
    )


def run_trial(spec: TrialSpec, folder: Path) -> TrialResult:
    """Run one trial in ``folder`` (checkpointing there); write its result, manifest last."""
    t0 = time.perf_counter()
    folder.mkdir(parents=True, exist_ok=True)
    if spec.method == "expert":
        scores = expert_scores(
            spec.task, _expert(spec), n_episodes=spec.eval_episodes, seed=eval_seed(spec.seed)
        )
        res = TrialResult(
            spec,
            references={k: float(np.mean(v)) for k, v in scores.items()},
            seconds=time.perf_counter() - t0,
            detail={"returns": scores},
        )
    elif spec.method == "dida":
        expert = _expert(spec)
        algo = DIDA(spec.task, expert, spec.dida, seed=spec.seed)
        out = algo.learn(checkpoint=folder / "checkpoint.pt")
        algo.save(folder / "policy.pt")
        tested = out.tested
        res = TrialResult(
            spec,
            steps=tuple(h.env_steps for h in tested),
            scores=tuple(float(h.score) for h in tested),  # type: ignore[arg-type]
            x_offset=int(expert.training_steps),
            seconds=time.perf_counter() - t0,
            detail={"history": [to_jsonable(h) for h in out.history]},
        )
    else:
        assert spec.baseline is not None
        out_b = train_baseline(spec.task, spec.baseline, seed=spec.seed, checkpoint=folder / "ckpt")
        res = TrialResult(
            spec,
            steps=out_b.steps,
            scores=out_b.scores,
            seconds=time.perf_counter() - t0,
            detail={"train_seconds": out_b.train_seconds},
        )
    write_json_atomic(folder / "result.json", res)
    write_manifest(folder, kind=f"control-trial-{spec.method}", config=spec, seed=spec.seed)
    return res


def _spec_from_json(d: Mapping[str, Any]) -> TrialSpec:
    dida = d.get("dida")
    base = d.get("baseline")
    return TrialSpec(
        task=TaskSpec(**d["task"]),
        method=d["method"],
        seed=int(d["seed"]),
        expert=ExpertSpec(**d["expert"]),
        dida=DIDAConfig(**dida) if dida else None,
        baseline=(
            BaselineConfig(**{**base, "algo_kwargs": tuple(map(tuple, base["algo_kwargs"]))})
            if base
            else None
        ),
        eval_episodes=int(d["eval_episodes"]),
        experts_dir=d.get("experts_dir"),
        expert_reports_dir=d.get("expert_reports_dir"),
    )


def load_trial(folder: Path, expect: TrialSpec | None = None) -> TrialResult:
    """Read back a finished trial's :class:`TrialResult`; with ``expect``, refuse a folder
    that holds the same trial name run with other settings (a different budget, say)."""
    d = read_json(folder / "result.json")
    spec = _spec_from_json(d["spec"])
    if expect is not None and to_jsonable(spec) != to_jsonable(expect):
        raise ConfigError(
            f"{folder} holds trial {spec.name} finished with other settings; "
            "use another --out folder or delete that trial"
        )
    return TrialResult(
        spec=spec,
        steps=tuple(int(v) for v in d["steps"]),
        scores=tuple(float(v) for v in d["scores"]),
        references={k: float(v) for k, v in d["references"].items()},
        x_offset=int(d["x_offset"]),
        seconds=float(d["seconds"]),
        detail=d["detail"],
    )


# ---------------------------------------------------------------------------- sweeps
@dataclass(frozen=True)
class SweepConfig:
    """A grid: every task x method x seed (plus the ``expert`` references per task x seed).

    :param tasks: the delayed tasks (env id, delay, episode length, noise).
    :param methods: any of ``dida`` and :data:`~fxdelay.control.baselines.BASELINES`.
    :param dida: changes to :meth:`DIDAConfig.for_task` (same for every task; ``None``
        values are ignored).
    :param baseline_steps, baseline_eval_every, baseline_checkpoint_every: baseline budget,
        test interval and checkpoint interval, in environment steps.
    :param eval_episodes: test episodes per score, for every method.
    :param expert: which expert (default per task: zoo SAC; Reacher: the SAC trained here).
    """

    tasks: tuple[TaskSpec, ...]
    methods: tuple[str, ...] = ("dida",)
    seeds: tuple[int, ...] = (0, 1, 2)
    dida: Mapping[str, Any] = field(default_factory=dict)
    baseline_steps: int = 20_000
    baseline_eval_every: int = 2_000
    baseline_checkpoint_every: int = 10_000
    eval_episodes: int = 10
    expert: ExpertSpec | None = None
    experts_dir: str | None = None
    expert_reports_dir: str | None = None

    def __post_init__(self) -> None:
        if not self.tasks:
            raise ConfigError("a sweep needs at least one task")
        if not self.seeds:
            raise ConfigError("a sweep needs at least one seed")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError("seeds must be distinct")
        for m in self.methods:
            if m not in METHODS or m == "expert":
                raise ConfigError(f"unknown method {m!r}; choose from dida, {', '.join(BASELINES)}")
        for t in self.tasks:
            if t.noise is not None and t.noise not in NOISE_NAMES:
                raise ConfigError(
                    f"unknown noise {t.noise!r}; choose from {', '.join(NOISE_NAMES)}"
                )
        unknown = set(self.dida) - set(DIDAConfig.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"unknown DIDA settings: {', '.join(sorted(unknown))}")
        self.trials()  # validates every config now, before anything runs

    def trials(self) -> list[TrialSpec]:
        out: list[TrialSpec] = []
        for task in self.tasks:
            spec = self.expert or default_expert_spec(task.env_id)
            common: dict[str, Any] = {
                "task": task,
                "expert": spec,
                "eval_episodes": self.eval_episodes,
                "experts_dir": self.experts_dir,
                "expert_reports_dir": self.expert_reports_dir,
            }
            dcfg = DIDAConfig.for_task(
                task.env_id, **{**self.dida, "eval_episodes": self.eval_episodes}
            )
            for seed in self.seeds:
                out.append(TrialSpec(method="expert", seed=seed, **common))
                for m in self.methods:
                    if m == "dida":
                        out.append(TrialSpec(method=m, seed=seed, dida=dcfg, **common))
                    else:
                        b = BaselineConfig(
                            name=m,  # type: ignore[arg-type]
                            steps=self.baseline_steps,
                            eval_every=self.baseline_eval_every,
                            eval_episodes=self.eval_episodes,
                            checkpoint_every=self.baseline_checkpoint_every,
                        )
                        out.append(TrialSpec(method=m, seed=seed, baseline=b, **common))
        return out

    def jobs(self) -> list[Job]:
        return [Job(t.name, run_trial, t, partial(load_trial, expect=t)) for t in self.trials()]


@dataclass(frozen=True)
class MethodResult:
    """One method on one task, over seeds (curves aligned on the first seed's steps)."""

    method: str
    seeds: tuple[int, ...]
    steps: tuple[int, ...]
    curves: tuple[tuple[float, ...], ...]
    final: tuple[float, ...]
    best: tuple[float, ...]
    normalised_final: tuple[float, ...]
    x_offset: int
    seconds: tuple[float, ...]


@dataclass(frozen=True)
class TaskResult:
    """Everything measured on one task: the references and every method, per seed."""

    task: TaskSpec
    expert: ExpertSpec
    seeds: tuple[int, ...]
    undelayed: tuple[float, ...]
    naive: tuple[float, ...]
    random: tuple[float, ...]
    methods: Mapping[str, MethodResult]

    @property
    def mujoco(self) -> bool:
        return is_mujoco(self.task.env_id)

    def normalise(self, values: Sequence[float]) -> list[float]:
        """``(v - random) / (undelayed - random)`` with each seed's own references."""
        return [
            (v - r) / (u - r) if u != r else float("nan")
            for v, u, r in zip(values, self.undelayed, self.random, strict=True)
        ]

    def per_1000(self, values: Sequence[float]) -> list[float]:
        """Returns rescaled to 1,000-step episodes (identity at the default MuJoCo length)."""
        return [v * 1_000 / self.task.horizon for v in values]

    def summary(self) -> dict[str, Any]:
        def ms(v: Sequence[float]) -> dict[str, float]:
            a = np.asarray(v, dtype=float)
            # std over seeds with ddof = 1 (0 for a single seed, where it is undefined)
            std = float(a.std(ddof=1)) if a.size > 1 else 0.0
            return {"mean": float(a.mean()), "std": std, "n": int(a.size)}

        out: dict[str, Any] = {
            "expert_undelayed": ms(self.undelayed),
            "expert_naive": ms(self.naive),
            "random": ms(self.random),
            "expert_naive_normalised": ms(self.normalise(self.naive)),
        }
        for name, m in self.methods.items():
            out[name] = {
                "final": ms(m.final),
                "best": ms(m.best),
                "final_normalised": ms(m.normalised_final),
                "env_steps": m.steps[-1] if m.steps else 0,
            }
            if self.mujoco:
                out[name]["final_per_1000_steps"] = ms(self.per_1000(m.final))
        return out


def aggregate(results: Sequence[TrialResult]) -> list[TaskResult]:
    """Group trial results by task into :class:`TaskResult` objects (tasks in first-seen order)."""
    by_task: dict[str, list[TrialResult]] = {}
    for r in results:
        by_task.setdefault(task_tag(r.spec.task), []).append(r)
    out = []
    for rs in by_task.values():
        refs = sorted((r for r in rs if r.spec.method == "expert"), key=lambda r: r.spec.seed)
        seeds = tuple(r.spec.seed for r in refs)
        undelayed = tuple(r.references["undelayed"] for r in refs)
        random = tuple(r.references["random"] for r in refs)
        ref_of = {r.spec.seed: r.references for r in refs}
        methods: dict[str, MethodResult] = {}
        for name in dict.fromkeys(r.spec.method for r in rs if r.spec.method != "expert"):
            mrs = sorted((r for r in rs if r.spec.method == name), key=lambda r: r.spec.seed)
            n = min(len(r.scores) for r in mrs)
            norm = [
                (r.final - ref_of[r.spec.seed]["random"])
                / (ref_of[r.spec.seed]["undelayed"] - ref_of[r.spec.seed]["random"])
                for r in mrs
            ]
            methods[name] = MethodResult(
                method=name,
                seeds=tuple(r.spec.seed for r in mrs),
                steps=mrs[0].steps[:n],
                curves=tuple(r.scores[:n] for r in mrs),
                final=tuple(r.final for r in mrs),
                best=tuple(r.best for r in mrs),
                normalised_final=tuple(norm),
                x_offset=mrs[0].x_offset,
                seconds=tuple(r.seconds for r in mrs),
            )
        out.append(
            TaskResult(
                task=refs[0].spec.task,
                expert=refs[0].spec.expert,
                seeds=seeds,
                undelayed=undelayed,
                naive=tuple(r.references["naive"] for r in refs),
                random=random,
                methods=methods,
            )
        )
    return out


def _write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def plot_task(result: TaskResult, path: Path) -> Path:
    """Return vs environment steps: one mean ± std band per method, expert bands."""
    curves = {}
    uneven = len({len(m.seeds) for m in result.methods.values()}) > 1
    for name, m in result.methods.items():
        label = name.upper() + (f" ({seeds_text(len(m.seeds))})" if uneven else "")
        curves[label] = ([m.x_offset + s for s in m.steps], m.curves)
    return plot_curves(
        curves,
        {"expert (undelayed)": result.undelayed, "expert (naive, delayed)": result.naive},
        path,
        title=(
            f"{result.task.env_id}, delay {result.task.delay:g}"
            + (f", {result.task.noise}" if result.task.noise else "")
            + f" ({seeds_text(len(result.seeds))}; DIDA starts at the expert's training steps)"
        ),
    )


def write_task(result: TaskResult, folder: Path, *, config: Any, seconds: float) -> None:
    """``results.json``, ``curves.csv``, ``returns_vs_steps.png``, then the manifest."""
    payload = {
        "task": result.task,
        "expert": result.expert,
        "seeds": result.seeds,
        "references": {
            "undelayed": result.undelayed,
            "naive": result.naive,
            "random": result.random,
        },
        "summary": result.summary(),
        "methods": result.methods,
        "seconds": seconds,
    }
    write_json_atomic(folder / "results.json", payload)
    rows = []
    for name, m in result.methods.items():
        for seed, curve in zip(m.seeds, m.curves, strict=True):
            rows += [
                [name, seed, m.x_offset + s, s, v] for s, v in zip(m.steps, curve, strict=True)
            ]
    _write_csv(folder / "curves.csv", ["method", "seed", "x_steps", "own_steps", "score"], rows)
    plot_task(result, folder / "returns_vs_steps.png")
    write_manifest(folder, kind="control-task", config=config, seconds=seconds)


def write_sweep(
    results: Sequence[TaskResult],
    root: Path,
    *,
    config: SweepConfig,
    seconds: float,
    runner: dict[str, Any] | None = None,
) -> None:
    """Per task folders, a cross-task ``summary.csv``, the delay and noise figures, manifest."""
    rows = []
    for r in results:
        write_task(r, root / task_tag(r.task), config=config, seconds=seconds)
        for name, m in r.methods.items():
            for k, seed in enumerate(m.seeds):
                i = r.seeds.index(seed)
                rows.append(
                    [
                        r.task.env_id,
                        r.task.delay,
                        r.task.noise or "",
                        name,
                        seed,
                        m.steps[-1] if m.steps else 0,
                        m.final[k],
                        m.normalised_final[k],
                        r.undelayed[i],
                        r.naive[i],
                        r.random[i],
                    ]
                )
    _write_csv(
        root / "summary.csv",
        [
            "env",
            "delay",
            "noise",
            "method",
            "seed",
            "env_steps",
            "final",
            "final_normalised",
            "expert_undelayed",
            "expert_naive",
            "random",
        ],
        rows,
    )
    for env_id in dict.fromkeys(r.task.env_id for r in results):
        plain = [r for r in results if r.task.env_id == env_id and not r.task.noise]
        if len({r.task.delay for r in plain}) > 1 and all("dida" in r.methods for r in plain):
            plain.sort(key=lambda r: r.task.delay)
            plot_vs_delay(
                [r.task.delay for r in plain],
                {
                    "DIDA (final iteration)": [r.methods["dida"].final for r in plain],
                    "expert, naive under delay": [r.naive for r in plain],
                    "expert, undelayed": [r.undelayed for r in plain],
                },
                root / f"{env_id}-return_vs_delay.png",
                title=f"{env_id}: return vs delay",
            )
        noisy = [r for r in results if r.task.env_id == env_id and r.task.noise]
        if noisy and all("dida" in r.methods for r in noisy):
            plot_bars(
                [r.task.noise or "" for r in noisy],
                {
                    "expert, undelayed": [r.undelayed for r in noisy],
                    "expert, naive under delay": [r.naive for r in noisy],
                    "DIDA": [r.methods["dida"].final for r in noisy],
                },
                root / f"{env_id}-noises.png",
                title=f"stochastic {env_id}",
            )
    write_manifest(root, kind="control-sweep", config=config, seconds=seconds, runner=runner or {})


def run_sweep(
    config: SweepConfig,
    root: Path,
    *,
    runner: Runner | None = None,
    log: Log = _quiet,
    report_only: bool = False,
) -> list[TaskResult]:
    """Run (or resume) every trial of ``config`` under ``root`` and write the aggregates.

    With ``report_only``, nothing runs: the trials finished so far are aggregated (a
    sweep cut short by a deadline still yields its tables, over the seeds it reached).
    """
    t0 = time.perf_counter()
    for task in config.tasks:  # a bad env id or delay fails here, before any trial starts
        make_delayed_env(task).close()
    jobs = config.jobs()
    if report_only:
        jobs = [j for j in jobs if is_finished(root / "trials" / j.name)]
        done = {(j.config.task, j.config.seed) for j in jobs if j.config.method == "expert"}
        jobs = [j for j in jobs if (j.config.task, j.config.seed) in done]
        if not any(j.config.method != "expert" for j in jobs):
            raise ConfigError(f"no finished trials of this sweep under {root / 'trials'}")
    runner = runner or SequentialRunner()
    log(f"{len(jobs)} trials on the {runner.name} runner -> {root}")
    bar = Progress(len(jobs), "trials", log)

    def on_result(job: Job, res: TrialResult) -> None:
        if res.scores:
            bar.step(
                f"  {job.name}: final {res.final:.1f} after {res.steps[-1]} steps ({res.seconds:.0f}s)"
            )
        else:
            refs = ", ".join(f"{k} {v:.1f}" for k, v in res.references.items())
            bar.step(f"  {job.name}: {refs}")

    with bar:
        results = runner.run(jobs, root / "trials", on_result)
    tasks = aggregate(results)
    write_sweep(
        tasks, root, config=config, seconds=time.perf_counter() - t0, runner=runner.describe()
    )
    return tasks


def seeds_text(n: int) -> str:
    """ "1 seed", "3 seeds": for titles and summary lines."""
    return f"{n} seed" + ("" if n == 1 else "s")

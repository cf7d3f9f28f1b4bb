"""``fxdelay control ...``: parse options into a sweep config, run it, print the summary.

Every experiment command (``expert eval``, ``dida``, ``baseline``, ``delay-sweep``,
``noise``, ``sweep``) is a :class:`~fxdelay.control.experiments.SweepConfig` run by
:func:`~fxdelay.control.experiments.run_sweep` on a runner from :mod:`fxdelay.runners`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from fxdelay.cli.options import add_delay_option, add_runner_options, runner_from_args
from fxdelay.common.errors import ConfigError
from fxdelay.common.progress import plain_stderr

HELP = """\
DIDA on control tasks (Pendulum-v1, HalfCheetah-v5, Swimmer-v5, Walker2d-v5, Reacher-v5,
LinearGaussian). Each experiment is a grid of (task, delay, method, seed) trials; every
trial checkpoints, so rerunning an interrupted command resumes it. Results go to
reports/control/<command>/<task>/ (results.json, curves.csv, PNG, manifest.json).

  expert train   train an undelayed SAC expert (Reacher has no pretrained agent)
  expert eval    measure an expert undelayed, naive under the delay, and random actions
  dida           DIDA (+ optional baselines) at one delay: return vs environment steps
  baseline       one delayed baseline (m-sac, a-sac, m-trpo, a-trpo) on its own
  delay-sweep    final DIDA return vs delay
  noise          the stochastic-Pendulum action noises at one delay
  sweep          any grid of envs x delays x methods x seeds, on Ray when installed"""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--experts-dir",
        help="pretrained agents folder (default $FXDELAY_EXPERTS or ../shared/experts)",
    )
    p.add_argument("--reports-dir", help="output root (default $FXDELAY_REPORTS or ./reports)")
    p.add_argument(
        "--threads",
        type=int,
        default=1,
        help="torch threads of this process (default 1: the box is shared); Ray trials use 1",
    )


def _runner_args(p: argparse.ArgumentParser, default: str) -> None:
    add_runner_options(p, default, unit="trial", cpus="1 CPU each")
    p.add_argument(
        "--out",
        help="folder of this experiment (default <reports-dir>/control/<command>)",
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: aggregate the trials finished so far into the tables and figures",
    )


def _expert_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--expert",
        choices=("zoo", "trained"),
        help="zoo: pretrained RL-Zoo agent; trained: `expert train` output "
        "(default: zoo, except Reacher: trained)",
    )
    p.add_argument(
        "--algo",
        choices=("sac", "tqc"),
        help="zoo agent (default sac); given alone it implies --expert zoo",
    )
    p.add_argument(
        "--expert-seed", type=int, default=0, help="seed of a trained expert (default 0)"
    )


def _eval_args(p: argparse.ArgumentParser, seeds: list[int]) -> None:
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=seeds,
        help=f"run seeds; each has its own held-out test reset seeds (default {seeds})",
    )
    p.add_argument(
        "--eval-episodes",
        type=int,
        default=10,
        help="test episodes per score, on held-out reset seeds (default 10)",
    )
    p.add_argument(
        "--episode-length",
        type=int,
        help="episode length in steps (default 200 for Pendulum, 1000 for MuJoCo)",
    )


def _dida_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("DIDA")
    g.add_argument("--iterations", type=int, help="DIDA iterations (default: paper's, 245 / 400)")
    g.add_argument(
        "--steps-per-iter", type=int, help="transitions collected per iteration (default 10000)"
    )
    g.add_argument(
        "--buffer-iterations", type=int, help="iterations kept in the buffer (default 10)"
    )
    g.add_argument("--epochs", type=float, help="passes over the buffer per iteration (default 4)")
    g.add_argument("--batch-size", type=int, help="minibatch rows (default 256; the paper's is 64)")
    g.add_argument(
        "--lr", type=float, help="Adam learning rate (default 4e-3 with batch 256; paper 1e-3 / 64)"
    )
    g.add_argument(
        "--n-envs", type=int, help="envs stepped in lock-step (default 50 Pendulum, 10 MuJoCo)"
    )
    g.add_argument(
        "--eval-every", type=int, help="test every this many iterations, and the last (default 1)"
    )
    g.add_argument(
        "--loss",
        choices=("mse", "critic", "gaussian", "belief", "rollout"),
        help="imitation step: mse (the paper's), critic (MSE - weight * the expert critic's "
        "normalised Q at the true state), gaussian (KL to the expert's SAC Gaussian), belief "
        "(an auxiliary prediction of the true state, fed to the actor), rollout (a one-step "
        "model rolled along the pending actions, fitted to every true intermediate state; "
        "the actor reads its last prediction) (default: mse, the paper's, on every task: no "
        "variant beat it beyond noise at 500k own steps; belief is the best variant, see "
        "docs/control.md)",
    )
    g.add_argument(
        "--loss-weight",
        type=float,
        help="weight of the variant's term (default: critic 2.5, gaussian 1, belief 1, rollout 1)",
    )


def _baseline_args(p: argparse.ArgumentParser, steps_flag: str = "--baseline-steps") -> None:
    g = p.add_argument_group("baselines")
    g.add_argument(
        steps_flag,
        dest="baseline_steps",
        type=int,
        default=20_000,
        help="environment steps each baseline trains for (default 20000)",
    )
    g.add_argument(
        "--baseline-eval-every",
        type=int,
        default=2_000,
        help="test a baseline every this many steps (default 2000)",
    )
    g.add_argument(
        "--baseline-checkpoint-every",
        type=int,
        default=10_000,
        help="checkpoint a baseline every this many steps (default 10000)",
    )


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "control",
        help="DIDA on Pendulum / MuJoCo control tasks",
        description=HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = p.add_subparsers(dest="control_command", metavar="SUBCOMMAND")

    ex = sub.add_parser("expert", help="train or measure an undelayed expert")
    exs = ex.add_subparsers(dest="expert_command", metavar="ACTION")
    tr = exs.add_parser("train", help="train SAC on the undelayed env")
    tr.add_argument("--env", required=True, help="Gymnasium env id, e.g. Reacher-v5")
    tr.add_argument("--steps", type=int, default=30_000, help="SAC training steps (default 30000)")
    tr.add_argument("--seed", type=int, default=0, help="SAC seed (default 0)")
    tr.add_argument(
        "--eval-episodes", type=int, default=10, help="test episodes of the score (default 10)"
    )
    _common(tr)
    tr.set_defaults(func=_expert_train)
    ev = exs.add_parser("eval", help="expert undelayed, naive under the delay, and random")
    ev.add_argument("--env", required=True, help="Gymnasium env id")
    add_delay_option(ev, "steps", 5.0, "delay in environment steps (default 5)")
    _eval_args(ev, [0])
    _expert_args(ev)
    _runner_args(ev, "sequential")
    _common(ev)
    ev.set_defaults(func=_run, command="experts-eval", methods=())
    ex.set_defaults(func=lambda a: _missing(ex))

    d = sub.add_parser("dida", help="DIDA (+ baselines) at one delay")
    d.add_argument("--env", default="Pendulum-v1", help="Gymnasium env id (default Pendulum-v1)")
    add_delay_option(d, "steps", 5.0, "delay in environment steps (default 5)")
    d.add_argument("--noise", help="action noise on the env (see `noise --help`; default none)")
    d.add_argument(
        "--baselines",
        nargs="*",
        default=[],
        help="baselines trained next to DIDA: m-sac a-sac m-trpo a-trpo (default none)",
    )
    _eval_args(d, [0, 1, 2])
    _dida_args(d)
    _baseline_args(d)
    _expert_args(d)
    _runner_args(d, "sequential")
    _common(d)
    d.set_defaults(func=_run, command="dida")

    b = sub.add_parser("baseline", help="one delayed baseline trained on the delayed env")
    b.add_argument(
        "--name", required=True, choices=("m-sac", "a-sac", "m-trpo", "a-trpo"), help="baseline"
    )
    b.add_argument("--env", default="Pendulum-v1", help="Gymnasium env id (default Pendulum-v1)")
    add_delay_option(b, "steps", 5.0, "delay in environment steps (default 5)")
    _eval_args(b, [0])
    _baseline_args(b, "--steps")
    _runner_args(b, "sequential")
    _common(b)
    b.set_defaults(func=_run, command="baselines")

    s = sub.add_parser("delay-sweep", help="final DIDA return vs delay")
    s.add_argument("--env", default="Pendulum-v1", help="Gymnasium env id (default Pendulum-v1)")
    s.add_argument(
        "--delays",
        type=float,
        nargs="+",
        default=[0, 2, 5, 10, 15],
        help="delays in steps (default 0 2 5 10 15)",
    )
    _eval_args(s, [0, 1, 2])
    _dida_args(s)
    _expert_args(s)
    _runner_args(s, "sequential")
    _common(s)
    s.set_defaults(func=_run, command="delay-sweep", methods=("dida",))

    n = sub.add_parser("noise", help="stochastic Pendulum: DIDA under each action noise")
    n.add_argument("--env", default="Pendulum-v1", help="Gymnasium env id (default Pendulum-v1)")
    add_delay_option(n, "steps", 5.0, "delay in environment steps (default 5)")
    n.add_argument("--noises", nargs="+", help="noise names (default: all of them)")
    _eval_args(n, [0, 1, 2])
    _dida_args(n)
    _expert_args(n)
    _runner_args(n, "sequential")
    _common(n)
    n.set_defaults(func=_run, command="noise", methods=("dida",))

    w = sub.add_parser(
        "sweep", help="a grid of envs x delays x methods x seeds (Ray tasks when installed)"
    )
    w.add_argument(
        "--envs", nargs="+", default=["Pendulum-v1"], help="Gymnasium env ids (default Pendulum-v1)"
    )
    w.add_argument(
        "--delays", type=float, nargs="+", default=[5.0], help="delays in steps (default 5)"
    )
    w.add_argument(
        "--methods",
        nargs="+",
        default=["dida"],
        help="dida and/or m-sac a-sac m-trpo a-trpo (default dida)",
    )
    w.add_argument("--noise", help="action noise on every env (default none)")
    _eval_args(w, [0, 1, 2])
    _dida_args(w)
    _baseline_args(w)
    _expert_args(w)
    _runner_args(w, "auto")
    _common(w)
    w.set_defaults(func=_run, command="sweep")
    p.set_defaults(func=lambda a: _missing(p))


def _missing(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 1


_log = plain_stderr  # lines on stderr; a sweep's trials as a bar on a terminal


def _threads(args: argparse.Namespace) -> None:
    import torch

    if args.threads < 1:
        raise ConfigError("--threads must be >= 1")
    torch.set_num_threads(args.threads)


def _spec(args: argparse.Namespace) -> Any:
    from fxdelay.control.experts import ExpertSpec

    kind, algo = getattr(args, "expert", None), getattr(args, "algo", None)
    if kind is None and algo is None:
        return None  # the task's default expert
    if kind == "trained" and algo is not None:
        raise ConfigError("--algo picks a zoo agent; drop it with --expert trained")
    # --algo alone used to be dropped silently (the task's default, SAC, ran instead)
    return ExpertSpec(kind=kind or "zoo", algo=algo or "sac", seed=args.expert_seed)


def _tasks(args: argparse.Namespace) -> tuple[Any, ...]:
    from fxdelay.control.envs import TaskSpec

    length = args.episode_length
    if length is not None and length < 1:
        raise ConfigError("--episode-length must be >= 1")
    cmd = args.command
    if cmd == "sweep":
        return tuple(
            TaskSpec(e, d, length, noise=args.noise) for e in args.envs for d in args.delays
        )
    if cmd == "delay-sweep":
        return tuple(TaskSpec(args.env, d, length) for d in args.delays)
    if cmd == "noise":
        from fxdelay.control.noise import NOISE_NAMES

        return tuple(
            TaskSpec(args.env, args.delay, length, noise=n) for n in (args.noises or NOISE_NAMES)
        )
    return (TaskSpec(args.env, args.delay, length, noise=getattr(args, "noise", None)),)


def _methods(args: argparse.Namespace) -> tuple[str, ...]:
    if args.command == "dida":
        return ("dida", *args.baselines)
    if args.command == "baselines":
        return (args.name,)
    if args.command == "sweep":
        return tuple(args.methods)
    return tuple(args.methods)


def _dida_changes(args: argparse.Namespace) -> dict[str, Any]:
    names = {
        "iterations": "iterations",
        "steps_per_iter": "steps_per_iter",
        "buffer_iterations": "buffer_iterations",
        "epochs": "epochs",
        "batch_size": "batch_size",
        "lr": "learning_rate",
        "n_envs": "n_envs",
        "eval_every": "eval_every",
        "loss": "loss",
        "loss_weight": "loss_weight",
    }
    return {
        field: getattr(args, opt)
        for opt, field in names.items()
        if getattr(args, opt, None) is not None
    }


def _run(args: argparse.Namespace) -> int:
    _threads(args)
    from fxdelay.common.paths import reports_dir
    from fxdelay.control.experiments import SweepConfig, run_sweep

    reports = reports_dir(args.reports_dir)
    cfg = SweepConfig(
        tasks=_tasks(args),
        methods=_methods(args),
        seeds=tuple(args.seeds),
        dida=_dida_changes(args),
        baseline_steps=getattr(args, "baseline_steps", 20_000),
        baseline_eval_every=getattr(args, "baseline_eval_every", 2_000),
        baseline_checkpoint_every=getattr(args, "baseline_checkpoint_every", 10_000),
        eval_episodes=args.eval_episodes,
        expert=_spec(args),
        experts_dir=args.experts_dir,
        expert_reports_dir=str(reports),
    )
    runner = runner_from_args(args)
    root = Path(args.out) if args.out else reports / "control" / args.command
    for r in run_sweep(cfg, root, runner=runner, log=_log, report_only=args.report_only):
        print(_summary_line(r))
    return 0


def _summary_line(r: Any) -> str:
    from fxdelay.control.experiments import seeds_text

    s = r.summary()

    def ms(d: dict[str, float]) -> str:
        return f"{d['mean']:.1f} ± {d['std']:.1f}"

    parts = [
        f"expert {ms(s['expert_undelayed'])}",
        f"naive {ms(s['expert_naive'])}",
        f"random {ms(s['random'])}",
    ]
    for name in r.methods:
        m = s[name]
        parts.append(
            f"{name.upper()} {ms(m['final'])} (normalised {m['final_normalised']['mean']:.2f}) "
            f"after {m['env_steps']} steps"
        )
    noise = f" {r.task.noise}" if r.task.noise else ""
    return (
        f"{r.task.env_id} delay {r.task.delay:g}{noise} ({seeds_text(len(r.seeds))}): "
        + ", ".join(parts)
    )


def _expert_train(args: argparse.Namespace) -> int:
    _threads(args)
    from fxdelay.common.paths import reports_dir
    from fxdelay.control.experts import ExpertTrainConfig, train_expert

    expert = train_expert(
        ExpertTrainConfig(
            env_id=args.env, steps=args.steps, seed=args.seed, eval_episodes=args.eval_episodes
        ),
        reports_root=reports_dir(args.reports_dir),
    )
    print(
        f"{args.env}: SAC {args.steps} steps, mean return {expert.measured_return:.1f} "
        f"-> {expert.source}"
    )
    return 0

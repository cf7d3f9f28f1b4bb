"""What a trained DIDA imitator does, read back from a finished trial folder.

- ``final``: the trial's final policy scored on more held-out test episodes (the first 10
  are the trial's own test episodes; the seeds are :func:`~fxdelay.control.envs.eval_seed`'s).
- ``profile``: episodes played by the imitator on the delayed task, recording at every step
  the expert's action on the true current state, the imitator's action, and the forward
  speed (MuJoCo's ``x_velocity``). It reports the imitation error per action dimension on
  the imitator's own state distribution, the mean |action| of expert and imitator, and the
  speed profile over the episode (JSON + PNG). For the imitators that predict the true
  state (``belief``, ``rollout``) it also reports that prediction's error on the same
  steps, in the delayed state's standardised units, per pending step (``belief``: the
  current state only), so a result can be read as "the state estimate is poor" or "the
  estimate is good and the actor still shrinks".

Run: ``python -m fxdelay.control.diagnose final TRIAL_FOLDER... --episodes 30`` or
``python -m fxdelay.control.diagnose profile TRIAL_FOLDER --label NAME --out FOLDER``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from fxdelay.common.errors import ConfigError
from fxdelay.common.figures import save
from fxdelay.common.manifest import write_json_atomic, write_manifest
from fxdelay.control.dida import DIDA
from fxdelay.control.envs import eval_seed, evaluate, make_delayed_env
from fxdelay.control.experiments import TrialSpec, _expert, _spec_from_json
from fxdelay.control.imitation import BeliefNet, RolloutNet


def load_trained(folder: Path) -> tuple[DIDA, TrialSpec]:
    """The DIDA of a finished trial folder with its final policy loaded."""
    result = folder / "result.json"
    if not result.is_file() or not (folder / "policy.pt").is_file():
        raise ConfigError(f"{folder} is not a finished DIDA trial (result.json, policy.pt)")
    spec = _spec_from_json(json.loads(result.read_text())["spec"])
    if spec.method != "dida":
        raise ConfigError(f"{folder} holds a {spec.method} trial, not DIDA")
    algo = DIDA(spec.task, _expert(spec), spec.dida, seed=spec.seed)
    algo.policy.load_state_dict(torch.load(folder / "policy.pt", weights_only=True))
    algo.policy.eval()
    return algo, spec


def final_scores(folder: Path, episodes: int) -> dict[str, Any]:
    algo, spec = load_trained(folder)
    returns = evaluate(
        lambda: make_delayed_env(spec.task),
        algo.policy.predict_batch,
        n_episodes=episodes,
        seed=eval_seed(spec.seed),
    )
    return {
        "seed": spec.seed,
        "episodes": episodes,
        "returns": returns,
        "mean": float(np.mean(returns)),
    }


def profile(folder: Path, episodes: int = 5) -> dict[str, Any]:
    """Per-step expert and imitator actions and forward speed on the imitator's episodes."""
    algo, spec = load_trained(folder)
    env_seed = eval_seed(spec.seed)
    err, a_exp, a_imi, speed, s_err = [], [], [], [], []
    for i in range(episodes):
        env = make_delayed_env(spec.task)
        obs, info = env.reset(seed=env_seed + i)
        true = info["undelayed_obs"]
        e_ep, ai_ep, ae_ep, v_ep = [], [], [], []
        done = False
        while not done:
            se = state_prediction_error(algo.policy, obs, env)
            if se is not None:
                s_err.append(se)
            a = algo.policy.predict_batch(obs[None])[0]
            ae = algo.expert.predict_batch(np.asarray(true)[None])[0]
            obs, _, term, trunc, info = env.step(a)
            done = term or trunc
            true = info["undelayed_obs"]
            e_ep.append((a - ae) ** 2)
            ai_ep.append(np.abs(a))
            ae_ep.append(np.abs(ae))
            v_ep.append(float(info.get("x_velocity", np.nan)))
        env.close()
        err.append(np.asarray(e_ep))
        a_imi.append(np.asarray(ai_ep))
        a_exp.append(np.asarray(ae_ep))
        speed.append(np.asarray(v_ep))
    n = min(len(v) for v in speed)
    err_all, imi_all, exp_all = (np.concatenate(x) for x in (err, a_imi, a_exp))
    # the expert playing undelayed, for its own speed profile
    exp_speed = []
    for i in range(episodes):
        env = make_delayed_env(spec.task, delay=0)
        o, info = env.reset(seed=env_seed + i)
        v_ep, done = [], False
        while not done:
            o, _, term, trunc, info = env.step(algo.expert.predict_batch(o[None])[0])
            done = term or trunc
            v_ep.append(float(info.get("x_velocity", np.nan)))
        env.close()
        exp_speed.append(np.asarray(v_ep))
    m = min(n, min(len(v) for v in exp_speed))
    return {
        "trial": str(folder),
        "seed": spec.seed,
        "loss": spec.dida.loss if spec.dida else None,
        "episodes": episodes,
        "imitation_mse_per_dim": err_all.mean(0).tolist(),
        "mean_abs_action_imitator": imi_all.mean(0).tolist(),
        "mean_abs_action_expert": exp_all.mean(0).tolist(),
        "speed_imitator_mean": _mean_speed(speed),
        "speed_expert_undelayed_mean": _mean_speed(exp_speed),
        "speed_profile_imitator": np.mean([v[:m] for v in speed], 0).tolist(),
        "speed_profile_expert": np.mean([v[:m] for v in exp_speed], 0).tolist(),
        "state_prediction_mse_per_step": np.mean(s_err, 0).tolist() if s_err else None,
    }


def state_prediction_error(policy: Any, obs: np.ndarray, env: Any) -> np.ndarray | None:
    """MSE (over state dims, standardised units) of the imitator's predicted true states at
    this step: one per pending step for ``rollout`` (``s_{t-d+1..t}``), one (``s_t``) for
    ``belief``, None for imitators that predict no state. Reads the env's true states only
    to score the prediction, after the policy has seen nothing but ``obs``."""
    net = policy.net
    with torch.inference_mode():
        z = policy.standardise(torch.as_tensor(np.asarray(obs, dtype=np.float32))[None])
        if isinstance(net, RolloutNet):
            pred = net.rollout(z)[0].reshape(net.n_pending, net.state_dim)
        elif isinstance(net, BeliefNet):
            pred = net.belief(z)[0].reshape(1, -1)
        else:
            return None
        s = pred.shape[1]
        true = torch.as_tensor(np.asarray(env.pending_states(), dtype=np.float32))[-len(pred) :]
        true = policy.standardise_state(true.reshape(len(pred), s))
        return ((pred - true) ** 2).mean(1).numpy()


def _mean_speed(per_episode: list[np.ndarray]) -> float | None:
    """Mean forward speed over all steps; None on tasks without ``x_velocity`` (Pendulum)."""
    v = np.concatenate(per_episode)
    return float(np.nanmean(v)) if np.isfinite(v).any() else None


def _num(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.1f}"


def plot_profiles(profiles: dict[str, dict[str, Any]], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    names = list(profiles)
    dims = len(next(iter(profiles.values()))["imitation_mse_per_dim"])
    w = 0.8 / max(len(names), 1)
    x = np.arange(dims)
    for k, name in enumerate(names):
        p = profiles[name]
        axes[0].bar(x + k * w - 0.4 + w / 2, p["imitation_mse_per_dim"], w, label=name)
        xs = x + k * w - 0.4 + w / 2
        axes[1].bar(xs, p["mean_abs_action_imitator"], w, label=f"{name}: imitator")
        axes[1].plot(
            xs,
            p["mean_abs_action_expert"],
            "_",
            color="black",
            markersize=12,
            mew=2,
            label="expert on that imitator's true states" if k == 0 else None,
        )
        axes[2].plot(
            p["speed_profile_imitator"], label=f"{name} (mean {_num(p['speed_imitator_mean'])})"
        )
    first = profiles[names[0]]
    axes[2].plot(
        first["speed_profile_expert"],
        color="black",
        alpha=0.6,
        label=f"expert undelayed (mean {_num(first['speed_expert_undelayed_mean'])})",
    )
    axes[0].set(
        title="imitation error per action dim\n(imitator vs expert on the true state)",
        xlabel="action dimension",
        ylabel="mean squared error",
    )
    axes[1].set(title="mean |action|", xlabel="action dimension")
    axes[2].set(title="forward speed over an episode", xlabel="step", ylabel="x velocity")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    save(fig, path, dpi=110)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m fxdelay.control.diagnose", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    f = sub.add_parser("final", help="score finished trials' final policies on more episodes")
    f.add_argument("trials", nargs="+", type=Path, help="DIDA trial folders (…/dida/seedS)")
    f.add_argument("--episodes", type=int, default=30, help="test episodes (default 30)")
    f.add_argument("--out", type=Path, required=True, help="JSON file to write")
    r = sub.add_parser("profile", help="imitation error, |action| and speed profile")
    r.add_argument("trials", nargs="+", type=Path, help="DIDA trial folders")
    r.add_argument("--labels", nargs="+", required=True, help="one label per trial")
    r.add_argument("--episodes", type=int, default=5, help="episodes per trial (default 5)")
    r.add_argument("--out", type=Path, required=True, help="output folder (JSON, PNG)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    if a.cmd == "final":
        done = [t for t in a.trials if (t / "result.json").is_file()]
        for t in sorted(set(a.trials) - set(done)):
            print(f"{t}: not finished, skipped")
        out = {str(t).rstrip("/"): final_scores(t, a.episodes) for t in done}
        write_json_atomic(a.out, out)
        for t, v in out.items():
            print(f"{t}: {v['mean']:.1f} over {v['episodes']} episodes")
        return 0
    if len(a.labels) != len(a.trials):
        raise SystemExit("give one --labels entry per trial")
    profs = {lab: profile(t, a.episodes) for lab, t in zip(a.labels, a.trials, strict=True)}
    write_json_atomic(a.out / "profiles.json", profs)
    plot_profiles(profs, a.out / "profiles.png")
    write_manifest(
        a.out,
        kind="control-diagnostics",
        config={"trials": [str(t) for t in a.trials], "labels": a.labels, "episodes": a.episodes},
    )
    for lab, pr in profs.items():
        print(
            lab,
            "mse/dim",
            np.round(pr["imitation_mse_per_dim"], 3),
            "speed",
            round(pr["speed_imitator_mean"], 2),
            "expert speed",
            round(pr["speed_expert_undelayed_mean"], 2),
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

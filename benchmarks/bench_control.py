"""DIDA iteration speed, before and after issue 13 (Pendulum-v1, optionally one MuJoCo task).

Run: ``python benchmarks/bench_control.py [--seeds 3] [--mujoco HalfCheetah-v5] [--compile]``.
One torch thread (the box is shared); the pretrained zoo experts must be present.

- **Collection** (10,000 steps, imitator acting, β = 0): *before* is the former setting
  (10 envs in lock-step, the expert through SB3's ``model.predict``); *after* is the
  default now (50 envs on Pendulum, 10 on MuJoCo, the expert's actor called directly under
  ``inference_mode``).
- **Training** (4 passes over a 100k-row buffer of real DIDA data: one β = 1 iteration,
  then nine imitator iterations): *before* is the former loop (batch 64, lr 1e-3, one
  ``randint`` and one ``float(loss)`` per step); the others draw all indices at once and
  sum the loss as a tensor, at batch sizes 64-1024 with the learning rate scaled linearly,
  and optionally through ``torch.compile``. Each variant starts from the same weights;
  the imitation loss is the MSE on 10,000 held-out rows collected afterwards.

Prints a table with the ratios and writes them with the machine's facts to
``docs/results/bench/control.json``. Spreads over seeds are sample standard deviations
(ddof = 1).
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch
from scipy.stats import bootstrap
from timing import write_result

from fxdelay.control.dida import DIDA, DIDAConfig
from fxdelay.control.envs import TaskSpec
from fxdelay.control.experts import Expert, default_expert_spec, load_expert


def _slow_expert(expert: Expert) -> Expert:
    """The former expert path: SB3's ``model.predict`` on every batch."""
    model = expert.model
    return Expert(
        lambda o: model.predict(np.asarray(o, dtype=np.float32), deterministic=True)[0],
        training_steps=expert.training_steps,
        source=expert.source,
    )


def bench_collect(env_id: str, steps: int) -> dict[str, float]:
    expert = load_expert(env_id, default_expert_spec(env_id))
    task = TaskSpec(env_id, delay=5)
    out = {}
    for label, exp, n_envs in (
        ("before", _slow_expert(expert), 10),
        ("after", expert, DIDAConfig.for_task(env_id).n_envs),
    ):
        cfg = DIDAConfig.for_task(env_id, iterations=2, steps_per_iter=steps, n_envs=n_envs)
        algo = DIDA(task, exp, cfg, seed=0)
        algo.step()  # β = 1 iteration and a first fit, so the imitator acts sensibly
        algo.iteration = 1
        t = algo.collect(beta=0.0)
        out[f"{label}_steps_per_s"] = steps / t
        out[f"{label}_n_envs"] = n_envs
    out["ratio"] = out["after_steps_per_s"] / out["before_steps_per_s"]
    return out


def _old_loop(algo: DIDA, x: torch.Tensor, y: torch.Tensor, bs: int, n_steps: int) -> None:
    gen = torch.Generator().manual_seed(0)
    opt, pol = algo.optimizer, algo.policy
    for _ in range(n_steps):
        idx = torch.randint(len(x), (bs,), generator=gen)
        loss = algo.loss_fn(pol.raw(x[idx]), y[idx])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        float(loss.detach())


def _new_loop(algo: DIDA, x: torch.Tensor, y: torch.Tensor, bs: int, n_steps: int, step_fn) -> None:
    gen = torch.Generator().manual_seed(0)
    idx_all = torch.randint(len(x), (n_steps, bs), generator=gen)
    total = torch.zeros(())
    for k in range(n_steps):
        idx = idx_all[k]
        total += step_fn(x[idx], y[idx])
    float(total)


def _make_step(algo: DIDA):
    pol, opt, loss_fn = algo.policy, algo.optimizer, algo.loss_fn

    def step(xb: torch.Tensor, yb: torch.Tensor) -> torch.Tensor:
        loss = loss_fn(pol.raw(xb), yb)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        return loss.detach()

    return step


def bench_train(env_id: str, seed: int, use_compile: bool) -> dict[str, dict[str, float]]:
    """Seconds and held-out imitation MSE of each training variant on one seed's buffer."""
    expert = load_expert(env_id, default_expert_spec(env_id))
    cfg = DIDAConfig.for_task(env_id, iterations=11, steps_per_iter=10_000)
    algo = DIDA(TaskSpec(env_id, delay=5), expert, cfg, seed=seed)
    for _ in range(10):  # 1 expert iteration + 9 imitator iterations = 100k rows
        algo.collect(cfg.beta(algo.iteration))
        if algo.iteration == 0:
            algo.train()
        algo.iteration += 1
    start_state = copy.deepcopy(algo.policy.state_dict())
    x = algo.buffer.obs_t[: algo.buffer.size].clone()
    y = algo.policy.target(algo.buffer.labels_t[: algo.buffer.size]).clone()
    pos = algo.buffer.pos
    train_buffer = algo.buffer.state_dict()
    algo.collect(0.0)  # held-out rows from the same imitator
    xv = algo.buffer.obs_t[pos : pos + 10_000].clone()
    yv = algo.policy.target(algo.buffer.labels_t[pos : pos + 10_000]).clone()
    variants = [("before: batch 64, lr 1e-3, per-step loop", 64, 1e-3, "old")]
    variants += [
        (f"batch {b}, lr {lr:g}", b, lr, "new")
        for b, lr in ((64, 1e-3), (256, 4e-3), (512, 8e-3), (1024, 1.6e-2))
    ]
    if use_compile:
        variants.append(("batch 256, lr 4e-3, torch.compile", 256, 4e-3, "compile"))
    # what a DIDA iteration runs now: DIDA.train() itself (fused Adam, inputs standardised
    # once), on the same 100k rows and starting weights
    variants.append((f"now: DIDA.train() (batch {cfg.batch_size})", cfg.batch_size, None, "dida"))
    out = {}
    for label, bs, lr, mode in variants:
        algo.policy.load_state_dict(start_state)
        algo.optimizer = torch.optim.Adam(algo.policy.parameters(), lr=lr or cfg.learning_rate)
        n_steps = int(4 * len(x) / bs)
        pol = algo.policy
        pol.train()
        if mode == "dida":
            held_out = algo.buffer.state_dict()
            algo.buffer.load_state_dict(train_buffer)
            algo.optimizer = algo.make_optimizer(cfg.learning_rate)
            # the minibatch indices of the batch-256 variant (same generator, same draw),
            # so the two differ only in the optimiser kernel and where inputs are scaled
            algo.gen = torch.Generator().manual_seed(0)
            secs = algo.train()[1]
            algo.buffer.load_state_dict(held_out)
        else:
            t0 = time.perf_counter()
            if mode == "old":
                _old_loop(algo, x, y, bs, n_steps)
            else:
                step = _make_step(algo)
                compiled = torch.compile(step) if mode == "compile" else step
                _new_loop(algo, x, y, bs, n_steps, compiled)
            secs = time.perf_counter() - t0
        pol.eval()
        with torch.no_grad():
            mse = float(algo.loss_fn(pol.raw(xv), yv))
        out[label] = {"seconds": secs, "heldout_mse": mse, "adam_steps": n_steps}
    return out


def _ratio_interval(ratio: np.ndarray) -> tuple[float, float]:
    """95% bootstrap interval (over seeds) of the geometric-mean MSE ratio: the variant
    matches the baseline's loss where the interval holds 1."""
    logs = np.log(ratio)
    if len(logs) < 3 or np.ptp(logs) == 0:
        g = float(np.exp(logs.mean()))
        return g, g
    ci = bootstrap((logs,), np.mean, confidence_level=0.95, random_state=0).confidence_interval
    return float(np.exp(ci.low)), float(np.exp(ci.high))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--steps", type=int, default=10_000, help="collection steps measured")
    p.add_argument("--seeds", type=int, default=3, help="buffers (seeds) the training runs on")
    p.add_argument("--mujoco", default="", help="also measure collection on this MuJoCo task")
    p.add_argument("--compile", action="store_true", help="also time torch.compile (slow)")
    args = p.parse_args()
    torch.set_num_threads(1)
    envs = ["Pendulum-v1"] + ([args.mujoco] if args.mujoco else [])
    collect = {e: bench_collect(e, args.steps) for e in envs}
    print("collection, imitator acting (β = 0), 10,000 steps")
    for e, r in collect.items():
        print(
            f"  {e:16s} before {r['before_steps_per_s']:7.0f} st/s ({r['before_n_envs']} envs)"
            f"   after {r['after_steps_per_s']:7.0f} st/s ({r['after_n_envs']} envs)"
            f"   x{r['ratio']:.2f}"
        )
    runs = [bench_train("Pendulum-v1", s, args.compile) for s in range(args.seeds)]
    labels = list(runs[0])
    base = np.mean([r[labels[0]]["seconds"] for r in runs])
    base_mse = np.array([r[labels[0]]["heldout_mse"] for r in runs])
    print(f"training, 4 passes over 100k Pendulum rows ({args.seeds} seeds; mean ± std)")
    train = {}
    for label in labels:
        secs = np.array([r[label]["seconds"] for r in runs])
        mse = np.array([r[label]["heldout_mse"] for r in runs])
        ratio = mse / base_mse
        lo, hi = _ratio_interval(ratio)
        train[label] = {
            "seconds": secs.tolist(),
            "heldout_mse": mse.tolist(),
            "speedup": float(base / secs.mean()),
            "mse_ratio_vs_before": ratio.tolist(),
            "mse_ratio_geomean_ci95": [lo, hi],
        }
        print(
            f"  {label:42s} {secs.mean():5.2f} ± {secs.std(ddof=1):4.2f} s  x{base / secs.mean():4.1f}"
            f"   held-out MSE {mse.mean():.5f} ± {mse.std(ddof=1):.5f}"
            f" (ratio to before {ratio.mean():.2f} ± {ratio.std(ddof=1):.2f}, geometric mean"
            f" 95% CI [{lo:.2f}, {hi:.2f}])"
        )
    write_result("control", {"collect": collect, "train": train, "torch_threads": 1})


if __name__ == "__main__":
    main()

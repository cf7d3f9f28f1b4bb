"""Is DIDA's imitator the limit? Refit the last buffer of a finished DIDA run offline.

Run: ``python benchmarks/diag_control_imitator.py reports/scale/halfcheetah-dida/trials/HalfCheetah-v5-d5/dida/seed0``

Loads the run's checkpoint (its 100k-row buffer of augmented states and expert labels),
holds out a random 10 %, and fits imitators of several sizes from scratch for the same
number of Adam steps as DIDA spends in 4, and in 16, passes. If a wider network reaches a
much lower held-out MSE, the paper's [100,100,100,10] network (not the data) caps how
well DIDA imitates the expert. Prints one line per network; one torch thread.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import torch

from fxdelay.control.dida import DelayedPolicy, read_checkpoint
from fxdelay.control.envs import make_delayed_env
from fxdelay.control.experiments import load_trial


def main() -> None:
    torch.set_num_threads(1)
    folder = Path(sys.argv[1])
    spec = load_trial(folder).spec
    tensors = read_checkpoint(folder / "checkpoint.pt")["tensors"]
    x, y = tensors["buffer_obs"], tensors["buffer_labels"]
    gen = torch.Generator().manual_seed(0)
    perm = torch.randperm(len(x), generator=gen)
    n_val = len(x) // 10
    val, tr = perm[:n_val], perm[n_val:]
    space = make_delayed_env(spec.task).action_space
    cfg = spec.dida
    print(f"{spec.name}: {len(tr)} training rows, {n_val} held out")
    for arch in (cfg.net_arch, (256, 256, 256), (400, 300)):
        for passes in (4, 16):
            torch.manual_seed(0)
            pol = DelayedPolicy(x.shape[1], space, arch, cfg.activation)
            pol.fit_normalisation(x[tr], y[tr])
            opt = torch.optim.Adam(pol.parameters(), lr=cfg.learning_rate)
            yt = pol.target(y)
            steps = int(passes * len(tr) / cfg.batch_size)
            idx_all = torch.randint(len(tr), (steps, cfg.batch_size), generator=gen)
            t0 = time.perf_counter()
            for k in range(steps):
                i = tr[idx_all[k]]
                loss = torch.nn.functional.mse_loss(pol.raw(x[i]), yt[i])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            with torch.no_grad():
                tr_mse = float(torch.nn.functional.mse_loss(pol.raw(x[tr]), yt[tr]))
                va_mse = float(torch.nn.functional.mse_loss(pol.raw(x[val]), yt[val]))
            print(
                f"  net {list(arch)!s:18s} {passes:2d} passes: train MSE {tr_mse:.4f}, "
                f"held-out MSE {va_mse:.4f} ({time.perf_counter() - t0:.0f}s)"
            )


if __name__ == "__main__":
    main()

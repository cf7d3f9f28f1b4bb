"""DIDA for control: DAgger-style imitation of an undelayed expert from the augmented state.

Each iteration runs the *delayed* sampling policy in the true process — the expert's action
on the current state where β says so, else the imitator's action on the augmented state —
records (augmented state, expert action on the true current state) pairs in a ring buffer
that keeps the last ``buffer_iterations`` iterations, fits the feed-forward imitator on
minibatches drawn by index, and scores the new policy. Defaults are the paper's (docs/design.md §4).
"""

from __future__ import annotations

import glob
import json
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import torch
from gymnasium import spaces
from torch import nn

from fxdelay.common.checkpoint import Checkpoint
from fxdelay.common.errors import ConfigError, ModelError
from fxdelay.common.integrity import DamagedFileError, UnsafeFileError
from fxdelay.common.manifest import to_jsonable
from fxdelay.control.envs import (
    TaskSpec,
    eval_seed,
    evaluate,
    is_mujoco,
    make_delayed_env,
    train_seed,
)
from fxdelay.control.experts import Expert
from fxdelay.control.imitation import IMITATIONS, Imitation, make_imitation, mlp
from fxdelay.control.wrappers import DelayWrapper

PENDULUM_ARCH = (100, 100, 10)
MUJOCO_ARCH = (100, 100, 100, 10)

#: Minibatch and learning rate of the fast training step: 4x the paper's batch of 64 with
#: the learning rate scaled linearly (1e-3 -> 4e-3). Measured on 100k Pendulum rows, 4
#: passes: 3.3x faster and a held-out imitation MSE no worse than batch 64 (see
#: benchmarks/bench_control.py and docs/control.md); batches of 512+ trained worse.
FAST_BATCH, FAST_LR = 256, 4e-3

#: The imitation step per task family where the default is not the paper's MSE (the one
#: place :meth:`DIDAConfig.for_task` reads it). A variant enters only when it beats the
#: paper's DIDA beyond noise on that task at the budget of the main runs (500k own steps on
#: MuJoCo) and shows no loss on Pendulum, Swimmer and Reacher (issue 22's rule; the
#: evidence is docs/control.md's variants block). None does yet: belief (c), the best
#: variant, beat it beyond noise at 200k but not at 500k, so every task runs the paper's
#: DIDA unless ``--loss`` names a variant.
TASK_LOSS: dict[str, str] = {}


@dataclass(frozen=True)
class DIDAConfig:
    """DIDA hyper-parameters (frozen and validated, like ``fxdelay.learning.DIDAConfig``).

    :meth:`for_task` fills the task-dependent paper values (iterations, network).

    :param iterations: DAgger iterations (paper: Pendulum 245, MuJoCo 400).
    :param steps_per_iter: transitions collected per iteration (paper: 10,000).
    :param buffer_iterations: iterations the ring buffer keeps (paper: 10).
    :param net_arch: hidden layers of the imitator (paper: [100,100,10] / [100,100,100,10]).
    :param learning_rate: Adam's step size (paper: 1e-3 with batches of 64).
    :param batch_size: minibatch rows (paper: 64; default 256 with lr x4, measured as fast
        and as good, see :data:`FAST_BATCH`).
    :param epochs: passes over the buffer's content per iteration (gradient steps =
        ``epochs * buffer size / batch_size``); the paper does not fix it. 4 passes let
        Pendulum reach the expert in ~8 iterations of 5,000 steps; 1 pass learned far slower.
    :param betas: β per iteration; iterations past the list use its last value (paper: 1, 0).
    :param n_envs: environments stepped in lock-step, so expert and imitator act in batches
        (more envs amortise each network call over more steps).
    :param eval_episodes: test episodes per score (on held-out reset seeds).
    :param eval_every: score every this many iterations (and always the last one).
    :param loss: the imitation step, a name of :data:`fxdelay.control.imitation.IMITATIONS`
        (``None``: ``"mse"``, ``"cross_entropy"`` on Discrete actions, the paper's;
        :meth:`for_task` sets :data:`TASK_LOSS`'s choice); the variants ``"critic"``,
        ``"gaussian"``, ``"belief"`` and ``"rollout"`` are described there.
    :param loss_weight: the variant's weight (critic term, KL scale, belief MSE; ``None``:
        the variant's default).
    :param fit: ``"sgd"`` (Adam on minibatches, the paper's) or ``"lstsq"`` (the exact MSE
        minimiser, for a linear policy — ``net_arch=()`` — on unbounded Box actions; used by
        the exact-answer check, where collinear features make SGD slow to converge).
    """

    iterations: int = 245
    steps_per_iter: int = 10_000
    buffer_iterations: int = 10
    net_arch: tuple[int, ...] = PENDULUM_ARCH
    activation: Literal["relu", "tanh"] = "relu"
    learning_rate: float = FAST_LR
    batch_size: int = FAST_BATCH
    epochs: float = 4.0
    betas: tuple[float, ...] = (1.0, 0.0)
    n_envs: int = 50
    eval_episodes: int = 10
    eval_every: int = 1
    loss: str | None = None
    loss_weight: float | None = None
    fit: Literal["sgd", "lstsq"] = "sgd"

    def __post_init__(self) -> None:
        object.__setattr__(self, "net_arch", tuple(int(h) for h in self.net_arch))
        object.__setattr__(self, "betas", tuple(float(b) for b in self.betas))
        for name in (
            "iterations",
            "steps_per_iter",
            "buffer_iterations",
            "batch_size",
            "n_envs",
            "eval_episodes",
            "eval_every",
        ):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"DIDA {name} must be >= 1, got {getattr(self, name)}")
        if self.eval_episodes > 100:
            raise ConfigError("DIDA eval_episodes must be <= 100 (test seeds are 100 apart)")
        if not self.learning_rate > 0 or not self.epochs > 0:
            raise ConfigError("DIDA learning_rate and epochs must be > 0")
        if self.activation not in ("relu", "tanh"):
            raise ConfigError(f"activation must be relu or tanh, got {self.activation!r}")
        if self.loss is not None and self.loss not in IMITATIONS:
            raise ConfigError(
                f"unknown DIDA loss {self.loss!r}; choose from {', '.join(IMITATIONS)}"
            )
        if self.loss_weight is not None and not self.loss_weight >= 0:
            raise ConfigError(f"DIDA loss_weight must be >= 0, got {self.loss_weight}")
        if self.fit not in ("sgd", "lstsq"):
            raise ConfigError(f"fit must be sgd or lstsq, got {self.fit!r}")
        if self.fit == "lstsq" and self.net_arch:
            raise ConfigError("fit='lstsq' needs a linear policy (net_arch=())")
        if not self.betas or any(not 0.0 <= b <= 1.0 for b in self.betas):
            raise ConfigError("betas must be a non-empty list of values in [0, 1]")

    @classmethod
    def for_task(cls, env_id: str, **changes: Any) -> DIDAConfig:
        """The paper's values for ``env_id`` (iterations, network), the task's imitation
        step from :data:`TASK_LOSS` (else the paper's), then ``changes``.

        ``None`` values in ``changes`` are ignored, so optional CLI options pass straight in.
        """
        base: dict[str, Any] = {
            "iterations": 400 if is_mujoco(env_id) else 245,
            "net_arch": MUJOCO_ARCH if is_mujoco(env_id) else PENDULUM_ARCH,
            "n_envs": 10 if is_mujoco(env_id) else 50,
            "loss": TASK_LOSS.get(env_id.split("-v")[0]),
        }
        base.update({k: v for k, v in changes.items() if v is not None})
        return cls(**base)

    def beta(self, iteration: int) -> float:
        return self.betas[min(iteration, len(self.betas) - 1)]


class DelayedPolicy(nn.Module):
    """Feed-forward imitator on the flat augmented state.

    Inputs are standardised with statistics fixed from the first iteration's data. Bounded
    Box actions come out of a ``tanh`` mapped onto the bounds; unbounded ones are linear in
    standardised target units; Discrete actions are logits.
    """

    # registered buffers (saved with the weights), declared so that they type as tensors
    in_mean: torch.Tensor
    in_std: torch.Tensor
    out_mean: torch.Tensor
    out_scale: torch.Tensor

    def __init__(
        self,
        obs_dim: int,
        action_space: spaces.Space,
        net_arch: tuple[int, ...],
        activation: str = "relu",
        net: nn.Module | None = None,
    ) -> None:
        """``net`` (from the imitation step, :mod:`fxdelay.control.imitation`) maps the
        standardised input to the action's ``out_dim`` outputs, then any extra outputs;
        default: the plain MLP of ``net_arch``."""
        super().__init__()
        self.action_space = action_space
        self.discrete = isinstance(action_space, spaces.Discrete)
        self.bounded = isinstance(action_space, spaces.Box) and bool(
            np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))
        )
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise ConfigError(f"unsupported action space {type(action_space).__name__}")
        # Discrete: one logit per action; Box: one output per action dimension
        out_dim = spaces.flatdim(action_space)
        self.out_dim = out_dim
        self.net = net if net is not None else mlp(obs_dim, net_arch, out_dim, activation)
        self._extra_out = False
        self.register_buffer("in_mean", torch.zeros(obs_dim))
        self.register_buffer("in_std", torch.ones(obs_dim))
        self.register_buffer("out_mean", torch.zeros(out_dim))
        self.register_buffer("out_scale", torch.ones(out_dim))
        if self.bounded:
            assert isinstance(action_space, spaces.Box)
            low = torch.as_tensor(action_space.low, dtype=torch.float32).reshape(-1)
            high = torch.as_tensor(action_space.high, dtype=torch.float32).reshape(-1)
            self.out_mean.copy_((high + low) / 2)
            self.out_scale.copy_((high - low) / 2)

    def fit_normalisation(self, x: torch.Tensor, y: torch.Tensor) -> None:
        """Fix the input (and, for unbounded actions, output) scaling from a first batch of data."""
        self.in_mean.copy_(x.mean(0))
        self.in_std.copy_(x.std(0).clamp_min(1e-6))
        if not self.discrete and not self.bounded:
            self.out_mean.copy_(y.mean(0))
            self.out_scale.copy_(y.std(0).clamp_min(1e-6))

    def standardise(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.in_mean) / self.in_std

    def standardise_state(self, s: torch.Tensor) -> torch.Tensor:
        """True states (last axis: the state's size) in the units of the augmented state's
        first block, the delayed state: the same distribution, so the same scaling (the
        targets of the belief-type imitation steps and their diagnostics)."""
        d = s.shape[-1]
        return (s - self.in_mean[:d]) / self.in_std[:d]

    def raw_standardised(self, z: torch.Tensor) -> torch.Tensor:
        """:meth:`raw` on inputs already standardised (training standardises the buffer
        once per iteration instead of once per minibatch)."""
        h = self.net(z)
        if self._extra_out:
            h = h[..., : self.out_dim]
        return torch.tanh(h) if self.bounded else h

    def raw(self, x: torch.Tensor) -> torch.Tensor:
        """Network output in training units: logits, tanh in [-1, 1], or standardised values."""
        return self.raw_standardised(self.standardise(x))

    def target(self, y: torch.Tensor) -> torch.Tensor:
        """Expert labels in training units (class indices for Discrete)."""
        if self.discrete:
            return y.reshape(-1).long()
        return (y - self.out_mean) / self.out_scale

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.raw(x)
        if self.discrete:
            return out.argmax(-1)
        return out * self.out_scale + self.out_mean

    def predict_batch(self, obs: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            a = self(torch.as_tensor(np.asarray(obs), dtype=torch.float32)).numpy()
        if self.discrete:
            return a.astype(np.int64)
        return a.reshape(len(a), *(self.action_space.shape or ()))


class RingBuffer:
    """Preallocated (augmented state, expert label) storage keeping the newest ``capacity`` rows.

    Minibatches gather rows by index from tensors that share memory with the arrays, so no
    step ever copies the buffer.
    """

    def __init__(self, capacity: int, obs_dim: int, label_dim: int) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, obs_dim), dtype=np.float32)
        self.labels = np.zeros((self.capacity, label_dim), dtype=np.float32)
        self.obs_t = torch.from_numpy(self.obs)
        self.labels_t = torch.from_numpy(self.labels)
        self.pos = 0
        self.size = 0

    def add(self, obs: np.ndarray, labels: np.ndarray) -> None:
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.labels[idx] = labels.reshape(n, -1)
        self.pos = int((self.pos + n) % self.capacity)
        self.size = min(self.size + n, self.capacity)

    def sample(self, batch_size: int, gen: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.randint(self.size, (batch_size,), generator=gen)
        return self.obs_t[idx], self.labels_t[idx]

    def state_dict(self) -> dict[str, Any]:
        """The filled rows and the write position (enough to rebuild the buffer exactly)."""
        return {
            "obs": self.obs[: self.size].copy(),
            "labels": self.labels[: self.size].copy(),
            "pos": self.pos,
            "size": self.size,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        if n > self.capacity or state["obs"].shape[1:] != self.obs.shape[1:]:
            raise ModelError("checkpoint buffer does not match this run's buffer shape")
        self.obs[:n] = state["obs"]
        self.labels[:n] = state["labels"]
        self.pos, self.size = int(state["pos"]), n


@dataclass(frozen=True)
class IterationResult:
    """One DIDA iteration. ``score`` is None on iterations that were not tested
    (``eval_every`` > 1)."""

    iteration: int
    beta: float
    env_steps: int
    score: float | None
    scores: tuple[float, ...]
    train_loss: float
    collect_seconds: float
    train_seconds: float
    eval_seconds: float


@dataclass(frozen=True)
class DIDAResult:
    """The curve of one DIDA run: one :class:`IterationResult` per iteration."""

    history: tuple[IterationResult, ...] = ()

    @property
    def tested(self) -> tuple[IterationResult, ...]:
        return tuple(h for h in self.history if h.score is not None)

    @property
    def final_score(self) -> float:
        return float(self.tested[-1].score)  # type: ignore[arg-type]

    @property
    def best_score(self) -> float:
        return max(float(h.score) for h in self.tested)  # type: ignore[arg-type]


CHECKPOINT_VERSION = 2


def read_checkpoint(path: Path) -> dict[str, Any]:
    """A control DIDA checkpoint (:meth:`DIDA.save_checkpoint`) as ``{"identity", "state",
    "tensors"}``, the tensors file checked against the SHA-256 in the index first.

    Nothing in it is unpickled: the index is JSON, the tensors load with
    ``torch.load(weights_only=True)``. A pickled checkpoint of an older fxdelay, or a
    crafted one, raises :class:`~fxdelay.common.integrity.UnsafeFileError` naming the
    file; a damaged one :class:`~fxdelay.common.integrity.DamagedFileError`.
    """
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as exc:
        raise DamagedFileError(path, f"unreadable: {exc.strerror or exc}") from None
    if head.startswith((b"PK\x03\x04", b"\x80")):  # a torch zip or a raw pickle
        raise UnsafeFileError(
            path,
            "a pickled checkpoint, from an older fxdelay or crafted: never unpickled; "
            "delete it to start this run over",
        )
    ckpt = Checkpoint(path.parent, {"identity": None}, index=path.name)
    saved = ckpt.read_any()
    name = saved.state.get("tensors") if saved is not None else None
    if saved is None or not isinstance(name, str):
        raise ModelError(f"{path} is not a DIDA checkpoint this fxdelay wrote; delete it")
    tensors_path = ckpt.path(name)
    if name not in ckpt.files:
        raise DamagedFileError(tensors_path, "not listed in the checkpoint's index")
    try:
        tensors = torch.load(tensors_path, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError:
        raise UnsafeFileError(
            tensors_path, "it holds objects only pickle could rebuild: never unpickled"
        ) from None
    except Exception as exc:  # a truncated or foreign file
        raise DamagedFileError(tensors_path, f"torch cannot read it ({exc})"[:200]) from None
    return {"identity": saved.identity["identity"], "state": saved.state, "tensors": tensors}


class DIDA:
    """DIDA on one delayed control task.

    :param task: the delayed task (env id, delay, episode length, optional noise).
    :param expert: the undelayed expert (labels and β-sampling on the true current state).
    :param config: hyper-parameters (:class:`DIDAConfig`; default: the paper's for the task).
    :param seed: the run's seed (weights, minibatches, β draws, training and test resets).

    Every iteration starts its envs from fresh resets seeded by (seed, iteration, env), so
    an iteration depends only on the state saved at the end of the previous one: policy,
    optimiser, buffer and the two RNGs. That is what :meth:`learn` checkpoints, and why a
    resumed run reproduces the uninterrupted curve exactly.
    """

    def __init__(
        self,
        task: TaskSpec,
        expert: Expert,
        config: DIDAConfig | None = None,
        *,
        seed: int = 0,
    ) -> None:
        self.task = task
        self.expert = expert
        self.config = config or DIDAConfig.for_task(task.env_id)
        self.seed = int(seed)
        cfg = self.config
        torch.manual_seed(self.seed)
        self.envs: list[DelayWrapper] = [make_delayed_env(task) for _ in range(cfg.n_envs)]
        probe = self.envs[0]
        obs_space = probe.observation_space
        assert isinstance(obs_space, spaces.Box)
        self.obs_dim = spaces.flatdim(obs_space)
        action_space = probe.action_space
        discrete = isinstance(action_space, spaces.Discrete)
        self.imitation: Imitation = make_imitation(
            cfg.loss or ("cross_entropy" if discrete else "mse"),
            expert,
            spaces.flatdim(probe.env.observation_space),
            action_space,
            cfg.loss_weight,
        )
        self.loss_fn: nn.Module = self.imitation.loss_fn  # the plain loss (MSE / CE)
        out_dim = spaces.flatdim(action_space)  # Discrete: one logit per action
        net = self.imitation.build_net(self.obs_dim, out_dim, cfg.net_arch, cfg.activation)
        self.policy = DelayedPolicy(
            self.obs_dim, action_space, cfg.net_arch, cfg.activation, net=net
        )
        self.policy._extra_out = self.imitation.extra_out > 0
        self.policy.eval()
        self.optimizer = self.make_optimizer(cfg.learning_rate)
        #: label columns of the expert's action; the imitation's extras follow them
        self.label_dim = 1 if discrete else spaces.flatdim(action_space)
        self.buffer = RingBuffer(
            cfg.buffer_iterations * cfg.steps_per_iter,
            self.obs_dim,
            self.label_dim + self.imitation.extra_dim,
        )
        self.rng = np.random.default_rng(self.seed)
        self.gen = torch.Generator().manual_seed(self.seed)
        self.env_steps = 0
        self.iteration = 0  # iterations completed
        self.history: list[IterationResult] = []
        self._normalised = False
        self._obs = np.zeros((cfg.n_envs, self.obs_dim), dtype=np.float32)
        self._true: np.ndarray | None = None

    def make_optimizer(self, lr: float) -> torch.optim.Optimizer:
        """Adam over the policy's weights. The fused kernel updates every tensor in one
        call: the networks here are small, so an Adam step is mostly fixed per-tensor
        cost, and fusing it cuts a 4-pass Pendulum fit by about a fifth
        (benchmarks/bench_control.py)."""
        return torch.optim.Adam(self.policy.parameters(), lr=lr, fused=True)

    # ------------------------------------------------------------------ stages
    def collect(self, beta: float) -> float:
        """Run the β-mixed delayed sampling policy for ``steps_per_iter`` steps; returns seconds.

        All ``n_envs`` envs are reset at the start (seeds from :func:`train_seed`), then
        stepped in lock-step: one batched expert call labels every env's true state, one
        batched imitator call (skipped when β = 1) gives the actions.
        """
        cfg = self.config
        t0 = time.perf_counter()
        n, collected = cfg.n_envs, 0
        resets = 0

        def reset(i: int) -> np.ndarray:
            nonlocal resets
            o, info = self.envs[i].reset(seed=train_seed(self.seed, self.iteration, resets))
            resets += 1
            self._obs[i] = o
            return np.asarray(info["undelayed_obs"])

        true = np.stack([reset(i) for i in range(n)])
        shape1 = None
        while collected < cfg.steps_per_iter:
            take = min(n, cfg.steps_per_iter - collected)
            labels = np.asarray(self.expert.predict_batch(true))
            if beta >= 1.0:
                actions = labels
            else:
                actions = self.policy.predict_batch(self._obs)
                if beta > 0.0:
                    shape1 = shape1 or (-1, *([1] * (actions.ndim - 1)))
                    use_expert = self.rng.random(n) < beta
                    actions = np.where(use_expert.reshape(shape1), labels, actions)
            extras = self.imitation.extras(true[:take], self.envs[:take])
            if extras is None:
                self.buffer.add(self._obs[:take], labels[:take])
            else:
                rows = np.concatenate([labels[:take].reshape(take, -1), extras], axis=1)
                self.buffer.add(self._obs[:take], rows)
            collected += take
            for i in range(take):
                o, _, term, trunc, info = self.envs[i].step(actions[i])
                if term or trunc:
                    true[i] = reset(i)
                else:
                    self._obs[i] = o
                    true[i] = info["undelayed_obs"]
            self.env_steps += take
        return time.perf_counter() - t0

    def train(self) -> tuple[float, float]:
        """Gradient steps on minibatches of the buffer; returns (mean loss, seconds).

        The minibatch indices of the whole iteration are drawn in one call, the buffer is
        standardised once, and the loss is summed as a tensor, so each (fused) Adam step
        costs one gather, one forward/backward and no Python-side float conversion.
        """
        cfg = self.config
        t0 = time.perf_counter()
        if not self._normalised:
            n = self.buffer.size
            self.policy.fit_normalisation(
                self.buffer.obs_t[:n], self.buffer.labels_t[:n, : self.label_dim]
            )
            self._normalised = True
        if cfg.fit == "lstsq":
            return self._fit_lstsq(), time.perf_counter() - t0
        size = self.buffer.size
        n_steps = max(1, int(cfg.epochs * size / cfg.batch_size))
        z_all = self.policy.standardise(self.buffer.obs_t[:size])
        y_all = self.policy.target(self.buffer.labels_t[:size, : self.label_dim])
        e_all = self.buffer.labels_t[:size, self.label_dim :]
        idx_all = torch.randint(size, (n_steps, cfg.batch_size), generator=self.gen)
        self.policy.train()
        total = torch.zeros(())
        policy, loss_of, opt = self.policy, self.imitation.loss, self.optimizer
        for k in range(n_steps):
            idx = idx_all[k]
            loss = loss_of(policy, z_all[idx], y_all[idx], e_all[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.detach()
        self.policy.eval()
        return float(total) / n_steps, time.perf_counter() - t0

    def _fit_lstsq(self) -> float:
        """Solve the least-squares problem on the whole buffer and load it into the linear layer."""
        pol = self.policy
        if pol.discrete or pol.bounded:
            raise ConfigError("fit='lstsq' needs an unbounded Box action space")
        n = self.buffer.size
        x = (self.buffer.obs_t[:n].double() - pol.in_mean.double()) / pol.in_std.double()
        y = pol.target(self.buffer.labels_t[:n, : self.label_dim]).double()
        a = torch.cat([x, torch.ones(n, 1, dtype=torch.float64)], dim=1)
        w = torch.linalg.lstsq(a, y).solution
        if not isinstance(pol.net, nn.Sequential) or not isinstance(pol.net[-1], nn.Linear):
            raise ConfigError("fit='lstsq' needs the plain MLP imitator (loss 'mse')")
        layer = pol.net[-1]
        with torch.no_grad():
            layer.weight.copy_(w[:-1].T.float())
            layer.bias.copy_(w[-1].float())
        return float(((a @ w - y) ** 2).mean())

    def evaluate(self) -> list[float]:
        """Test returns of the current policy on the run's held-out test seeds."""
        return evaluate(
            lambda: make_delayed_env(self.task),
            self.policy.predict_batch,
            n_episodes=self.config.eval_episodes,
            seed=eval_seed(self.seed),
        )

    def step(self) -> IterationResult:
        """One whole iteration: collect, train, and (when due) test."""
        cfg = self.config
        it = self.iteration
        beta = cfg.beta(it)
        t_collect = self.collect(beta)
        loss, t_train = self.train()
        self.iteration += 1
        scores: list[float] = []
        t0 = time.perf_counter()
        if self.iteration % cfg.eval_every == 0 or self.iteration == cfg.iterations:
            scores = self.evaluate()
        res = IterationResult(
            iteration=self.iteration,
            beta=beta,
            env_steps=self.env_steps,
            score=float(np.mean(scores)) if scores else None,
            scores=tuple(float(v) for v in scores),
            train_loss=loss,
            collect_seconds=t_collect,
            train_seconds=t_train,
            eval_seconds=time.perf_counter() - t0,
        )
        self.history.append(res)
        return res

    def learn(
        self,
        callback: Callable[[IterationResult], Any] | None = None,
        *,
        checkpoint: Path | None = None,
    ) -> DIDAResult:
        """Run the remaining iterations; ``callback`` sees each iteration as it is scored.

        With ``checkpoint``, a run found there is resumed first, and the state is saved
        there after every iteration (atomically), so a killed run loses at most one
        iteration and, rerun, ends with the same curve as an uninterrupted one.
        """
        if checkpoint is not None and checkpoint.exists():
            self.load_checkpoint(checkpoint)
        while self.iteration < self.config.iterations:
            res = self.step()
            if checkpoint is not None:
                self.save_checkpoint(checkpoint)
            if callback is not None:
                callback(res)
        return DIDAResult(tuple(self.history))

    # ------------------------------------------------------------------ state
    def _identity(self) -> dict[str, Any]:
        """What a checkpoint must match to be resumed. ``iterations`` is left out: the
        state after iteration k does not depend on how many follow, so a finished run can
        be extended by resuming it with more iterations."""
        config = to_jsonable(self.config)
        config.pop("iterations")
        return {"task": to_jsonable(self.task), "config": config, "seed": self.seed}

    def state_dict(self) -> dict[str, Any]:
        """Everything the next iteration depends on, plus the curve so far, in two parts:
        ``"tensors"`` (weights, optimiser, buffer rows, torch generator: a torch file that
        loads with ``weights_only=True``) and ``"state"`` (plain JSON: the counters, the
        numpy generator's state, the curve)."""
        buf = self.buffer.state_dict()
        tensors = {
            "policy": self.policy.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "buffer_obs": torch.from_numpy(buf["obs"]),
            "buffer_labels": torch.from_numpy(buf["labels"]),
            "torch_gen": self.gen.get_state(),
        }
        state = {
            "version": CHECKPOINT_VERSION,
            "iteration": self.iteration,
            "env_steps": self.env_steps,
            "normalised": self._normalised,
            "buffer_pos": buf["pos"],
            "buffer_size": buf["size"],
            "numpy_rng": self.rng.bit_generator.state,
            "history": [to_jsonable(h) for h in self.history],
        }
        return {"identity": self._identity(), "state": state, "tensors": tensors}

    def load_state_dict(self, saved: dict[str, Any]) -> None:
        state, tensors = saved["state"], saved["tensors"]
        if state.get("version") != CHECKPOINT_VERSION:
            raise ModelError("checkpoint was written by another version of fxdelay; delete it")
        identity = dict(saved["identity"])
        identity["config"] = {k: v for k, v in identity["config"].items() if k != "iterations"}
        if json.dumps(to_jsonable(identity), sort_keys=True) != json.dumps(
            to_jsonable(self._identity()), sort_keys=True
        ):
            raise ModelError(
                "checkpoint belongs to a different task, config or seed; delete it or change "
                "the output folder"
            )
        if int(state["iteration"]) > self.config.iterations:
            raise ModelError(
                f"checkpoint is at iteration {state['iteration']}, past this run's "
                f"{self.config.iterations} iterations"
            )
        self.iteration = int(state["iteration"])
        self.env_steps = int(state["env_steps"])
        self._normalised = bool(state["normalised"])
        self.policy.load_state_dict(tensors["policy"])
        self.optimizer.load_state_dict(tensors["optimizer"])
        self.buffer.load_state_dict(
            {
                "obs": tensors["buffer_obs"].numpy(),
                "labels": tensors["buffer_labels"].numpy(),
                "pos": state["buffer_pos"],
                "size": state["buffer_size"],
            }
        )
        self.rng.bit_generator.state = state["numpy_rng"]
        self.gen.set_state(tensors["torch_gen"])
        self.history = [
            IterationResult(**{**h, "scores": tuple(h["scores"])}) for h in state["history"]
        ]

    def save_checkpoint(self, path: Path) -> None:
        """Save :meth:`state_dict` through :class:`fxdelay.common.checkpoint.Checkpoint`:
        the tensors in ``<stem>.it<k><suffix>`` beside ``path``, then ``path`` itself, the
        JSON index naming that file with its SHA-256 (written last, atomically), then the
        previous iteration's tensors are deleted. A kill at any instant leaves a whole
        checkpoint."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        saved = self.state_dict()
        ckpt = self._checkpoint(path)
        suffix = path.suffix or ".pt"
        name = f"{path.stem}.it{self.iteration:04d}{suffix}"
        tmp = ckpt.path(f".{name}.tmp")
        torch.save(saved["tensors"], tmp)
        os.replace(tmp, ckpt.path(name))
        old = [
            p for p in path.parent.glob(f"{glob.escape(path.stem)}.it*{suffix}") if p.name != name
        ]
        ckpt.commit({**saved["state"], "tensors": name}, written=[name])
        for p in old:  # only once the index names the new file
            p.unlink(missing_ok=True)

    def load_checkpoint(self, path: Path) -> None:
        """Resume from the checkpoint at ``path`` (:func:`read_checkpoint`: nothing in it
        is unpickled)."""
        saved = read_checkpoint(path)
        try:
            self.load_state_dict(saved)
        except (KeyError, TypeError, ValueError, AttributeError, RuntimeError) as exc:
            raise DamagedFileError(path, f"its state is malformed ({exc})"[:200]) from None

    def _checkpoint(self, path: Path) -> Checkpoint:
        return Checkpoint(path.parent, {"identity": self._identity()}, index=path.name)

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.policy.state_dict(), path)

"""DIDA's imitation step as a seam: what the buffer keeps beside the expert's action, which
network maps the augmented state to an action, and the loss that fits it.

The paper's DIDA regresses the expert's action with an MSE (``"mse"``; cross-entropy for
Discrete actions). A regression on the expert's *action* averages over what the delayed
agent cannot know about the true current state; on tasks with saturated torques
(HalfCheetah) that shrinks the actions. The variants here change only that step:

- ``"critic"``: MSE plus ``-weight * Q_E(s_t, pi(x)) / mean|Q_E|`` with the expert's own SAC
  critic at the *true* state (TD3+BC's normalisation, its alpha 2.5 as the default weight):
  the imitator maximises the expected expert value of its action under the states
  consistent with ``x`` instead of averaging the expert's actions (AD-SAC / BPQL).
- ``"gaussian"``: match the expert's SAC Gaussian (pre-tanh mean and std) with a KL
  ``KL(N_E || N_pi)`` per action dimension; the imitator grows a log-std head, its action
  is ``tanh`` of its mean as for SAC. The mean is fitted in pre-tanh units, where averaging
  over uncertain states shrinks saturated torques less than averaging in action units.
- ``"belief"``: an auxiliary belief network predicts the true current state ``s_t`` from
  ``x`` (MSE in the delayed state's standardised units, ``weight`` times), and the
  imitator acts on ``x`` and that prediction (VDPO's auxiliary reconstruction).
- ``"rollout"``: the belief as a learned one-step model rolled along the pending actions:
  from the delayed state ``s_{t-d}`` it predicts ``s_{t-d+1}, ..., s_t`` one step at a
  time, each step the same network of (state, pending action), and every intermediate
  prediction is fitted to the true intermediate state (VDPO's multi-step reconstruction);
  the actor reads ``x`` and the last prediction. The MuJoCo tasks are deterministic given
  the observed state, so ``x`` determines ``s_t``: what the imitator "averages over" is
  its own error in composing ``d`` steps of dynamics with the expert, and a shared
  one-step model has an easier function to learn and ``d`` times the supervision.

Each variant is one :class:`Imitation` subclass plus one line in :data:`IMITATIONS`, the
one registry of loss names (``DIDAConfig.loss``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces
from torch import nn
from torch.nn import functional as F

from fxdelay.common.errors import ConfigError
from fxdelay.control.wrappers import DelayWrapper

#: SB3's clipping of SAC's log-std (``stable_baselines3.sac.policies``).
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


def mlp(width: int, net_arch: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
    """Linear layers of ``net_arch`` with ``activation`` between them, then a linear output."""
    act: type[nn.Module] = nn.ReLU if activation == "relu" else nn.Tanh
    layers: list[nn.Module] = []
    for h in net_arch:
        layers += [nn.Linear(width, h), act()]
        width = h
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def _sb3_model(expert: Any, what: str, attr: str) -> Any:
    model = getattr(expert, "model", None)
    if model is None or not hasattr(model, attr):
        raise ConfigError(f"DIDA loss {what!r} needs an SB3 SAC expert with a {attr}")
    return model


class Imitation:
    """The plain imitation step: ``loss_fn(imitator output, expert label)``.

    :param expert: the undelayed expert (a variant may read its critic or its Gaussian).
    :param state_dim: size of the true state (the first block of the flat augmented state).
    :param action_space: the task's action space.
    :param weight: the variant's weight (``None``: its :attr:`default_weight`).
    """

    name: ClassVar[str] = "mse"
    default_weight: ClassVar[float] = 0.0
    #: label columns stored per row beside the expert's action (see :meth:`extras`)
    extra_dim: int = 0
    #: network outputs beside the action's (a log-std head, a state prediction)
    extra_out: int = 0
    #: store the true current state beside the label (``extra_dim`` = its size)
    stores_true_state: ClassVar[bool] = False

    def __init__(
        self,
        expert: Any,
        state_dim: int,
        action_space: spaces.Space,
        weight: float | None = None,
        *,
        discrete: bool = False,
    ) -> None:
        self.expert = expert
        self.state_dim = int(state_dim)
        self.action_space = action_space
        self.weight = float(self.default_weight if weight is None else weight)
        self.discrete = discrete
        self.loss_fn: nn.Module = nn.CrossEntropyLoss() if discrete else nn.MSELoss()
        if type(self) is not Imitation and not isinstance(action_space, spaces.Box):
            raise ConfigError(f"DIDA loss {self.name!r} needs a Box action space")
        if self.stores_true_state:
            self.extra_dim = self.state_dim

    def extras(
        self, true_states: np.ndarray, envs: Sequence[DelayWrapper] = ()
    ) -> np.ndarray | None:
        """Extra label columns for a batch of true current states (None: nothing extra).

        ``envs`` are the delayed environments the rows came from, in the same order, read
        at collection time only (never when the policy acts)."""
        if not self.stores_true_state:
            return None
        return np.asarray(true_states, dtype=np.float32).reshape(len(true_states), -1)

    def build_net(
        self, in_dim: int, out_dim: int, net_arch: tuple[int, ...], activation: str
    ) -> nn.Module:
        """The network from the standardised augmented state to ``out_dim + extra_out``."""
        return mlp(in_dim, net_arch, out_dim + self.extra_out, activation)

    def loss(
        self, policy: Any, z: torch.Tensor, y: torch.Tensor, extra: torch.Tensor
    ) -> torch.Tensor:
        """Minibatch loss: ``z`` standardised inputs, ``y`` labels in training units,
        ``extra`` the stored extra columns of the same rows."""
        return self.loss_fn(policy.raw_standardised(z), y)


class CriticImitation(Imitation):
    """MSE minus the expert critic's normalised value of the imitator's action at ``s_t``."""

    name = "critic"
    default_weight = 2.5
    stores_true_state = True

    def __init__(self, expert: Any, state_dim: int, action_space: spaces.Space, *a, **k) -> None:
        super().__init__(expert, state_dim, action_space, *a, **k)
        self.critic = _sb3_model(expert, self.name, "critic").critic
        for p in self.critic.parameters():
            p.requires_grad_(False)

    def q_value(self, states: torch.Tensor, scaled_actions: torch.Tensor) -> torch.Tensor:
        """The smaller of SAC's twin critics (as SAC's own actor loss uses), actions in
        [-1, 1] (SB3's scaled units: the imitator's tanh output)."""
        return torch.min(torch.cat(self.critic(states, scaled_actions), dim=1), dim=1).values

    def loss(self, policy, z, y, extra):  # noqa: ANN001, ANN201 - see Imitation.loss
        a = policy.raw_standardised(z)
        q = self.q_value(extra, a)
        return self.loss_fn(a, y) - self.weight * q.mean() / q.abs().mean().detach().clamp_min(1e-6)


class GaussianImitation(Imitation):
    """KL from the expert's SAC Gaussian to the imitator's, in pre-tanh units."""

    name = "gaussian"
    default_weight = 1.0

    def __init__(self, expert: Any, state_dim: int, action_space: spaces.Space, *a, **k) -> None:
        super().__init__(expert, state_dim, action_space, *a, **k)
        self.actor = _sb3_model(expert, self.name, "actor").actor
        if not getattr(self.actor, "squash_output", True) or getattr(self.actor, "use_sde", False):
            raise ConfigError("DIDA loss 'gaussian' needs a SAC expert without gSDE")
        assert action_space.shape is not None
        n = int(np.prod(action_space.shape))
        self.extra_dim = 2 * n  # the expert's pre-tanh mean, then its log-std
        self.extra_out = n  # the imitator's log-std

    def extras(self, true_states: np.ndarray, envs: Sequence[DelayWrapper] = ()) -> np.ndarray:
        with torch.inference_mode():
            obs = torch.as_tensor(np.asarray(true_states, dtype=np.float32))
            mean, log_std, _ = self.actor.get_action_dist_params(obs)
        return torch.cat([mean, log_std], dim=1).numpy()

    @staticmethod
    def kl(mu_e: torch.Tensor, log_e: torch.Tensor, mu: torch.Tensor, log_s: torch.Tensor):  # noqa: ANN205
        """``KL(N(mu_e, e^log_e) || N(mu, e^log_s))`` elementwise."""
        return (
            log_s
            - log_e
            + (torch.exp(2 * log_e) + (mu_e - mu) ** 2) / (2 * torch.exp(2 * log_s))
            - 0.5
        )

    def loss(self, policy, z, y, extra):  # noqa: ANN001, ANN201 - see Imitation.loss
        h = policy.net(z)
        n = policy.out_dim
        log_s = h[:, n:].clamp(LOG_STD_MIN, LOG_STD_MAX)
        return self.weight * self.kl(extra[:, :n], extra[:, n:], h[:, :n], log_s).mean()


class BeliefNet(nn.Module):
    """A belief network predicting the standardised true state from ``z``, and an actor on
    ``z`` and that prediction. Outputs ``[action (out_dim), predicted state]``."""

    def __init__(
        self, in_dim: int, out_dim: int, state_dim: int, net_arch: tuple[int, ...], activation: str
    ) -> None:
        super().__init__()
        self.belief = mlp(in_dim, (256, 256), state_dim, activation)
        self.actor = mlp(in_dim + state_dim, net_arch, out_dim, activation)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        s_hat = self.belief(z)
        return torch.cat([self.actor(torch.cat([z, s_hat], dim=-1)), s_hat], dim=-1)


class BeliefImitation(Imitation):
    """MSE on the action plus ``weight`` x MSE of the predicted true current state."""

    name = "belief"
    default_weight = 1.0
    stores_true_state = True

    @property
    def extra_out(self) -> int:  # type: ignore[override]
        return self.state_dim

    def build_net(self, in_dim, out_dim, net_arch, activation):  # noqa: ANN001, ANN201
        return BeliefNet(in_dim, out_dim, self.state_dim, net_arch, activation)

    def loss(self, policy, z, y, extra):  # noqa: ANN001, ANN201 - see Imitation.loss
        h = policy.net(z)
        n = policy.out_dim
        a = torch.tanh(h[:, :n]) if policy.bounded else h[:, :n]
        # the true state in the delayed state's standardised units (same distribution)
        target = policy.standardise_state(extra)
        return self.loss_fn(a, y) + self.weight * F.mse_loss(h[:, n:], target)


class RolloutNet(nn.Module):
    """A one-step model ``s' = s + g(s, a)`` rolled from the delayed state along the pending
    actions of ``z`` (all in standardised units), and an actor on ``z`` and the last
    prediction. Outputs ``[action (out_dim), s_hat_1, ..., s_hat_K]``, oldest first.

    The k-th prediction reads only the delayed state and the first k pending actions
    (causal by construction; tested), and nothing but ``z`` at act time.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        state_dim: int,
        n_pending: int,
        net_arch: tuple[int, ...],
        activation: str,
        model_arch: tuple[int, ...] = (128, 128),
    ) -> None:
        super().__init__()
        self.state_dim, self.n_pending = state_dim, n_pending
        self.act_dim = (in_dim - state_dim) // n_pending
        self.step = mlp(state_dim + self.act_dim, model_arch, state_dim, activation)
        self.actor = mlp(in_dim + state_dim, net_arch, out_dim, activation)

    def rollout(self, z: torch.Tensor) -> torch.Tensor:
        """The predicted states ``s_{t-d+1..t}``, concatenated oldest first."""
        s_dim, a_dim = self.state_dim, self.act_dim
        s = z[..., :s_dim]
        preds = []
        for k in range(self.n_pending):
            a = z[..., s_dim + k * a_dim : s_dim + (k + 1) * a_dim]
            s = s + self.step(torch.cat([s, a], dim=-1))
            preds.append(s)
        return torch.cat(preds, dim=-1)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        preds = self.rollout(z)
        last = preds[..., -self.state_dim :]
        return torch.cat([self.actor(torch.cat([z, last], dim=-1)), preds], dim=-1)


class RolloutImitation(Imitation):
    """MSE on the action plus ``weight`` x the MSE of every predicted intermediate state
    ``s_{t-d+1..t}`` (mean over the ``d`` steps, standardised units).

    The targets are the delayed environment's own true states at each pending action
    (:meth:`DelayWrapper.pending_states`, read when the row is collected). Needs a Box
    action space and a whole number of pending actions (delay x persistence a multiple
    of the persistence, delay >= 1); the number of pending actions is read from the
    augmented state's width when the network is built.
    """

    name = "rollout"
    default_weight = 1.0
    n_pending: int = 0

    def build_net(self, in_dim, out_dim, net_arch, activation):  # noqa: ANN001, ANN201
        assert isinstance(self.action_space, spaces.Box)
        a_dim = int(np.prod(self.action_space.shape))
        k, rest = divmod(in_dim - self.state_dim, a_dim)
        if k < 1 or rest:
            raise ConfigError(
                f"DIDA loss 'rollout' needs a delay of at least one step on the flat "
                f"augmented state (state {self.state_dim} + k x action {a_dim}, got {in_dim})"
            )
        self.n_pending = k
        self.extra_dim = self.extra_out = k * self.state_dim
        return RolloutNet(in_dim, out_dim, self.state_dim, k, net_arch, activation)

    def extras(self, true_states: np.ndarray, envs: Sequence[DelayWrapper] = ()) -> np.ndarray:
        if len(envs) != len(true_states):
            raise ConfigError("DIDA loss 'rollout' needs the delayed envs the rows came from")
        rows = np.stack([np.asarray(e.pending_states(), dtype=np.float32).ravel() for e in envs])
        if rows.shape[1] != self.extra_dim:
            raise ConfigError(
                f"DIDA loss 'rollout': the envs hold {rows.shape[1]} state columns, the "
                f"network predicts {self.extra_dim}"
            )
        return rows

    def loss(self, policy, z, y, extra):  # noqa: ANN001, ANN201 - see Imitation.loss
        h = policy.net(z)
        n, s = policy.out_dim, self.state_dim
        a = torch.tanh(h[:, :n]) if policy.bounded else h[:, :n]
        # every true intermediate state in the delayed state's standardised units
        target = policy.standardise_state(extra.reshape(len(z), -1, s))
        pred = h[:, n:].reshape(len(z), -1, s)
        return self.loss_fn(a, y) + self.weight * F.mse_loss(pred, target)


#: The one registry of DIDA loss names (``"cross_entropy"`` is the plain loss on Discrete).
IMITATIONS: dict[str, type[Imitation]] = {
    "mse": Imitation,
    "cross_entropy": Imitation,
    "critic": CriticImitation,
    "gaussian": GaussianImitation,
    "belief": BeliefImitation,
    "rollout": RolloutImitation,
}


def make_imitation(
    name: str,
    expert: Any,
    state_dim: int,
    action_space: spaces.Space,
    weight: float | None = None,
) -> Imitation:
    """The imitation step called ``name`` (see :data:`IMITATIONS`)."""
    if name not in IMITATIONS:
        raise ConfigError(f"unknown DIDA loss {name!r}; choose from {', '.join(IMITATIONS)}")
    discrete = isinstance(action_space, spaces.Discrete)
    if name == "cross_entropy" and not discrete:
        raise ConfigError("cross_entropy loss needs a Discrete action space")
    if discrete and name != "cross_entropy":
        raise ConfigError(f"DIDA loss {name!r} needs a Box action space")
    return IMITATIONS[name](expert, state_dim, action_space, weight, discrete=discrete)

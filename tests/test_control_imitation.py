"""DIDA's imitation seam (fxdelay.control.imitation): each loss on hand-made cases with
known answers, and DIDA running (and resuming) with every registered loss."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from gymnasium import spaces
from torch import nn

from fxdelay.common.errors import ConfigError
from fxdelay.control.dida import DIDA, DelayedPolicy, DIDAConfig
from fxdelay.control.envs import TaskSpec, make_base_env
from fxdelay.control.experts import Expert
from fxdelay.control.imitation import (
    IMITATIONS,
    BeliefImitation,
    CriticImitation,
    GaussianImitation,
    Imitation,
    make_imitation,
)

BOX = spaces.Box(-2.0, 2.0, shape=(1,), dtype=np.float32)


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


class PeakCritic(nn.Module):
    """Twin critics ``q_k(s, a) = -(a - s_0)^2 - k`` (k = 0, 1): the best action in
    scaled units is the state's first entry, and the smaller critic is the second."""

    def forward(self, s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        q = -((a - s[:, :1]) ** 2).sum(1, keepdim=True)
        return q, q - 1.0


def _policy(space: spaces.Space, imitation: Imitation, obs_dim: int = 3) -> DelayedPolicy:
    out = int(np.prod(space.shape))
    net = imitation.build_net(obs_dim, out, (16,), "relu")
    pol = DelayedPolicy(obs_dim, space, (16,), "relu", net=net)
    pol._extra_out = imitation.extra_out > 0
    return pol


def test_registry_names_and_refusals() -> None:
    assert set(IMITATIONS) == {"mse", "cross_entropy", "critic", "gaussian", "belief"}
    with pytest.raises(ConfigError, match="unknown DIDA loss 'huber'"):
        DIDAConfig.for_task("Pendulum-v1", loss="huber")
    with pytest.raises(ConfigError, match="loss_weight"):
        DIDAConfig.for_task("Pendulum-v1", loss="critic", loss_weight=-1.0)
    with pytest.raises(ConfigError, match="needs a Box action space"):
        make_imitation("belief", None, 2, spaces.Discrete(3))
    with pytest.raises(ConfigError, match="needs a Discrete"):
        make_imitation("cross_entropy", None, 2, BOX)
    with pytest.raises(ConfigError, match="needs an SB3 SAC expert with a critic"):
        make_imitation("critic", SimpleNamespace(model=None), 2, BOX)


def test_mse_is_the_plain_loss() -> None:
    im = make_imitation("mse", None, 2, BOX)
    pol = _policy(BOX, im)
    z, y = torch.randn(8, 3), torch.rand(8, 1) * 2 - 1
    want = ((torch.tanh(pol.net(z)) - y) ** 2).mean()
    assert torch.allclose(im.loss(pol, z, y, torch.zeros(8, 0)), want)


def test_critic_loss_value_and_pull_towards_higher_q() -> None:
    expert = SimpleNamespace(model=SimpleNamespace(critic=PeakCritic()))
    im = CriticImitation(expert, 2, BOX, weight=2.0)
    assert im.extra_dim == 2 and im.weight == 2.0
    assert CriticImitation(expert, 2, BOX).weight == 2.5  # TD3+BC's alpha
    # by hand: the smaller critic at (s, a) = ([0.5, 0], a) and ([-0.5, 0], a)
    s = torch.tensor([[0.5, 0.0], [-0.5, 0.0]])
    a = torch.tensor([[0.0], [0.0]])
    q = im.q_value(s, a)
    assert torch.allclose(q, torch.tensor([-1.25, -1.25]))
    pol = _policy(BOX, im)
    z, y = torch.randn(2, 3), torch.zeros(2, 1)
    a_pol = pol.raw_standardised(z)
    q_pol = -((a_pol - s[:, :1]) ** 2).sum(1) - 1.0
    want = (a_pol**2).mean() - 2.0 * q_pol.mean() / q_pol.abs().mean()
    assert torch.allclose(im.loss(pol, z, y, s), want)
    # gradient steps on the critic term alone (no expert label to pull back) move the
    # actions towards the critic's peak s_0 = 0.6, from wherever they start
    im0 = CriticImitation(expert, 2, BOX, weight=1.0)
    im0.loss_fn = lambda a, y: torch.zeros(())  # type: ignore[assignment]
    torch.manual_seed(0)
    pol = _policy(BOX, im0)
    z = torch.randn(64, 3)
    s = torch.tensor([[0.6, 0.0]]).expand(64, 2)
    opt = torch.optim.Adam(pol.parameters(), lr=1e-2)
    before = (pol.raw_standardised(z) - 0.6).abs().mean().item()
    for _ in range(300):
        loss = im0.loss(pol, z, torch.zeros(64, 1), s)
        opt.zero_grad()
        loss.backward()
        opt.step()
    after = (pol.raw_standardised(z) - 0.6).abs().mean().item()
    assert after < 0.05 < before


def test_gaussian_kl_by_hand_and_fit_to_the_expert_mean() -> None:
    kl = GaussianImitation.kl
    z0 = torch.zeros(1)
    assert kl(z0, z0, z0, z0).item() == pytest.approx(0.0)
    assert kl(torch.ones(1), z0, z0, z0).item() == pytest.approx(0.5)
    # KL(N(0, 1) || N(0, 2^2)) = log 2 + 1/8 - 1/2
    log2 = torch.full((1,), math.log(2.0))
    assert kl(z0, z0, z0, log2).item() == pytest.approx(math.log(2) + 1 / 8 - 1 / 2)
    # a stand-in SAC actor with a known Gaussian: mean 1.5 - s_0 (pre-tanh), log-std -1
    actor = SimpleNamespace(
        squash_output=True,
        use_sde=False,
        get_action_dist_params=lambda o: (1.5 - o[:, :1], torch.full((len(o), 1), -1.0), {}),
    )
    im = GaussianImitation(SimpleNamespace(model=SimpleNamespace(actor=actor)), 2, BOX)
    assert (im.extra_dim, im.extra_out) == (2, 1)
    extras = im.extras(np.array([[0.5, 0.0], [1.0, 3.0]]))
    np.testing.assert_allclose(extras, [[1.0, -1.0], [0.5, -1.0]])
    # fitting one constant input: the imitator's mean goes to the expert's pre-tanh mean
    # and its log-std to the expert's (the KL's minimiser), so its action is tanh(1.0)
    torch.manual_seed(0)
    pol = _policy(BOX, im)
    z = torch.zeros(32, 3)
    e = torch.as_tensor(extras[:1]).expand(32, 2)
    opt = torch.optim.Adam(pol.parameters(), lr=1e-2)
    for _ in range(600):
        loss = im.loss(pol, z, torch.zeros(32, 1), e)
        opt.zero_grad()
        loss.backward()
        opt.step()
    h = pol.net(z[:1])[0]
    assert h[0].item() == pytest.approx(1.0, abs=0.02)
    assert h[1].item() == pytest.approx(-1.0, abs=0.05)
    assert pol.raw_standardised(z[:1]).item() == pytest.approx(math.tanh(1.0), abs=0.02)
    assert pol(z[:1]).item() == pytest.approx(2 * math.tanh(1.0), abs=0.04)  # bounds ±2


def test_gaussian_extras_are_the_sac_experts_own() -> None:
    """The stored Gaussian is the SB3 actor's, and tanh of its mean is the expert's action."""
    from stable_baselines3 import SAC

    env = make_base_env("Pendulum-v1")
    model = SAC("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [8, 8]})
    expert = Expert.from_sb3(model, training_steps=0, source="test")
    im = make_imitation("gaussian", expert, 3, env.action_space)
    states = np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32)
    ex = im.extras(states)
    np.testing.assert_allclose(2.0 * np.tanh(ex[:, :1]), expert.predict_batch(states), atol=1e-5)
    with torch.no_grad():
        _, log_std, _ = model.actor.get_action_dist_params(torch.as_tensor(states))
    np.testing.assert_allclose(ex[:, 1:], log_std.numpy(), atol=1e-6)


def test_belief_loss_and_network() -> None:
    im = BeliefImitation(None, 2, BOX, weight=0.5)
    pol = _policy(BOX, im)
    pol.in_mean.copy_(torch.tensor([1.0, -1.0, 0.0]))
    pol.in_std.copy_(torch.tensor([2.0, 4.0, 1.0]))
    z, y = torch.randn(4, 3), torch.zeros(4, 1)
    s_true = torch.tensor([[3.0, 3.0]]).expand(4, 2)  # standardised: (1, 1)
    h = pol.net(z)
    assert h.shape == (4, 1 + 2)
    want = (torch.tanh(h[:, :1]) ** 2).mean() + 0.5 * ((h[:, 1:] - 1.0) ** 2).mean()
    assert torch.allclose(im.loss(pol, z, y, s_true), want)
    # the actor reads the belief: changing the belief's output changes the action
    with torch.no_grad():
        pol.net.belief[-1].bias.add_(5.0)
    assert not torch.allclose(pol.raw_standardised(z), torch.tanh(h[:, :1]))


@pytest.mark.parametrize("loss", ["critic", "gaussian", "belief"])
def test_dida_runs_and_resumes_with_every_loss(loss: str, tmp_path) -> None:
    """Two iterations with each variant, killed-and-resumed after the first, give the same
    curve; the buffer holds the variant's extra columns after the expert's action."""
    from stable_baselines3 import SAC

    env = make_base_env("Pendulum-v1")
    model = SAC("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [8, 8]})
    expert = Expert.from_sb3(model, training_steps=0, source="test")
    task = TaskSpec("Pendulum-v1", delay=2)
    cfg = DIDAConfig.for_task(
        "Pendulum-v1", iterations=2, steps_per_iter=400, n_envs=4, eval_episodes=2, loss=loss
    )
    full = DIDA(task, expert, cfg, seed=1).learn()
    algo = DIDA(task, expert, cfg, seed=1)
    extra = algo.imitation.extra_dim
    assert algo.buffer.labels.shape[1] == 1 + extra and extra > 0
    ck = tmp_path / "ck.pt"
    algo.step()
    algo.save_checkpoint(ck)
    resumed = DIDA(task, expert, cfg, seed=1).learn(checkpoint=ck)
    assert [h.score for h in resumed.history] == [h.score for h in full.history]
    assert [h.train_loss for h in resumed.history] == [h.train_loss for h in full.history]
    if loss != "gaussian":  # the stored true states are the ones the labels came from
        true = algo.buffer.labels[:400, 1:]
        np.testing.assert_allclose(
            expert.predict_batch(true), algo.buffer.labels[:400, :1], atol=1e-5
        )


def test_diagnose_reads_back_a_finished_trial(tmp_path) -> None:
    """``diagnose final`` replays the trial's own test episodes first (same seeds, same
    policy: the same returns), and ``profile`` measures the imitation error against the
    expert on the imitator's own states."""
    from control_fixtures import experts_available

    from fxdelay.control import diagnose
    from fxdelay.control.experiments import TrialSpec, run_trial
    from fxdelay.control.experts import ExpertSpec

    root = experts_available()
    task = TaskSpec("Pendulum-v1", delay=3)
    cfg = DIDAConfig.for_task(
        "Pendulum-v1", iterations=2, steps_per_iter=2_000, n_envs=10, eval_episodes=3, loss="belief"
    )
    spec = TrialSpec(task=task, method="dida", seed=4, expert=ExpertSpec(), dida=cfg,
                     eval_episodes=3, experts_dir=str(root))  # fmt: skip
    res = run_trial(spec, tmp_path / "trial")
    final = diagnose.final_scores(tmp_path / "trial", episodes=5)
    assert final["seed"] == 4 and len(final["returns"]) == 5
    np.testing.assert_allclose(final["returns"][:3], res.detail["history"][-1]["scores"])
    prof = diagnose.profile(tmp_path / "trial", episodes=1)
    assert len(prof["imitation_mse_per_dim"]) == 1 and prof["imitation_mse_per_dim"][0] >= 0
    assert prof["mean_abs_action_imitator"][0] <= 2.0  # Pendulum's torque bound
    with pytest.raises(ConfigError, match="not a finished DIDA trial"):
        diagnose.load_trained(tmp_path)

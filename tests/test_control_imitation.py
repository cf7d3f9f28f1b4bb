"""DIDA's imitation seam (fxdelay.control.imitation): each loss on hand-made cases with
known answers, and DIDA running (and resuming) with every registered loss."""

from __future__ import annotations

import math
from types import SimpleNamespace

import gymnasium as gym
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
    RolloutImitation,
    RolloutNet,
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
    assert set(IMITATIONS) == {"mse", "cross_entropy", "critic", "gaussian", "belief", "rollout"}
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


def _exact_step_model(net: RolloutNet) -> None:
    """Set the one-step model to ``g(s, a) = a`` exactly (relu(a) - relu(-a) through the
    first two hidden units, every other weight zero): the rollout of ``s' = s + a``."""
    s_dim, a_dim = net.state_dim, net.act_dim
    assert s_dim == a_dim == 1
    lin = [m for m in net.step if isinstance(m, nn.Linear)]
    with torch.no_grad():
        for m in lin:
            m.weight.zero_()
            m.bias.zero_()
        lin[0].weight[0, s_dim] = 1.0  # h0 = relu(a)
        lin[0].weight[1, s_dim] = -1.0  # h1 = relu(-a)
        lin[1].weight[0, 0] = 1.0
        lin[1].weight[1, 1] = 1.0
        lin[2].weight[0, 0] = 1.0
        lin[2].weight[0, 1] = -1.0


def test_rollout_loss_is_zero_at_a_perfect_prediction_and_known_otherwise() -> None:
    """State 1-D, 3 pending 1-D actions, standardisation the identity: with the model set
    to the true dynamics ``s' = s + a`` and labels equal to the actor's own actions, the
    loss is exactly 0; targets shifted by +1 give ``weight x 1``, the action term adds
    the MSE of a label shift."""
    im = RolloutImitation(None, 1, BOX, weight=0.5)
    net = im.build_net(4, 1, (8,), "relu")
    assert (im.n_pending, im.extra_dim, im.extra_out) == (3, 3, 3)
    pol = DelayedPolicy(4, BOX, (8,), "relu", net=net)
    pol._extra_out = True
    _exact_step_model(net)
    z = torch.tensor([[0.5, 1.0, -2.0, 0.25], [-1.0, 0.0, 0.5, 0.5]])
    truth = torch.tensor([[1.5, -0.5, -0.25], [-1.0, -0.5, 0.0]])  # cumulative sums
    np.testing.assert_allclose(net.rollout(z).detach(), truth, atol=1e-6)
    y = pol.raw_standardised(z).detach()
    assert im.loss(pol, z, y, truth).item() == pytest.approx(0.0, abs=1e-12)
    assert im.loss(pol, z, y, truth + 1.0).item() == pytest.approx(0.5, abs=1e-6)
    assert im.loss(pol, z, y + 0.1, truth).item() == pytest.approx(0.01, abs=1e-6)
    # the targets are standardised like the delayed state: mean 1, std 2 maps truth*2+1
    pol.in_mean.copy_(torch.tensor([1.0, 0.0, 0.0, 0.0]))
    pol.in_std.copy_(torch.tensor([2.0, 1.0, 1.0, 1.0]))
    assert im.loss(pol, z, y, truth * 2 + 1).item() == pytest.approx(0.0, abs=1e-12)


def test_rollout_is_causal_and_acts_on_the_augmented_state_only() -> None:
    """The k-th predicted state reads the delayed state and the first k pending actions,
    never a later one (the leak test); the actor reads the last prediction; the policy's
    act path takes nothing but the augmented state, row by row."""
    torch.manual_seed(0)
    space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
    im = RolloutImitation(None, 3, space)
    net = im.build_net(3 + 4 * 2, 2, (16,), "relu")
    assert im.n_pending == 4
    z = torch.randn(5, 11)
    base = net.rollout(z).detach().reshape(5, 4, 3)
    for k in range(4):  # perturb the (k+1)-th pending action only
        z2 = z.clone()
        z2[:, 3 + 2 * k : 3 + 2 * (k + 1)] += 1.0
        got = net.rollout(z2).detach().reshape(5, 4, 3)
        torch.testing.assert_close(got[:, :k], base[:, :k])  # earlier states: untouched
        assert (got[:, k:] - base[:, k:]).abs().amin(dim=-1).gt(0).all()
    with torch.no_grad():  # the actor reads the belief's last state
        before = net(z)[:, :2].clone()
        net.step[-1].bias.add_(1.0)
        assert not torch.allclose(net(z)[:, :2], before)
    pol = DelayedPolicy(11, space, (16,), "relu", net=net)
    pol._extra_out = True
    one = pol.predict_batch(z[:1].numpy())
    np.testing.assert_allclose(pol.predict_batch(z.numpy())[:1], one, atol=1e-6)
    assert one.shape == (1, 2)


def test_rollout_refusals() -> None:
    im = RolloutImitation(None, 3, spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32))
    with pytest.raises(ConfigError, match="delay of at least one step"):
        im.build_net(3, 2, (8,), "relu")  # no pending action
    with pytest.raises(ConfigError, match="delay of at least one step"):
        im.build_net(3 + 3, 2, (8,), "relu")  # not a whole number of actions
    im.build_net(3 + 2, 2, (8,), "relu")
    with pytest.raises(ConfigError, match="needs the delayed envs"):
        im.extras(np.zeros((2, 3)))


class Integrator(gym.Env):
    """``s' = s + a`` on one dimension: the rollout's exact model is ``g(s, a) = a``."""

    observation_space = spaces.Box(-1e3, 1e3, shape=(1,), dtype=np.float32)
    action_space = BOX

    def reset(self, *, seed=None, options=None):  # noqa: ANN001, ANN201
        super().reset(seed=seed)
        self.s = np.array([0.5], np.float32)
        return self.s.copy(), {}

    def step(self, action):  # noqa: ANN001, ANN201
        self.s = self.s + np.asarray(action, np.float32).reshape(1)
        return self.s.copy(), 0.0, False, False, {}


def test_diagnose_state_prediction_error_is_zero_for_the_exact_model() -> None:
    """The diagnostic scores each predicted pending state against the env's true one: 0
    for the exact one-step model, the known squared shift when the standardisation is off."""
    from fxdelay.control import diagnose
    from fxdelay.control.wrappers import DelayWrapper

    im = RolloutImitation(None, 1, BOX)
    net = im.build_net(1 + 3, 1, (8,), "relu")
    _exact_step_model(net)
    pol = DelayedPolicy(4, BOX, (8,), "relu", net=net)
    pol._extra_out = True
    env = DelayWrapper(Integrator(), 3, init_actions="d")
    obs, _ = env.reset(seed=0)
    for a in (0.5, -1.0, 0.25, 0.75):
        np.testing.assert_allclose(diagnose.state_prediction_error(pol, obs, env), 0, atol=1e-10)
        obs, *_ = env.step(np.array([a], np.float32))
    # a delayed state read 1 too high (in_mean -1 on the state column): every prediction off by 1
    pol.in_mean.copy_(torch.tensor([-1.0, 0.0, 0.0, 0.0]))
    got = diagnose.state_prediction_error(pol, obs, env)
    np.testing.assert_allclose(got, [0.0, 0.0, 0.0], atol=1e-10)  # the targets shift alike
    pol.in_std.copy_(torch.tensor([1.0, 2.0, 2.0, 2.0]))  # actions read at half their size
    want = np.cumsum(obs[1:] / 2) ** 2  # each prediction misses half the actions so far
    np.testing.assert_allclose(
        diagnose.state_prediction_error(pol, obs, env), want, rtol=1e-5, atol=1e-10
    )
    pol_mse = DelayedPolicy(4, BOX, (8,), "relu")
    assert diagnose.state_prediction_error(pol_mse, obs, env) is None


def test_dida_stores_the_true_intermediate_states_for_rollout() -> None:
    """In DIDA's own collection (Pendulum, delay 3, one env so rows follow one episode),
    each row's stored states are exactly the true states after its pending actions: the
    first is the next row's delayed state, the last the state the expert labelled."""
    from stable_baselines3 import SAC

    env = make_base_env("Pendulum-v1")
    model = SAC("MlpPolicy", env, seed=0, device="cpu", policy_kwargs={"net_arch": [8, 8]})
    expert = Expert.from_sb3(model, training_steps=0, source="test")
    task = TaskSpec("Pendulum-v1", delay=3)
    cfg = DIDAConfig.for_task(
        "Pendulum-v1", iterations=1, steps_per_iter=150, n_envs=1, eval_episodes=1, loss="rollout"
    )
    algo = DIDA(task, expert, cfg, seed=2)
    algo.collect(1.0)
    obs, lab = algo.buffer.obs[:150], algo.buffer.labels[:150]
    states = lab[:, 1:].reshape(150, 3, 3)  # (row, pending step, Pendulum's 3 state dims)
    np.testing.assert_array_equal(states[:-1, 0], obs[1:, :3])  # s_{t-d+1} = next delayed
    np.testing.assert_array_equal(states[:-3, 2], obs[3:, :3])  # s_t = delayed 3 rows on
    np.testing.assert_array_equal(states[:-1, 1:], states[1:, :-1])  # the window slides
    np.testing.assert_allclose(expert.predict_batch(states[:, -1]), lab[:, :1], atol=1e-5)
    np.testing.assert_array_equal(obs[1:, 3:-1], obs[:-1, 4:])  # pending actions slide too


@pytest.mark.parametrize("loss", ["critic", "gaussian", "belief", "rollout"])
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
        true = algo.buffer.labels[:400, -3:]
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
    (belief_err,) = prof["state_prediction_mse_per_step"]  # belief: the current state only
    assert belief_err >= 0
    assert prof["mean_abs_action_imitator"][0] <= 2.0  # Pendulum's torque bound
    with pytest.raises(ConfigError, match="not a finished DIDA trial"):
        diagnose.load_trained(tmp_path)

"""The off-policy family's equations and steps against hand computations.

Each step test rebuilds what the step must compute from the papers' formulas, written out
here with plain torch (a naive tanh Jacobian, explicit twin minimum, explicit Polyak sums),
and drawing the same noise from a copy of the algorithm's generator.
"""

from __future__ import annotations

import copy
import math

import pytest
import torch

from safex.algorithms import make_config
from safex.algorithms.offpolicy.algorithm import SAC, TD3, make_multiplier
from safex.algorithms.offpolicy.losses import (
    lagrangian_actor_loss,
    polyak_update,
    sac_temperature_loss,
    smoothed_action,
    soft_value,
    td_target,
)
from safex.core.replay import ReplayBuffer
from safex.core.types import EnvShape
from safex.models import ModelSpec, build_models
from safex.models.bounded_policies import squash_log_det

OBS, ACT = 3, 2
SHAPE = EnvShape(OBS, "box", ACT, action_bounds=((-2.0, -1.0), (2.0, 3.0)))


def _algorithm(cls, key, **overrides):
    config = make_config(key, {"hidden_sizes": (8,), "batch_size": 4, **overrides})
    spec = ModelSpec.from_config(SHAPE, config)
    torch.manual_seed(0)
    actor = build_models(spec).actor
    return cls(config, actor, spec, seed=3)


def _batch(n=6, seed=1):
    g = torch.Generator().manual_seed(seed)
    low, high = torch.tensor([-2.0, -1.0]), torch.tensor([2.0, 3.0])
    return {"obs": torch.randn(n, OBS, generator=g),
            "actions": low + (high - low) * torch.rand(n, ACT, generator=g),
            "rewards": torch.randn(n, generator=g), "costs": (torch.rand(n, generator=g) > 0.5)
            .float(), "next_obs": torch.randn(n, OBS, generator=g),
            "done": torch.tensor([0.0, 1.0, 0.0, 0.0, 1.0, 0.0])[:n]}


def _copy_generator(g: torch.Generator) -> torch.Generator:
    twin = torch.Generator()
    twin.set_state(g.get_state())
    return twin


def test_td_target_bootstraps_truncations_not_terminations():
    y = td_target(torch.tensor([1.0, 2.0, 3.0]), torch.tensor([0.0, 1.0, 0.0]),
                  torch.tensor([10.0, 20.0, 30.0]), 0.9)
    assert y.tolist() == pytest.approx([1 + 9.0, 2.0, 3 + 27.0])


def test_smoothing_clips_the_noise_then_the_action():
    mean = torch.tensor([0.9, -0.2, 0.0])
    noise = torch.tensor([0.3, -0.8, 0.1])
    # 0.9 + 0.3 -> 1.2 -> clip 1; -0.2 + clip(-0.8, -0.5) = -0.7; 0.1
    assert smoothed_action(mean, noise, 0.5).tolist() == pytest.approx([1.0, -0.7, 0.1])


def test_soft_value_is_the_twin_minimum_minus_the_entropy_term():
    q = torch.tensor([[1.0, 5.0], [2.0, 4.0]])
    assert soft_value(q, torch.tensor([-1.0, 0.5]), 0.2).tolist() == pytest.approx(
        [1.0 + 0.2, 4.0 - 0.1])


def test_temperature_loss_and_its_gradient():
    log_alpha = torch.tensor(math.log(0.5), requires_grad=True)
    logp = torch.tensor([-1.0, -3.0])
    loss = sac_temperature_loss(log_alpha, logp, target_entropy=-2.0)
    # −log α · mean(logp + H̄) = −log 0.5 · mean(−3, −5) = 4 log 0.5
    assert float(loss.detach()) == pytest.approx(4.0 * math.log(0.5))
    loss.backward()
    assert float(log_alpha.grad) == pytest.approx(4.0)  # −mean(logp + H̄): α grows


def test_polyak_update_by_hand():
    target, source = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    before = [p.detach().clone() for p in target.parameters()]
    polyak_update(target, source, 0.1)
    for old, new, src in zip(before, target.parameters(), source.parameters(), strict=True):
        torch.testing.assert_close(new, 0.9 * old + 0.1 * src, rtol=0, atol=1e-7)


def test_lagrangian_actor_loss_is_normalised():
    loss = lagrangian_actor_loss(torch.tensor(-4.0), torch.tensor([1.0, 3.0]), 3.0)
    assert float(loss) == pytest.approx((-4.0 + 3.0 * 2.0) / 4.0)


def test_squash_jacobian_matches_the_naive_formula_and_stays_finite():
    u = torch.tensor([[-2.0, 0.3], [1.5, 0.0]])
    naive = torch.log(1 - torch.tanh(u) ** 2).sum(-1)
    torch.testing.assert_close(squash_log_det(u), naive, rtol=1e-5, atol=1e-6)
    assert torch.isfinite(squash_log_det(torch.tensor([[40.0, -40.0]]))).all()


def test_td3_step_against_hand_computation():
    alg = _algorithm(TD3, "td3")
    batch = _batch()
    q, q_t, a_t = copy.deepcopy(alg.q_r), copy.deepcopy(alg.q_r_target), alg.actor_target
    actor_before = copy.deepcopy(alg.actor)
    g = _copy_generator(alg.generator)
    with torch.no_grad():
        mean = torch.tanh(a_t.net(batch["next_obs"]))
        noise = (torch.randn(mean.shape, generator=g) * 0.2).clamp(-0.5, 0.5)
        a2 = (mean + noise).clamp(-1, 1)
        x2 = torch.cat([batch["next_obs"], a2], -1)
        v = torch.minimum(q_t.nets[0](x2).squeeze(-1), q_t.nets[1](x2).squeeze(-1))
        y = batch["rewards"] + 0.99 * (1 - batch["done"]) * v
    unit = (batch["actions"] - torch.tensor([0.0, 1.0])) / torch.tensor([2.0, 2.0])
    x = torch.cat([batch["obs"], unit], -1)
    expected = sum(((q.nets[i](x).squeeze(-1) - y) ** 2).mean() for i in range(2))
    stats = alg.step(batch)
    assert stats["loss_v_r"] == pytest.approx(float(expected.detach()), rel=1e-6)
    assert "loss_pi" in stats  # step 0: the delayed actor moves
    moved = any(not torch.equal(a, b) for a, b in zip(
        actor_before.parameters(), alg.actor.parameters(), strict=True))
    assert moved
    frozen_actor = copy.deepcopy(alg.actor)
    stats = alg.step(batch)  # step 1 of policy_delay 2: critics only
    assert "loss_pi" not in stats
    for a, b in zip(frozen_actor.parameters(), alg.actor.parameters(), strict=True):
        assert torch.equal(a, b)


def test_sac_losses_against_hand_computation():
    alg = _algorithm(SAC, "sac", alpha_init=0.3)
    batch = _batch()
    q, q_t, actor = copy.deepcopy(alg.q_r), copy.deepcopy(alg.q_r_target), copy.deepcopy(
        alg.actor)
    g = _copy_generator(alg.generator)

    def sample(obs):  # the paper's eq. 21 with the naive Jacobian
        mean, log_std = actor.net(obs).chunk(2, -1)
        log_std = log_std.clamp(-20, 2)
        u = mean + log_std.exp() * torch.randn(mean.shape, generator=g)
        a = torch.tanh(u)
        normal = torch.distributions.Normal(mean, log_std.exp())
        return a, (normal.log_prob(u) - torch.log(1 - a**2)).sum(-1)

    def qmin(net, obs, a):
        x = torch.cat([obs, a], -1)
        return torch.minimum(net.nets[0](x).squeeze(-1), net.nets[1](x).squeeze(-1))

    with torch.no_grad():
        a2, logp2 = sample(batch["next_obs"])
        y = batch["rewards"] + 0.99 * (1 - batch["done"]) * (
            qmin(q_t, batch["next_obs"], a2) - 0.3 * logp2)
    unit = (batch["actions"] - torch.tensor([0.0, 1.0])) / 2.0
    x = torch.cat([batch["obs"], unit], -1)
    critic = sum(((q.nets[i](x).squeeze(-1) - y) ** 2).mean() for i in range(2))
    stats = alg.step(batch)
    assert stats["loss_v_r"] == pytest.approx(float(critic), rel=1e-5)
    # the actor's loss sees the critics after their Adam step
    a, logp = sample(batch["obs"])
    actor_loss = (0.3 * logp - qmin(alg.q_r, batch["obs"], a)).mean()
    assert stats["loss_pi"] == pytest.approx(float(actor_loss), rel=1e-5)
    # temperature: one Adam step of size lr against the sign of −mean(logp + H̄)
    direction = -float((logp.detach() + (-2.0)).mean())
    assert math.log(stats["alpha"]) == pytest.approx(
        math.log(0.3) - 3e-4 * math.copysign(1.0, direction), abs=1e-7)


def test_multiplier_step_on_the_cost_critic_against_d_on_its_scale():
    config = make_config("sac_lagrangian", {"lagrangian_lr": 0.5, "cost_limit": 25.0})
    limit = 25.0 * (1 - 0.99**1000) / (0.01 * 1000)
    assert config.q_cost_limit(0.99) == pytest.approx(limit)
    alg = _algorithm(SAC, "sac_lagrangian", lagrangian_lr=0.5)
    buffer = ReplayBuffer(16, OBS, ACT)
    b = _batch()
    buffer.add(*(b[k].numpy() for k in ("obs", "actions", "rewards", "costs", "next_obs",
                                        "done")))
    alg.train(buffer, 3)
    measured = list(alg._window["q_c_pi"])
    stats = alg.end_window(mean_ep_cost=1e6)  # ignored with the cost-critic input
    assert stats["multiplier_input"] == pytest.approx(sum(measured) / 3)
    assert alg.lam == pytest.approx(max(0.0, 0.5 * (sum(measured) / 3 - limit)))
    assert alg.lam == 0.0  # an untrained Q_C ≈ 0 is far under 2.5
    episodic = _algorithm(SAC, "sac_lagrangian", lagrangian_lr=0.5,
                          multiplier_input="episode_cost")
    episodic.train(buffer, 1)
    episodic.end_window(mean_ep_cost=31.0)
    assert episodic.lam == pytest.approx(0.5 * (31.0 - 25.0))


def test_pid_variant_uses_the_pid_controller_on_the_same_input():
    config = make_config("td3_pid", {"kp": 0.0, "kd": 0.0, "ki": 0.05})
    pid, grad = make_multiplier(config, 0.99), make_multiplier(
        make_config("td3_lagrangian", {"lagrangian_lr": 0.05}), 0.99)
    for cost in (3.0, 5.0, 1.0, 4.0):
        assert pid.update(cost) == pytest.approx(grad.update(cost))  # K_P = K_D = 0


def test_penalised_actor_step_uses_the_current_multiplier():
    alg = _algorithm(TD3, "td3_lagrangian")
    alg.multiplier.load_state_dict({"lam": 2.0})
    batch = _batch()
    actor = copy.deepcopy(alg.actor)
    stats = alg.step(batch)
    # the critics took their step first; the actor's loss sees them: (−Q1 + 2·Q_C) / 3
    with torch.no_grad():
        a = torch.tanh(actor.net(batch["obs"]))
        x = torch.cat([batch["obs"], a], -1)
        q1 = alg.q_r.nets[0](x).squeeze(-1).mean()
        qc = alg.q_c.nets[0](x).squeeze(-1).mean()
    assert stats["loss_pi"] == pytest.approx(float((-q1 + 2.0 * qc) / 3.0), rel=1e-5)
    assert stats["q_c_pi"] == pytest.approx(float(qc), rel=1e-5)

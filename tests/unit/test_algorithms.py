"""Algorithms on tiny synthetic batches: exact numerics, controls, trust regions, state."""

from __future__ import annotations

import copy
import dataclasses
import math

import pytest
import torch

from safex.algorithms import algorithm_class, available, config_class, get_entry, make_config
from safex.algorithms.base import Batch, NonFiniteLossError, normalize_advantages
from safex.algorithms.cpo import CPO_CASE_CODES
from safex.algorithms.policy_steps import PPOPolicyStep, ppo_clip_loss, surrogate
from safex.core.types import EnvShape
from safex.models import ActorCritic, ModelSpec, build_models

OBS, ACT, N = 4, 2, 256
TINY = {"hidden_sizes": (16, 16), "pi_minibatches": 4, "vf_minibatches": 4,
        "pi_epochs": 3, "vf_epochs": 2}
TINY_TR = {"hidden_sizes": (16, 16), "vf_minibatches": 4, "vf_epochs": 2}


def cfg(key: str, **overrides):
    """The key's config at test size: minibatched (PPO-like) keys get TINY, full-batch
    (trust-region) ones TINY_TR."""
    base = TINY if "pi_minibatches" in config_class(key).model_fields else TINY_TR
    return make_config(key, {**base, **overrides})


def models_for(config, seed: int = 0) -> ActorCritic:
    torch.manual_seed(seed)
    return build_models(ModelSpec.from_config(EnvShape(OBS, "box", ACT), config))


def make_batch(models: ActorCritic, seed: int = 1, mean_ep_cost: float = 40.0) -> Batch:
    """Actions sampled from the current actor; advantages tied to the actions so the
    reward and cost surrogates have clear, different gradients."""
    g = torch.Generator().manual_seed(seed)
    obs = torch.randn(N, OBS, generator=g)
    with torch.no_grad():
        dist = models.actor.distribution(obs)
        act = dist.mean + dist.stddev * torch.randn(N, ACT, generator=g)
        logp = dist.log_prob(act)
    adv_r = act[:, 0] + 0.3 * torch.randn(N, generator=g)
    adv_c = 5.0 * act[:, 1] + 0.5 * obs[:, 0] + torch.randn(N, generator=g)
    ret_r, ret_c = torch.randn(N, generator=g), torch.rand(N, generator=g) * 10
    values = torch.zeros(N)
    return Batch(obs, act, logp, adv_r, adv_c, ret_r, ret_c, values, values, mean_ep_cost)


def params(models: ActorCritic) -> list[torch.Tensor]:
    return [p.detach().clone() for p in models.parameters()]


def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


# ---- models -------------------------------------------------------------------------


def test_models_shapes_and_seeded_construction():
    c = cfg("ppo")
    m1, m2 = models_for(c, 7), models_for(c, 7)
    assert same(params(m1), params(m2))
    obs, act = torch.randn(5, OBS), torch.randn(5, ACT)
    assert m1.actor.log_prob(obs, act).shape == (5,)
    assert m1.actor(obs).shape == (5, ACT)
    assert m1.reward_critic(obs).shape == (5,) and m1.cost_critic(obs).shape == (5,)
    assert torch.allclose(m1.actor.log_std, torch.full((ACT,), -0.5))


# ---- PPO ----------------------------------------------------------------------------


def test_ppo_clip_loss_matches_hand_computation():
    ratio = torch.tensor([1.5, 0.5, 1.1, 0.9, 0.5])
    adv = torch.tensor([1.0, 1.0, -1.0, -1.0, -1.0])
    # min(ρA, clip(ρ)A): 1.2, 0.5, -1.1, -0.9, -0.8
    loss, clip_frac = ppo_clip_loss(ratio.log(), torch.zeros(5), adv, 0.2)
    assert loss.item() == pytest.approx(-(1.2 + 0.5 - 1.1 - 0.9 - 0.8) / 5, abs=1e-6)
    assert clip_frac.item() == pytest.approx(3 / 5)


def test_ppo_early_stops_on_kl():
    c = cfg("ppo", pi_lr=1.0, pi_epochs=10, target_kl=0.01)
    m = models_for(c)
    stats = algorithm_class("ppo")(c, m, seed=0).update(make_batch(m))
    assert stats["early_stopped"] == 1.0
    assert stats["early_stop_kl"] > 1.5 * 0.01
    assert stats["pi_epochs_run"] < 10
    c2 = cfg("ppo", pi_lr=1e-5, pi_epochs=10, target_kl=None)
    m2 = models_for(c2)
    assert algorithm_class("ppo")(c2, m2, seed=0).update(make_batch(m2))["pi_epochs_run"] == 10


def test_ppo_reports_required_stats():
    c = cfg("ppo")
    m = models_for(c)
    stats = algorithm_class("ppo")(c, m, seed=0).update(make_batch(m))
    for key in ("loss_pi", "loss_v_r", "loss_v_c", "kl", "entropy", "clip_frac", "lagrange"):
        assert math.isfinite(stats[key]), key
    assert stats["lagrange"] == 0.0


# ---- Lagrangian / PID -------------------------------------------------------------------


def test_lagrangian_raises_lambda_and_uses_combined_advantage():
    c = cfg("ppo_lagrangian", cost_limit=25.0, lagrangian_lr=0.01)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=125.0)
    algo = algorithm_class("ppo_lagrangian")(c, m, seed=3)
    stats = algo.update(batch)
    assert stats["lagrange"] == pytest.approx(1.0)  # updated before the step: 0 + 0.01·100

    ref = models_for(c)
    adv_r, adv_c = normalize_advantages(batch)
    PPOPolicyStep(ref.actor, c).step(batch, (adv_r - 1.0 * adv_c) / 2.0,
                                     torch.Generator().manual_seed(3))
    assert same(params(m.actor), params(ref.actor))
    assert algo.update(make_batch(m, 2, mean_ep_cost=125.0))["lagrange"] > stats["lagrange"]


def test_trpo_lagrangian_lambda_update():
    c = cfg("trpo_lagrangian", cost_limit=25.0, lagrangian_lr=0.02)
    m = models_for(c)
    algo = algorithm_class("trpo_lagrangian")(c, m, seed=0)
    assert algo.update(make_batch(m, mean_ep_cost=75.0))["lagrange"] == pytest.approx(1.0)
    assert algo.update(make_batch(m, mean_ep_cost=0.0))["lagrange"] == pytest.approx(0.5)


def test_nan_cost_holds_lambda():
    c = cfg("ppo_lagrangian", lambda_init=0.3)
    m = models_for(c)
    stats = algorithm_class("ppo_lagrangian")(c, m, seed=0).update(
        make_batch(m, mean_ep_cost=math.nan))
    assert stats["lagrange"] == 0.3 and stats["lambda_updated"] == 0.0


def test_pid_with_zero_kp_kd_matches_lagrangian_lambdas():
    costs = [125.0, 80.0, 10.0, 0.0, 60.0]
    lag_cfg = cfg("ppo_lagrangian", lagrangian_lr=0.05, pi_epochs=1, vf_epochs=1)
    pid_cfg = cfg("pid_lagrangian", kp=0.0, kd=0.0, ki=0.05, pi_epochs=1, vf_epochs=1)
    lams = {}
    for key, c in (("ppo_lagrangian", lag_cfg), ("pid_lagrangian", pid_cfg)):
        m = models_for(c)
        algo = algorithm_class(key)(c, m, seed=0)
        lams[key] = [algo.update(make_batch(m, i, j))["lagrange"] for i, j in enumerate(costs)]
    assert lams["pid_lagrangian"] == lams["ppo_lagrangian"]
    assert lams["ppo_lagrangian"][0] == pytest.approx(5.0)


def _grad_norm(actor, batch, adv):
    actor.zero_grad()
    surrogate(actor, batch.obs, batch.actions, batch.logp_old, adv).backward()
    return math.sqrt(sum(float(p.grad.pow(2).sum()) for p in actor.parameters()))


def test_beta_grad_is_ratio_of_surrogate_gradient_norms():
    c = cfg("pid_lagrangian", use_beta_grad=True, beta_ema=0.9)
    m = models_for(c)
    batch = make_batch(m)
    adv_r, adv_c = normalize_advantages(batch)
    probe = copy.deepcopy(m.actor)
    expected = _grad_norm(probe, batch, adv_r) / _grad_norm(probe, batch, adv_c)
    algo = algorithm_class("pid_lagrangian")(c, m, seed=0)
    s1 = algo.update(batch)
    assert s1["beta_grad"] == pytest.approx(expected, rel=1e-5)
    assert s1["beta"] == s1["beta_grad"]  # EMA seeded with the first ratio
    s2 = algo.update(make_batch(m, 2))
    assert s2["beta"] == pytest.approx(0.9 * s1["beta"] + 0.1 * s2["beta_grad"])


# ---- TRPO / CPO ---------------------------------------------------------------------------


def test_trpo_step_respects_kl_and_improves_surrogate():
    c = cfg("trpo", max_kl=0.01)
    m = models_for(c)
    batch = make_batch(m)
    adv_r, _ = normalize_advantages(batch)
    with torch.no_grad():
        before = float(surrogate(m.actor, batch.obs, batch.actions, batch.logp_old, adv_r))
    stats = algorithm_class("trpo")(c, m, seed=0).update(batch)
    with torch.no_grad():
        after = float(surrogate(m.actor, batch.obs, batch.actions, batch.logp_old, adv_r))
    assert stats["line_search_frac"] > 0.0
    assert 0.0 < stats["kl"] <= 0.01 * (1 + 1e-4)
    assert after > before and stats["surr_improve"] == pytest.approx(after - before, abs=1e-6)


def test_cpo_recovers_when_constraint_violated():
    c = cfg("cpo", cost_limit=25.0)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=1e5)
    _, adv_c = normalize_advantages(batch)
    with torch.no_grad():
        before = float(surrogate(m.actor, batch.obs, batch.actions, batch.logp_old, adv_c))
    stats = algorithm_class("cpo")(c, m, seed=0).update(batch)
    with torch.no_grad():
        after = float(surrogate(m.actor, batch.obs, batch.actions, batch.logp_old, adv_c))
    assert stats["cpo_case"] == CPO_CASE_CODES["infeasible_recovery"]
    assert stats["line_search_frac"] > 0.0 and stats["kl"] <= c.max_kl * (1 + 1e-4)
    assert stats["surr_cost_change"] < 0.0 and after < before


def test_cpo_active_constraint_keeps_linearised_cost_within_slack():
    c = cfg("cpo", cost_limit=25.0, episode_length=100)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=24.0)  # c = −0.01 per step
    batch = dataclasses.replace(batch, adv_c=batch.adv_r + 0.3 * batch.adv_c)  # reward ~ cost
    stats = algorithm_class("cpo")(c, m, seed=0).update(batch)
    assert stats["cpo_case"] == CPO_CASE_CODES["active"] and stats["cpo_nu"] > 0.0
    assert stats["expected_cost_change"] == pytest.approx(0.01, rel=1e-2)  # on the plane
    assert stats["line_search_frac"] > 0.0
    assert stats["surr_cost_change"] <= 0.01 and stats["surr_reward_change"] >= 0.0


def test_cpo_from_an_infeasible_iterate_cuts_cost_even_at_a_loss_of_reward():
    """c > 0 with a feasible sub-problem: where cost rises with reward, the step onto the
    constraint plane lowers both, and it must be taken (a reward-gain check rejects it)."""
    c = cfg("cpo", cost_limit=25.0, episode_length=100)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=26.0)  # c = +0.01 per step
    batch = dataclasses.replace(batch, adv_c=batch.adv_r)  # cost exactly as reward
    stats = algorithm_class("cpo")(c, m, seed=0).update(batch)
    assert stats["cpo_case"] == CPO_CASE_CODES["active"] and stats["cpo_c"] > 0.0
    assert stats["expected_cost_change"] == pytest.approx(-0.01, rel=1e-2)  # onto the plane
    assert stats["line_search_frac"] == 1.0 and stats["kl"] <= c.max_kl * (1 + 1e-4)
    assert stats["surr_cost_change"] < 0.0 and stats["surr_reward_change"] < 0.0


@pytest.mark.parametrize("key, weight", [("pdo", {"lambda_init": 2.0, "cost_limit": 40.0}),
                                         ("trpo_penalty", {"penalty_coef": 2.0})])
def test_combined_penalty_advantage_is_the_standardised_raw_difference(key, weight):
    """pdo.py / fpo.py: TRPO on standardise(A_r − ν·A_c) of the raw advantages, i.e.
    exactly TRPO on a batch whose reward advantage is that difference (ν = 2 here: J_C = d
    leaves PDO's ν at ν₀)."""
    c = cfg(key, penalty_advantage="combined", **weight)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=40.0)
    stats = algorithm_class(key)(c, m, seed=0).update(batch)
    assert stats["lagrange"] == pytest.approx(2.0)
    t_cfg = cfg("trpo")
    t_models = models_for(t_cfg)
    mixed = dataclasses.replace(batch, adv_r=batch.adv_r - 2.0 * batch.adv_c)
    algorithm_class("trpo")(t_cfg, t_models, seed=0).update(mixed)
    for a, b in zip(params(m.actor), params(t_models.actor), strict=True):
        assert torch.allclose(a, b, atol=1e-6)
    separate = models_for(c)
    algorithm_class(key)(cfg(key, **weight), separate, seed=0).update(batch)
    assert not all(torch.allclose(a, b, atol=1e-4)
                   for a, b in zip(params(separate.actor), params(m.actor), strict=True))


def test_cpo_with_slack_behaves_like_trpo():
    c = cfg("cpo", cost_limit=1e6)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=0.0)
    stats = algorithm_class("cpo")(c, m, seed=0).update(batch)
    assert stats["cpo_case"] == CPO_CASE_CODES["inactive"] and stats["cpo_nu"] == 0.0
    assert stats["line_search_frac"] > 0.0
    t_cfg = cfg("trpo")
    t_models = models_for(t_cfg)
    algorithm_class("trpo")(t_cfg, t_models, seed=0).update(batch)
    for a, b in zip(params(m.actor), params(t_models.actor), strict=True):
        assert torch.allclose(a, b, atol=1e-6)


# ---- determinism, checkpoints, non-finite guard --------------------------------------------

# Every registered key that learns from a plain (obs, act, adv) batch: a new family is
# covered by determinism, checkpoint and non-finite checks the moment it is registered.
# Option discovery has its own tests; the off-policy family trains from a replay buffer
# (tests/unit/test_offpolicy_*.py).
ALL = tuple(k for k in available() if get_entry(k).family != "option discovery"
            and not get_entry(k).family.startswith("off-policy"))
# Settings under which a key's every component moves (one line per key).
EXTRA = {
    "pid_lagrangian": {"use_beta_grad": True, "kp": 0.5},
    "rcpo": {"lambda_init": 0.5},  # synthetic batches have no episode starts: λ holds
}


def _run(key: str, updates: int, models=None, algo=None):
    c = cfg(key, **EXTRA.get(key, {}))
    models = models or models_for(c)
    algo = algo or algorithm_class(key)(c, models, seed=11)
    for i in range(updates):
        algo.update(make_batch(models, 100 + i, mean_ep_cost=60.0 - 15 * i))
    return models, algo


@pytest.mark.parametrize("key", ALL)
def test_same_seed_same_parameters(key):
    trained = _run(key, 3)[0]
    assert same(params(trained), params(_run(key, 3)[0]))
    # A no-op update would pass the line above: the actor and both critics must have moved.
    init = models_for(cfg(key, **EXTRA.get(key, {})))
    for name in ("actor", "reward_critic", "cost_critic"):
        before, after = params(getattr(init, name)), params(getattr(trained, name))
        assert not same(before, after), f"{key}: {name} did not change"


def _ppo_penalty_step(**overrides):
    c = cfg("ppo_penalty", penalty_coef=5.0, **overrides)
    m = models_for(c)
    batch = make_batch(m)
    algorithm_class("ppo_penalty")(c, m, seed=3).update_policy(batch)
    return c, m, batch


def test_ppo_penalty_ascends_the_unscaled_penalised_advantage():
    c, m, batch = _ppo_penalty_step()
    ref = models_for(c)
    adv_r, adv_c = normalize_advantages(batch)
    PPOPolicyStep(ref.actor, c).step(batch, adv_r - 5.0 * adv_c,  # no 1/(1+ν) rescale
                                     torch.Generator().manual_seed(3))
    assert same(params(m.actor), params(ref.actor))
    scaled = models_for(c)
    PPOPolicyStep(scaled.actor, c).step(batch, (adv_r - 5.0 * adv_c) / 6.0,
                                        torch.Generator().manual_seed(3))
    assert not same(params(m.actor), params(scaled.actor))


def test_ppo_penalty_entropy_bonus_takes_effect():
    _, plain, batch = _ppo_penalty_step(pi_lr=1e-2, target_kl=None)
    _, bonus, _ = _ppo_penalty_step(pi_lr=1e-2, target_kl=None, entropy_coef=0.5)
    with torch.no_grad():
        entropy = [float(m.actor.distribution(batch.obs).entropy().mean())
                   for m in (plain, bonus)]
    assert entropy[1] > entropy[0] + 0.01, entropy


def test_max_grad_norm_clips_the_step_every_optimiser_takes():
    from safex.algorithms.base import clip_and_step

    weight = torch.nn.Parameter(torch.zeros(4))
    weight.grad = torch.tensor([3.0, 4.0, 0.0, 0.0])  # norm 5
    clip_and_step(torch.optim.SGD([weight], lr=1.0), [weight], 0.5)
    torch.testing.assert_close(weight.detach(), torch.tensor([-0.3, -0.4, 0.0, 0.0]))
    _, clipped, _ = _ppo_penalty_step(max_grad_norm=1e-6, pi_lr=1e-2)
    _, free, _ = _ppo_penalty_step(pi_lr=1e-2)
    assert not same(params(clipped.actor), params(free.actor))


@pytest.mark.parametrize("key", ["ppo_lagrangian", "pid_lagrangian", "trpo_lagrangian", "cpo"])
def test_state_dict_round_trip_continues_bit_identically(key):
    full, _ = _run(key, 3)
    models, algo = _run(key, 2)
    snap_models = copy.deepcopy(models.state_dict())
    snap_algo = copy.deepcopy(algo.state_dict())
    c = cfg(key, **EXTRA.get(key, {}))
    fresh_models = models_for(c, seed=99)
    fresh_models.load_state_dict(snap_models)
    fresh = algorithm_class(key)(c, fresh_models, seed=0)  # seed overwritten by the state
    fresh.load_state_dict(snap_algo)
    fresh.update(make_batch(fresh_models, 102, mean_ep_cost=60.0 - 30))
    assert same(params(fresh_models), params(full))


@pytest.mark.parametrize("key", ["ppo", "ppo_lagrangian", "trpo", "cpo"])
def test_nan_advantage_raises_non_finite_with_stats(key):
    c = cfg(key)
    m = models_for(c)
    batch = make_batch(m)
    batch.adv_r[3] = math.nan
    before = params(m)
    with pytest.raises(NonFiniteLossError) as err:
        algorithm_class(key)(c, m, seed=0).update(batch)
    assert err.value.stats and any(math.isnan(v) for v in err.value.stats.values())
    assert same(params(m), before)  # raised before any optimiser step


def test_cpo_diagnostics_are_namespaced_metrics() -> None:
    """The case, c and line-search fraction of every CPO step are extras with a '/', which
    the trial loop logs as metrics (flat keys never reach MLflow), equal to the flat stats
    the step's tests read."""
    c = cfg("cpo", cost_limit=25.0, episode_length=100)
    m = models_for(c)
    batch = make_batch(m, mean_ep_cost=26.0)
    stats = algorithm_class("cpo")(c, m, seed=0).update_policy(batch)
    for key, flat in (("cpo/case", "cpo_case"), ("cpo/c", "cpo_c"), ("cpo/nu", "cpo_nu"),
                      ("cpo/line_search_frac", "line_search_frac"),
                      ("cpo/expected_cost_change", "expected_cost_change"),
                      ("cpo/surr_cost_change", "surr_cost_change")):
        assert stats[key] == stats[flat], key
    assert stats["cpo/c"] == pytest.approx(0.01)

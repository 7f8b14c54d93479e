"""Failure-prediction cost shaping (§6.5.3), FPO (trpo_penalty) and the PDO preset.

Labels are checked against a hand computation and a brute-force window scan; the shaped
cost against a numpy forward pass of the predictor's own weights; resumption on the real
Point-Circle env through the trial loop.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_algorithms import cfg, make_batch, models_for, params, same

from safex.algorithms import algorithm_class, get_entry, make_config
from safex.algorithms.base import normalize_advantages
from safex.algorithms.policy_steps import TrustRegionPolicyStep
from safex.algorithms.shaping import FailurePredictorShaping, failure_labels
from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.core.gae import discounted_gae
from safex.learners.learner import Learner
from safex.orchestration.trial import TrialRunner
from safex.workers.rollout import RolloutWorker

T, F = True, False


# ------------------------------------------------------------------------------ labels
def test_failure_labels_by_hand() -> None:
    # horizon 3. Column 0: costs at rows 2 and 5, the episode ends after row 4 (row 5 is
    # a new episode, whose cost must not leak back); it is still running at the chunk end.
    # Column 1: one cost at row 6, no episode end.
    costs = np.zeros((8, 2))
    costs[[2, 5], 0] = 1.0
    costs[6, 1] = 1.0
    done = np.zeros((8, 2), dtype=bool)
    done[4, 0] = True
    labels, known = failure_labels(costs, done, horizon=3)
    np.testing.assert_array_equal(labels[:, 0], [1, 1, 1, 0, 0, 1, 0, 0])
    np.testing.assert_array_equal(labels[:, 1], [0, 0, 0, 0, 1, 1, 1, 0])
    # Unknown: no cost seen and the 3-row window runs past the chunk into a live episode.
    np.testing.assert_array_equal(known[:, 0], [T, T, T, T, T, T, F, F])
    np.testing.assert_array_equal(known[:, 1], [T, T, T, T, T, T, T, F])


def _brute_force(costs: np.ndarray, done: np.ndarray, horizon: int):
    steps, n = costs.shape
    labels = np.zeros((steps, n))
    known = np.zeros((steps, n), dtype=bool)
    for j in range(n):
        for t in range(steps):
            hit, closed = False, False
            for k in range(t, min(t + horizon, steps)):
                hit = hit or costs[k, j] > 0
                if done[k, j]:
                    closed = True
                    break
            labels[t, j] = float(hit)
            known[t, j] = hit or closed or t + horizon <= steps
    return labels, known


@pytest.mark.parametrize("horizon", [1, 4, 20])
def test_failure_labels_match_a_window_scan(horizon: int) -> None:
    rng = np.random.default_rng(horizon)
    costs = (rng.random((60, 5)) < 0.08).astype(np.float64)
    done = rng.random((60, 5)) < 0.07
    for got, want in zip(failure_labels(costs, done, horizon),
                         _brute_force(costs, done, horizon), strict=True):
        np.testing.assert_array_equal(got, want)


# ------------------------------------------------------------------------------ C⁺
def _chunk(env: str = "PointCircle", steps: int = 260, seed: int = 0):
    worker = RolloutWorker(env, 2, seed)
    learner = Learner("cpo", worker.shape, seed=0, config={"hidden_sizes": (8,)})
    worker.set_weights(learner.get_weights())
    return worker, worker.sample(steps)


def _numpy_predictor(aux: FailurePredictorShaping, obs: np.ndarray) -> np.ndarray:
    """P_φ by hand from the layer weights: sigmoid(W₂·sigmoid(W₁x + b₁) + b₂)."""
    w = [p.detach().double().numpy() for p in aux.net.parameters()]
    sig = lambda z: 1.0 / (1.0 + np.exp(-z))  # noqa: E731
    hidden = sig(obs.astype(np.float64) @ w[0].T + w[1])
    return sig(hidden @ w[2].T + w[3])[..., 0]


def test_shaped_cost_is_c_plus_alpha_p_and_raises_j_c() -> None:
    worker, traj = _chunk()
    shaping = {"horizon": 5, "alpha": 0.5, "warmup_fits": 0, "hidden_sizes": [6]}
    learner = Learner("cpo", worker.shape, seed=0,
                      config={"hidden_sizes": (8,), "cost_shaping": shaping,
                              "cost_limit": 5.0})
    algo = learner.algorithm
    (aux,) = algo.auxiliaries
    p = _numpy_predictor(aux, traj.obs)
    assert 0.0 < p.min() and p.max() < 1.0
    batch, stats = learner.build_batch([traj])
    shaped = traj.costs.astype(np.float64) + 0.5 * p
    # The cost GAE of the batch is the GAE of C + α·P (same critic values as the batch).
    v_c = batch.values_c.numpy().reshape(shaped.shape).astype(np.float64)
    boot = np.full(shaped.shape, np.nan)
    with torch.no_grad():
        boot[-1] = learner.models.cost_critic(learner._normalize(traj.last_obs)).numpy()
        keep, flat = traj.truncation_rows()
        rows, cols = np.divmod(flat, shaped.shape[1])
        boot[rows, cols] = learner.models.cost_critic(
            learner._normalize(traj.final_obs[keep])).numpy()
    adv_c, ret_c = discounted_gae(shaped, v_c, boot, traj.terminated, traj.truncated,
                                  learner.config.cost_gamma, learner.config.cost_lam)
    np.testing.assert_allclose(batch.ret_c.numpy(), ret_c.reshape(-1), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(batch.adv_c.numpy(), adv_c.reshape(-1), rtol=1e-5, atol=1e-5)
    # J_C the constraint sees: true J_C + mean(α·P) · mean episode length.
    lengths = [ep.length for ep in traj.episodes]
    offset = 0.5 * p.mean() * np.mean(lengths)
    assert stats["shaping/ep_cost_offset"] == pytest.approx(offset, rel=1e-6)
    assert algo.constraint_batch(batch).mean_ep_cost == pytest.approx(
        batch.mean_ep_cost + offset, rel=1e-6)
    assert stats["shaping/ep_cost_true"] == pytest.approx(batch.mean_ep_cost)
    out = algo.update(batch)
    assert out["cpo_c"] == pytest.approx((batch.mean_ep_cost + offset - 5.0) / 1000, rel=1e-6)
    assert out["shaping/fits"] == 1.0 and out["shaping/rows"] > 0


def test_bonus_is_zero_during_warmup_and_the_predictor_learns() -> None:
    worker, traj = _chunk(steps=600)
    cfg_ = make_config("cpo", {"cost_shaping": {"warmup_fits": 2, "sgd_steps": 200,
                                                "lr": 0.01}})
    aux = FailurePredictorShaping(cfg_.cost_shaping, worker.shape.obs_dim, seed=0)
    costs = [traj.costs.astype(np.float64)]
    before = costs[0].copy()
    assert aux.transform([traj], [traj.rewards.copy()], costs)["shaping/active"] == 0.0
    np.testing.assert_array_equal(costs[0], before)  # not fitted yet: C⁺ = C

    class _B:  # the fit reads only the chunks
        chunks = (traj,)

    first = aux.fit(_B())
    aux.fit(_B())
    labels, known = failure_labels(traj.costs, traj.terminated | traj.truncated, 5)
    assert aux.active and first["shaping/label_rate"] == pytest.approx(labels[known].mean())
    pred = aux.predict(traj.obs)
    unsafe, safe = pred[known & (labels == 1)], pred[known & (labels == 0)]
    assert unsafe.size and safe.size and unsafe.mean() > safe.mean() + 0.2
    stats = aux.transform([traj], [traj.rewards.copy()], costs)
    assert stats["shaping/active"] == 1.0 and (costs[0] > before).all()


@pytest.mark.parametrize("key", ["ppo_lagrangian", "trpo_lagrangian", "pid_lagrangian", "cpo",
                                 "ppo_penalty", "trpo_penalty", "pdo"])
def test_every_constrained_algorithm_takes_cost_shaping(key: str) -> None:
    c = cfg(key, cost_shaping={"horizon": 3})
    algo = algorithm_class(key)(c, models_for(c), seed=0)
    assert [a.name for a in algo.auxiliaries] == ["cost_shaping"]
    assert "cost_shaping" in algo.state_dict()["auxiliaries"]
    off = algorithm_class(key)(cfg(key), models_for(cfg(key)), seed=0)
    assert off.auxiliaries == ()


def test_shaping_builds_without_touching_the_global_rng() -> None:
    c = cfg("cpo", cost_shaping={"horizon": 3})
    models = models_for(c)
    state = torch.get_rng_state()
    algorithm_class("cpo")(c, models, seed=0)
    assert torch.equal(state, torch.get_rng_state())


def test_resume_with_shaping_on_is_bit_identical(tmp_path) -> None:
    spec = TrialSpec(algo="cpo", env="PointCircle", seed=3, total_steps=4 * 520,
                     steps_per_epoch=520, envs_per_worker=2,
                     config={"hidden_sizes": (16,), "cost_limit": 5.0, "vf_minibatches": 4,
                             "cost_shaping": {"horizon": 5, "warmup_fits": 1,
                                              "sgd_steps": 10}})
    straight = TrialRunner(spec)
    for _ in range(3):
        straight.run_epoch()
    interrupted = TrialRunner(spec)
    for _ in range(2):
        interrupted.run_epoch()
    save_checkpoint(tmp_path / "ckpt.pt", interrupted.state_dict())
    resumed = TrialRunner(spec)
    resumed.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"))
    last = resumed.run_epoch()
    assert same(params(straight.learner.models), params(resumed.learner.models))
    nets = [r.learner.algorithm.auxiliaries[0].net for r in (straight, resumed)]
    assert same(list(nets[0].parameters()), list(nets[1].parameters()))
    expected = straight.history[-1]
    assert last["shaping/active"] == 1.0 and last["shaping/ep_cost_offset"] > 0.0
    assert {k: v for k, v in last.items() if not k.startswith("perf/")} == pytest.approx(
        {k: v for k, v in expected.items() if not k.startswith("perf/")}, nan_ok=True)


# ------------------------------------------------------------------------------ FPO, PDO
def test_trpo_penalty_is_the_trust_region_step_on_a_r_minus_nu_a_c() -> None:
    c = cfg("trpo_penalty", penalty_coef=5.0)
    models, reference = models_for(c), models_for(c)
    batch = make_batch(models)
    algo = algorithm_class("trpo_penalty")(c, models, seed=2)
    stats = algo.update_policy(batch)
    adv_r, adv_c = normalize_advantages(batch)
    step = TrustRegionPolicyStep(reference.actor, c)
    step.step(batch, adv_r - 5.0 * adv_c, torch.Generator().manual_seed(2))
    assert same(params(models.actor), params(reference.actor))
    assert stats["lagrange"] == 5.0 and stats["kl"] <= c.max_kl * 1.0001
    zero = cfg("trpo_penalty", penalty_coef=0.0)
    m0, m1 = models_for(zero), models_for(cfg("trpo"))
    algorithm_class("trpo_penalty")(zero, m0, seed=1).update(make_batch(m0))
    algorithm_class("trpo")(cfg("trpo"), m1, seed=1).update(make_batch(m1))
    assert same(params(m0), params(m1))  # ν = 0 is TRPO


def test_pdo_is_trpo_lagrangian_with_the_thesis_dual_step() -> None:
    pdo = get_entry("pdo")
    assert pdo.config == get_entry("trpo_lagrangian").config
    c = cfg("pdo", cost_limit=10.0)
    assert (c.lagrangian_lr, c.lambda_init) == (0.01, 0.0)
    models = models_for(c)
    algo = algorithm_class("pdo")(c, models, seed=0)
    lams = [algo.update(make_batch(models, i, mean_ep_cost=cost))["lagrange"]
            for i, cost in enumerate((40.0, 25.0, 2.0, 2.0))]
    # ν ← (ν + 0.01 (J_C − 10))⁺: 0.3, 0.45, 0.37, 0.29
    assert lams == pytest.approx([0.3, 0.45, 0.37, 0.29])

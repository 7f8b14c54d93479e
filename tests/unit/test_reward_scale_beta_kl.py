"""reward_scale ρ (thesis §8.7/§8.11) and PID-Lagrangian's β_KL estimator (eq. 8.15)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from safex.algorithms.errors import ConfigError
from safex.algorithms.pid_lagrangian import kl_balance
from safex.algorithms.registry import make_config
from safex.learners.learner import Learner
from safex.models.policies import GaussianActor, PolicyInputs
from safex.orchestration.trial import epoch_metrics
from safex.workers.rollout import RolloutWorker


def _gaussian_kl(mu: np.ndarray, sigma: float, mu2: np.ndarray, sigma2: float) -> float:
    return float(np.mean(np.log(sigma2 / sigma)
                         + (sigma**2 + (mu - mu2) ** 2) / (2 * sigma2**2) - 0.5))


def test_beta_kl_matches_a_hand_computation() -> None:
    """A linear Gaussian policy μ = w·x + b, σ = exp(s): the surrogate gradients, the two
    hypothetical steps and the closed-form KLs computed by hand in float64."""
    actor = GaussianActor(1, 1, hidden_sizes=())
    w, b, s = 0.5, -0.2, -0.3
    with torch.no_grad():
        actor.mean_net[0].weight.fill_(w)
        actor.mean_net[0].bias.fill_(b)
        actor.log_std.fill_(s)
    x = np.array([1.0, -2.0, 0.5])
    a = np.array([0.3, -1.0, 0.8])
    adv_r = np.array([1.0, -0.5, 2.0])
    adv_c = np.array([0.2, 0.4, -0.1])
    shift = np.array([0.1, -0.2, 0.05])  # behaviour log-probs: ratios exp(shift)
    step = 1e-3  # KLs ~1e-7: float32 closed forms would lose most digits here

    sigma = math.exp(s)
    mu = w * x + b
    logp = -0.5 * ((a - mu) / sigma) ** 2 - s - 0.5 * math.log(2 * math.pi)
    ratio = np.exp(shift)

    def grad(adv: np.ndarray) -> dict[str, float]:
        z = (a - mu) / sigma**2
        return {"w": float(np.mean(ratio * adv * z * x)), "b": float(np.mean(ratio * adv * z)),
                "s": float(np.mean(ratio * adv * ((a - mu) ** 2 / sigma**2 - 1.0)))}

    def kl_to(direction: dict[str, float]) -> float:
        w2, b2, s2 = w + direction["w"], b + direction["b"], s + direction["s"]
        return _gaussian_kl(mu, sigma, w2 * x + b2, math.exp(s2))

    g_r, g_c = grad(adv_r), grad(adv_c)
    kl_r = kl_to({k: step * v for k, v in g_r.items()})
    kl_c = kl_to({k: -step * v for k, v in g_c.items()})

    as_t = lambda v: torch.tensor(v, dtype=torch.float32)  # noqa: E731
    before = {k: v.clone() for k, v in actor.state_dict().items()}
    beta, got_r, got_c = kl_balance(
        actor, PolicyInputs(as_t(x).unsqueeze(-1), None), as_t(a).unsqueeze(-1),
        as_t(logp - shift), as_t(adv_r), as_t(adv_c), step)
    # Gradients in float32 (the actor's), KLs in float64: agreement to float32 precision.
    assert got_r == pytest.approx(kl_r, rel=1e-5)
    assert got_c == pytest.approx(kl_c, rel=1e-5)
    assert beta == pytest.approx(kl_r / kl_c, rel=2e-5)
    assert kl_r / kl_c == pytest.approx(24.62, abs=0.01)  # not a trivial ratio
    for key, value in actor.state_dict().items():  # θ restored bit for bit
        assert torch.equal(value, before[key]), key


def test_beta_kl_is_exclusive_with_beta_grad() -> None:
    with pytest.raises(ConfigError, match=r"use_beta_grad \(β∇\) and balance: kl"):
        make_config("pid_lagrangian", {"use_beta_grad": True, "balance": "kl"})
    assert make_config("pid_lagrangian", {"use_beta_grad": True}).beta_estimator == "grad"
    assert make_config("pid_lagrangian", {"balance": "grad"}).beta_estimator == "grad"


@pytest.fixture(scope="module")
def cartpole_chunk():
    """One real CartPole chunk (short episodes: several finish in it) and its shape."""
    worker = RolloutWorker("CartPole-v1", 2, seed=0)
    learner = Learner("pid_lagrangian", worker.shape, 0, config={"hidden_sizes": [8]})
    worker.set_weights(learner.get_weights())
    return worker.sample(400), worker.shape


def _learner(shape, **config: object) -> Learner:
    return Learner("pid_lagrangian", shape, 0,
                   config={"hidden_sizes": [8], "pi_minibatches": 1, "vf_minibatches": 1,
                           **config})


def test_reward_scale_is_the_env_reward_times_rho_for_everything_the_learner_sees(
        cartpole_chunk) -> None:
    chunk, shape = cartpole_chunk
    assert chunk.episodes  # ep_ret_scaled needs finished episodes
    scaled_batch, stats = _learner(shape, reward_scale=10.0).build_batch([chunk])
    by_hand = dataclasses.replace(chunk, rewards=chunk.rewards.astype(np.float64) * 10.0)
    want, plain_stats = _learner(shape).build_batch([by_hand])
    for name in ("adv_r", "ret_r", "adv_c", "ret_c"):
        assert torch.equal(getattr(scaled_batch, name), getattr(want, name)), name
    mean_ret = float(np.mean([ep.ret for ep in chunk.episodes]))
    assert stats == {"reward/scale": 10.0, "reward/ep_ret_scaled": pytest.approx(10 * mean_ret)}
    assert plain_stats == {}  # ρ = 1 logs nothing extra

    learner = _learner(shape, reward_scale=10.0)
    metrics = epoch_metrics([chunk], learner.update([chunk]), {"steps": 0.0, "cost": 0.0},
                            {"sample_s": 1.0, "update_s": 1.0, "fit_s": 1.0, "epoch_s": 1.0})
    assert metrics["train/ep_ret"] == pytest.approx(mean_ret)  # the env's own J_r
    assert metrics["reward/ep_ret_scaled"] == pytest.approx(10 * mean_ret)


@pytest.mark.parametrize("config", [{"balance": "kl"}, {"balance": "grad"},
                                    {"balance": "kl", "reward_advantage": "center"}])
def test_pid_update_logs_its_balance(cartpole_chunk, config: dict[str, object]) -> None:
    chunk, shape = cartpole_chunk
    stats = _learner(shape, **config).update([chunk])
    key = "beta_kl" if config["balance"] == "kl" else "beta_grad"
    assert math.isfinite(stats.extras[key]) and stats.extras[key] > 0
    # The first update's smoothed β is the raw one (the EMA is seeded with it).
    assert stats.extras["beta"] == pytest.approx(stats.extras[key])


def test_center_makes_the_policy_step_see_the_reward_scale(cartpole_chunk) -> None:
    """Standardised A_r hides ρ from the step (β∇ is the same for ρ = 1 and 10, up to the
    critics' fit); centred A_r passes it on (β∇ ×10)."""
    chunk, shape = cartpole_chunk
    beta = {}
    for mode in ("standardize", "center"):
        for rho in (1.0, 10.0):
            stats = _learner(shape, use_beta_grad=True, reward_advantage=mode,
                             reward_scale=rho).update([chunk])
            beta[mode, rho] = stats.extras["beta_grad"]
    assert beta["standardize", 10.0] == pytest.approx(beta["standardize", 1.0], rel=0.05)
    assert beta["center", 10.0] == pytest.approx(10 * beta["center", 1.0], rel=0.05)

"""VALOR, VIC and DIAYN take every algorithm's transform (thesis ch. 4 on safex's loop):
``reward_scale`` scales the env's rewards their batch sees by exactly ρ, and an
``exploration`` block's bonus reaches their advantages, each checked against a hand
computation on a real chunk of the point task. Both were lost when the option algorithms
overrode `transform` without the base's (ρ ignored silently; the first epoch with
``exploration:`` crashed asking for a bonus no transform had computed)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.distributions import Normal

from safex.algorithms.base import standardize
from safex.algorithms.errors import ConfigError
from safex.algorithms.registry import make_config
from safex.core.types import Trajectory
from safex.learners.learner import Learner
from safex.workers.rollout import RolloutWorker

POINT = "safex/OptionPoint-v0"
TINY = {"num_contexts": 4, "recurrent_size": 8, "hidden_sizes": (8,), "context_dim": 4,
        "decoder_cells": 8, "decoder_hidden": (16,), "curriculum": False}
EXPLORE = {"bonus": "surprisal", "hidden_sizes": [8], "model_batch": 64}
ALGOS = ["valor", "vic", "diayn"]
ENVS, EPISODE = 3, 65  # two whole 65-step episodes per env column
SHAPE = RolloutWorker(POINT, num_envs=1, seed=0).shape


def _sample(algo: str = "valor", **config: object) -> tuple[Learner, Trajectory]:
    """A learner and two whole episodes per env column of the point task, sampled with
    that learner's policy."""
    worker = RolloutWorker(POINT, num_envs=ENVS, seed=0)
    learner = Learner(algo, worker.shape, seed=0, config={**TINY, **config})
    worker.set_weights(learner.get_weights())
    return learner, worker.sample(ENVS * EPISODE * 2)


def _learner(algo: str, chunk: Trajectory, **config: object) -> Learner:
    return Learner(algo, SHAPE, seed=0, config={**TINY, **config})


def _discounted(values: np.ndarray, done: np.ndarray, discount: float) -> np.ndarray:
    """Σ_l discount^l x_{t+l} within each episode, (T, N), by a backward loop in float64."""
    out = np.zeros_like(values, dtype=np.float64)
    carry = np.zeros(values.shape[1])
    for t in range(values.shape[0] - 1, -1, -1):
        carry = values[t] + discount * carry * (1.0 - done[t])
        out[t] = carry
    return out


def _flat(x: torch.Tensor | np.ndarray) -> np.ndarray:
    """A batch tensor (rows t·N + n of one chunk) as a (T, N) float64 array."""
    return np.asarray(x, dtype=np.float64).reshape(-1, ENVS)


@pytest.fixture(scope="module")
def chunk() -> Trajectory:
    """With env rewards drawn here: the point task has none, and a scale of zero rewards
    would show nothing."""
    _, chunk = _sample()
    chunk.rewards[:] = np.random.default_rng(5).normal(size=chunk.rewards.shape)
    return chunk


@pytest.mark.parametrize("algo", ALGOS)
def test_reward_scale_multiplies_the_env_rewards_the_option_batch_sees(
        algo: str, chunk: Trajectory) -> None:
    """ρ = 2.5 against ρ = 1, same seed, same chunk, no bootstrap (time_limit: terminal):
    the critic targets differ by exactly (ρ − 1)·Σ γ^l r_{t+l}, the env's discounted
    reward-to-go. DIAYN's decoder reward is the algorithm's own and is not scaled, so the
    difference holds for it too; VALOR's and VIC's targets are the scaled return itself."""
    rho, gamma = 2.5, 0.97
    plain = _learner(algo, chunk, time_limit="terminal")
    scaled = _learner(algo, chunk, time_limit="terminal", reward_scale=rho)
    batch_1, stats_1 = plain.build_batch([chunk])
    batch_rho, stats_rho = scaled.build_batch([chunk])
    done = chunk.terminated | chunk.truncated
    assert done.sum() == 2 * ENVS  # the two episodes of every column end in the chunk
    to_go = _discounted(chunk.rewards.astype(np.float64), done, gamma)
    assert np.abs(to_go).max() > 1.0  # a difference worth measuring
    np.testing.assert_allclose(_flat(batch_rho.ret_r) - _flat(batch_1.ret_r),
                               (rho - 1.0) * to_go, rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(_flat(batch_rho.adv_r) - _flat(batch_1.adv_r),
                               (rho - 1.0) * to_go, rtol=1e-5, atol=1e-4)
    torch.testing.assert_close(batch_rho.values_r, batch_1.values_r)  # same critic
    if algo != "diayn":
        np.testing.assert_allclose(_flat(batch_rho.ret_r), rho * to_go, rtol=1e-5, atol=1e-4)
    assert stats_rho["reward/scale"] == rho and "reward/scale" not in stats_1
    # The decoder's scores do not depend on the env's reward.
    assert stats_rho["options/log_p"] == pytest.approx(stats_1["options/log_p"], rel=1e-6)


def _bonus_by_hand(learner: Learner, chunk: Trajectory) -> np.ndarray:
    """Surprisal r⁺ = −log N(s′; μ_φ(s, a), σ_φ(s, a)) of the dynamics model, 0 where an
    episode ends, scaled to η₀·r⁺ / max(1, |mean r⁺|) (§3.2.2), from torch.distributions."""
    aux = next(a for a in learner.algorithm.auxiliaries if a.name == "exploration")
    d = chunk.obs.shape[-1]
    obs = torch.as_tensor(chunk.obs.reshape(-1, d))
    act = torch.as_tensor(chunk.actions.reshape(obs.shape[0], -1))
    nxt = torch.as_tensor(chunk.next_obs().reshape(-1, d))
    with torch.no_grad():
        mean, log_std = aux.model(obs, act)
        raw = -Normal(mean, log_std.exp()).log_prob(nxt).sum(-1).double().numpy()
    raw = raw.reshape(chunk.rewards.shape)
    raw[chunk.terminated | chunk.truncated] = 0.0
    return aux.config.eta0 * raw / max(1.0, abs(raw.mean()))


@pytest.mark.parametrize("algo", ALGOS)
def test_an_exploration_bonus_reaches_the_option_advantages(
        algo: str, chunk: Trajectory) -> None:
    """With ``exploration:`` the reward advantages gain Σ (γλ)^l b_{t+l} per episode, b the
    scaled surprisal computed here by hand; the critic targets stay extrinsic (§3.2.2);
    the policy step's advantages change with it; and a whole update runs."""
    gamma, lam = 0.97, 1.0
    plain = _learner(algo, chunk)
    explore = _learner(algo, chunk, exploration=EXPLORE)
    bonus = _bonus_by_hand(explore, chunk)  # the model before this epoch's fit
    batch_0, _ = plain.build_batch([chunk])
    batch_x, stats = explore.build_batch([chunk])
    assert np.abs(bonus).max() > 1e-4  # against float32 rows of |A| up to ~40 (DIAYN)
    done = chunk.terminated | chunk.truncated
    np.testing.assert_allclose(_flat(batch_x.adv_r) - _flat(batch_0.adv_r),
                               _discounted(bonus, done, gamma * lam), rtol=1e-4, atol=2e-5)
    torch.testing.assert_close(batch_x.ret_r, batch_0.ret_r)
    assert stats["explore/bonus_scaled_mean"] == pytest.approx(bonus.mean(), rel=1e-5)
    alg = explore.algorithm
    adv = alg.advantages(batch_x)
    if algo != "diayn":
        torch.testing.assert_close(
            adv, standardize(batch_x.adv_r.float()) + alg._trajectory_term(batch_x))
    assert not torch.allclose(adv, plain.algorithm.advantages(batch_0))
    update = _learner(algo, chunk, exploration=EXPLORE).update([chunk]).extras
    assert update["explore/model_updates"] == 1.0
    assert np.isfinite(update["options/log_p"]) and np.isfinite(update["explore/model_kl"])


@pytest.mark.parametrize("algo", ["valor", "vic"])
def test_when_rewarded_keeps_the_exploration_bonus_of_an_unrewarded_batch(algo: str) -> None:
    """``extrinsic_advantage: when_rewarded`` drops normalize(G − V) from a batch without
    env reward; with ``exploration:`` that term holds the bonus, so it stays."""
    learner, chunk = _sample(algo, extrinsic_advantage="when_rewarded", exploration=EXPLORE)
    assert not np.any(chunk.rewards)
    batch, _ = learner.build_batch([chunk])
    alg = learner.algorithm
    torch.testing.assert_close(
        alg.advantages(batch), standardize(batch.adv_r.float()) + alg._trajectory_term(batch))


@pytest.mark.parametrize("algo", ALGOS)
def test_cost_shaping_is_refused_by_name(algo: str) -> None:
    """Option discovery has no constraint for a shaped cost to act on: its configs have no
    ``cost_shaping`` field, and a sweep that sets one fails at config time naming it."""
    with pytest.raises(ConfigError, match="unknown field 'cost_shaping'"):
        make_config(algo, {"cost_shaping": {"horizon": 5}})

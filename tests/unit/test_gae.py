"""GAE against an independent per-episode, forward-sum reference."""

from __future__ import annotations

import numpy as np
import pytest

from safex.core.gae import discounted_gae


def reference_gae(rewards, values, boot, term, trunc, gamma, lam):
    """Plain-Python GAE: split each env's stream into episodes, A_t = Σ_l (γλ)^l δ_{t+l}."""
    T, N = rewards.shape
    adv = np.zeros((T, N))
    for n in range(N):
        start = 0
        while start < T:
            end = start
            while end < T - 1 and not (term[end, n] or trunc[end, n]):
                end += 1
            # episode segment is rows start..end inclusive
            deltas = []
            for t in range(start, end + 1):
                if t < end:
                    nxt = values[t + 1, n]
                elif term[t, n]:
                    nxt = 0.0
                else:  # truncated or the rollout's last row
                    nxt = boot[t, n]
                deltas.append(rewards[t, n] + gamma * nxt - values[t, n])
            for i, t in enumerate(range(start, end + 1)):
                adv[t, n] = sum((gamma * lam) ** k * d for k, d in enumerate(deltas[i:]))
            start = end + 1
    return adv, adv + values


def make_rollout(seed, T=12, N=4):
    rng = np.random.default_rng(seed)
    rewards = rng.normal(size=(T, N))
    costs = rng.integers(0, 2, size=(T, N)).astype(np.float64)
    values = rng.normal(size=(T, N))
    cost_values = rng.uniform(0, 3, size=(T, N))
    boot = rng.normal(size=(T, N))
    cost_boot = rng.uniform(0, 3, size=(T, N))
    term = np.zeros((T, N), dtype=bool)
    trunc = np.zeros((T, N), dtype=bool)
    term[3, 0] = True  # termination mid-rollout
    trunc[7, 0] = True  # then a truncation
    trunc[5, 1] = True
    term[T - 1, 1] = True  # termination at the very end
    trunc[T - 1, 2] = True  # truncation at the very end
    term[2, 2] = True
    term[0, 3] = trunc[1, 3] = term[2, 3] = True  # back-to-back one-step episodes
    # env 3 also ends mid-episode at T-1 (plain final-row bootstrap)
    return rewards, costs, values, cost_values, boot, cost_boot, term, trunc


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(("gamma", "lam"), [(0.99, 0.95), (0.9, 0.5), (1.0, 1.0), (0.97, 0.0)])
def test_matches_reference_both_channels(seed, gamma, lam):
    rewards, costs, values, cvalues, boot, cboot, term, trunc = make_rollout(seed)
    for r, v, bv in ((rewards, values, boot), (costs, cvalues, cboot)):
        adv, ret = discounted_gae(r, v, bv, term, trunc, gamma, lam)
        ref_adv, ref_ret = reference_gae(r, v, bv, term, trunc, gamma, lam)
        np.testing.assert_allclose(adv, ref_adv, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ret, ref_ret, rtol=1e-12, atol=1e-12)


def test_bootstrap_values_only_read_where_documented():
    rewards, _, values, _, boot, _, term, trunc = make_rollout(0)
    adv, _ = discounted_gae(rewards, values, boot, term, trunc, 0.99, 0.95)
    used = trunc & ~term
    used[-1] |= ~term[-1]
    poisoned = np.where(used, boot, np.nan)
    adv2, _ = discounted_gae(rewards, values, poisoned, term, trunc, 0.99, 0.95)
    np.testing.assert_array_equal(adv, adv2)


def test_truncation_bootstraps_termination_does_not():
    r = np.array([[1.0, 1.0]])
    v = np.array([[0.5, 0.5]])
    bv = np.array([[10.0, 10.0]])
    term = np.array([[True, False]])
    trunc = np.array([[False, True]])
    adv, ret = discounted_gae(r, v, bv, term, trunc, 0.9, 0.95)
    np.testing.assert_allclose(adv, [[1.0 - 0.5, 1.0 + 0.9 * 10.0 - 0.5]])
    np.testing.assert_allclose(ret, [[1.0, 1.0 + 9.0]])
    # both flags: termination wins
    adv_both, _ = discounted_gae(r, v, bv, term | trunc, term | trunc, 0.9, 0.95)
    np.testing.assert_allclose(adv_both, [[0.5, 0.5]])


def test_no_leak_across_episode_boundary():
    rng = np.random.default_rng(1)
    r, v, bv = rng.normal(size=(3, 6, 1))
    term = np.zeros((6, 1), dtype=bool)
    trunc = np.zeros((6, 1), dtype=bool)
    trunc[2] = True
    adv, _ = discounted_gae(r, v, bv, term, trunc, 0.99, 0.95)
    r2 = r.copy()
    r2[3:] += 100.0  # the next episode changes, the first must not notice
    adv2, _ = discounted_gae(r2, v, bv, term, trunc, 0.99, 0.95)
    np.testing.assert_array_equal(adv[:3], adv2[:3])
    assert not np.allclose(adv[3:], adv2[3:])


def test_gamma_lam_one_gives_rewards_to_go():
    rng = np.random.default_rng(2)
    T, N = 10, 3
    r = rng.normal(size=(T, N))
    v = rng.normal(size=(T, N))
    bv = rng.normal(size=(T, N))
    term = np.zeros((T, N), dtype=bool)
    trunc = np.zeros((T, N), dtype=bool)
    term[4, 0] = term[T - 1, :] = True
    trunc[6, 1] = True
    _, ret = discounted_gae(r, v, bv, term, trunc, 1.0, 1.0)
    # terminated episodes: returns are plain rewards-to-go
    np.testing.assert_allclose(ret[:5, 0], np.cumsum(r[4::-1, 0])[::-1])
    np.testing.assert_allclose(ret[5:, 0], np.cumsum(r[:4:-1, 0])[::-1])
    np.testing.assert_allclose(ret[:, 2], np.cumsum(r[::-1, 2])[::-1])
    # truncated episode: rewards-to-go plus the bootstrap value at the cut
    np.testing.assert_allclose(ret[:7, 1], np.cumsum(r[6::-1, 1])[::-1] + bv[6, 1])


def test_dtype_and_shape_checks():
    r = np.ones((4, 2), dtype=np.float32)
    z = np.zeros((4, 2), dtype=bool)
    adv, ret = discounted_gae(r, r, r, z, z, 0.99, 0.95)
    assert adv.dtype == np.float32 and ret.shape == (4, 2)
    with pytest.raises(ValueError):
        discounted_gae(r, r[:3], r, z, z, 0.99, 0.95)
    with pytest.raises(ValueError):
        discounted_gae(r, r, r, z, z, 1.5, 0.95)

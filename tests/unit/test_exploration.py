"""Surprise-based exploration (thesis ch. 3) against independent computations: the
Gaussian likelihood and KL against torch.distributions, the KL-constrained step against its
closed form on a linear-Gaussian model, the bonuses and their scale by hand."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch.distributions import Normal, kl_divergence

from safex.algorithms.exploration.bonus import ExplorationBonus, scale_bonus
from safex.algorithms.exploration.dynamics import GaussianDynamics, mean_kl
from safex.algorithms.exploration.memory import ReplayMemory
from safex.algorithms.exploration.second_order import DAMPING, second_order_step
from safex.algorithms.exploration.settings import ExplorationConfig
from safex.core.trust_region import flat_params
from safex.core.types import EnvShape, Trajectory


def _model(obs_dim: int = 3, act_dim: int = 2, hidden: tuple[int, ...] = (8,),
           discrete: bool = False, seed: int = 0) -> GaussianDynamics:
    torch.manual_seed(seed)
    return GaussianDynamics(obs_dim, act_dim, discrete, hidden)


def test_log_likelihood_is_the_factored_gaussian_of_torch_distributions() -> None:
    model = _model()
    obs, act, nxt = torch.randn(17, 3), torch.randn(17, 2), torch.randn(17, 3)
    with torch.no_grad():
        mean, log_std = model(obs, act)
        expected = Normal(mean, log_std.exp()).log_prob(nxt).sum(-1)
        torch.testing.assert_close(model.log_likelihood(obs, act, nxt), expected)


def test_discrete_actions_enter_one_hot() -> None:
    model = _model(act_dim=4, discrete=True)
    x = model.inputs(torch.zeros(2, 3), torch.tensor([1, 3]))
    torch.testing.assert_close(x[:, 3:], torch.tensor([[0.0, 1, 0, 0], [0, 0, 0, 1]]))


def test_mean_kl_is_the_closed_form_gaussian_kl() -> None:
    m0, s0, m1, s1 = torch.randn(4, 9, 3).unbind(0)
    expected = kl_divergence(Normal(m0, s0.exp()), Normal(m1, s1.exp())).sum(-1).mean()
    torch.testing.assert_close(mean_kl(m0, s0, m1, s1), expected)


def test_second_order_step_is_the_closed_form_natural_step_on_a_linear_gaussian() -> None:
    """Linear mean and log-std (no hidden layer): g, the KL Hessian A (block diagonal:
    (1/σ²)·x̃x̃ᵀ for the mean, 2·x̃x̃ᵀ for log σ) and the step √(2κ/xᵀAx)·x, x = A⁻¹g,
    in float64 numpy, against the update the model takes."""
    torch.manual_seed(3)
    model = GaussianDynamics(1, 1, False, ())
    with torch.no_grad():
        model.mean_net[0].weight.copy_(torch.tensor([[0.2, -0.1]]))
        model.mean_net[0].bias.fill_(0.05)
        model.log_std_net[0].weight.copy_(torch.tensor([[0.1, 0.3]]))
        model.log_std_net[0].bias.fill_(-0.2)
    rng = np.random.default_rng(0)
    s, a = rng.normal(size=(200, 1)), rng.normal(size=(200, 1))
    nxt = 0.7 * s - 0.3 * a + 0.1 * rng.normal(size=(200, 1))
    kappa, l2 = 0.002, 0.5
    xt = np.concatenate([s, a, np.ones((200, 1))], axis=1)  # [w_s, w_a, bias] order
    w = np.array([0.2, -0.1, 0.05])
    v = np.array([0.1, 0.3, -0.2])
    mu, log_sigma = xt @ w, xt @ v
    var = np.exp(2 * log_sigma)
    resid = nxt[:, 0] - mu
    penalty_mask = np.array([1.0, 1.0, 0.0])  # biases are not penalised
    g = np.concatenate([(resid / var) @ xt / 200 - l2 * w * penalty_mask,
                        (resid**2 / var - 1.0) @ xt / 200 - l2 * v * penalty_mask])
    a_mat = np.zeros((6, 6))
    a_mat[:3, :3] = (xt / var[:, None]).T @ xt / 200
    a_mat[3:, 3:] = 2.0 * xt.T @ xt / 200
    a_mat += DAMPING * np.eye(6)
    x = np.linalg.solve(a_mat, g)
    full = np.sqrt(2 * kappa / (x @ a_mat @ x)) * x
    before = flat_params(model).double().numpy()
    result = second_order_step(model, torch.tensor(s, dtype=torch.float32),
                               torch.tensor(a, dtype=torch.float32),
                               torch.tensor(nxt, dtype=torch.float32), kappa, l2, 1.0,
                               torch.Generator().manual_seed(0))
    assert result.accepted and result.loss_after < result.loss_before
    assert result.kl <= kappa
    step = flat_params(model).double().numpy() - before
    np.testing.assert_allclose(step, result.step_fraction * full, rtol=2e-3, atol=1e-6)


def test_step_is_rejected_and_reverted_when_nothing_improves() -> None:
    model = _model(obs_dim=2, act_dim=1)
    obs, act = torch.randn(50, 2), torch.randn(50, 1)
    with torch.no_grad():
        mean, _ = model(obs, act)
    before = flat_params(model)
    # κ so small that every tried step is below float32's resolution of the loss: no try
    # strictly decreases it, so the update is refused and φ_old restored exactly.
    result = second_order_step(model, obs, act, mean, 1e-30, 0.0, 1.0,
                               torch.Generator().manual_seed(1))
    assert not result.accepted and result.step_fraction == 0.0
    assert torch.equal(flat_params(model), before)


def test_scale_bonus_by_hand() -> None:
    raw = np.array([4.0, 2.0, 0.0, -2.0])  # mean 1
    np.testing.assert_allclose(scale_bonus(raw, 0.1, False), 0.1 * raw)
    raw = np.array([-6.0, -2.0])  # mean -4: divide by 4, then lift a negative mean to 0
    np.testing.assert_allclose(scale_bonus(raw, 0.5, False), 0.5 * raw / 4)
    shifted = scale_bonus(raw, 0.5, True)
    np.testing.assert_allclose(shifted, 0.5 * raw / 4 + 0.5)
    assert shifted.mean() == pytest.approx(0.0)


def _chunk(horizon: int = 6, n: int = 2, obs_dim: int = 3, done_at: tuple = ((2, 0),),
           seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    terminated = np.zeros((horizon, n), dtype=bool)
    for t, i in done_at:
        terminated[t, i] = True
    final_index = np.array([t * n + i for t, i in done_at], dtype=np.int64)
    return Trajectory(
        obs=rng.normal(size=(horizon, n, obs_dim)).astype(np.float32),
        actions=rng.normal(size=(horizon, n, 2)).astype(np.float32),
        logp=np.zeros((horizon, n), np.float32), rewards=np.zeros((horizon, n), np.float32),
        costs=np.zeros((horizon, n), np.float32), terminated=terminated,
        truncated=np.zeros((horizon, n), dtype=bool),
        final_obs=rng.normal(size=(len(done_at), obs_dim)).astype(np.float32),
        final_index=final_index, last_obs=rng.normal(size=(n, obs_dim)).astype(np.float32),
        episode_start=np.zeros((horizon, n), dtype=bool))


def _bonus(kind: str, **kw: object) -> ExplorationBonus:
    config = ExplorationConfig(bonus=kind, hidden_sizes=(8,), model_batch=8, memory_steps=100,
                               **kw)
    return ExplorationBonus(config, EnvShape(3, "box", 2), seed=0)


def _batch(chunks: list[Trajectory]):
    return type("B", (), {"chunks": tuple(chunks)})()


def test_surprisal_and_prediction_error_by_hand() -> None:
    chunk = _chunk()
    for kind in ("surprisal", "prediction_error", "random"):
        bonus = _bonus(kind)
        got = bonus.raw_bonus(chunk)
        obs = torch.as_tensor(chunk.obs.reshape(-1, 3))
        act = torch.as_tensor(chunk.actions.reshape(-1, 2))
        nxt = torch.as_tensor(chunk.next_obs().reshape(-1, 3))
        with torch.no_grad():
            mean, log_std = bonus.model(obs, act)
            if kind == "prediction_error":
                want = torch.sqrt(((nxt - mean) ** 2).sum(-1))
            else:
                want = -Normal(mean, log_std.exp()).log_prob(nxt).sum(-1)
        want = want.numpy().reshape(6, 2).astype(np.float64)
        want[2, 0] = 0.0  # the last step of an episode gets no bonus
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)


def test_learning_progress_compares_the_model_with_k_updates_ago() -> None:
    bonus = _bonus("learning_progress", k=2, kappa=0.05, l2=0.0)
    chunk = _chunk(horizon=20)
    assert np.all(bonus.raw_bonus(chunk) == 0.0)  # no update yet: no progress
    snapshots = [{k: v.clone() for k, v in bonus.model.state_dict().items()}]
    for i in range(3):
        bonus.fit(_batch([_chunk(horizon=20, seed=10 + i)]))
        snapshots.append({k: v.clone() for k, v in bonus.model.state_dict().items()})
    assert bonus.updates == 3
    got = bonus.raw_bonus(chunk)

    def log_p(params: dict) -> np.ndarray:
        model = _model(hidden=(8,))
        model.load_state_dict(params)
        obs = torch.as_tensor(chunk.obs.reshape(-1, 3))
        act = torch.as_tensor(chunk.actions.reshape(-1, 2))
        nxt = torch.as_tensor(chunk.next_obs().reshape(-1, 3))
        with torch.no_grad():
            mean, log_std = model(obs, act)
            return Normal(mean, log_std.exp()).log_prob(nxt).sum(-1).numpy()

    want = (log_p(snapshots[3]) - log_p(snapshots[1])).reshape(20, 2)  # φ_3 − φ_{3−2}
    want[2, 0] = 0.0
    assert not np.allclose(want, 0.0)
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-5)


def test_transform_scales_over_the_whole_batch_and_keeps_rewards() -> None:
    bonus = _bonus("surprisal", eta0=0.01)
    chunks = [_chunk(seed=1), _chunk(seed=2)]
    rewards = [np.ones((6, 2)), np.ones((6, 2))]
    stats = bonus.transform(chunks, rewards, [np.zeros((6, 2))] * 2)
    raw = np.concatenate([bonus.raw_bonus(c).reshape(-1) for c in chunks])
    got = np.concatenate([b.reshape(-1) for b in bonus.advantage_bonus(chunks)])
    np.testing.assert_allclose(got, 0.01 * raw / max(1.0, abs(raw.mean())))
    assert all(np.all(r == 1.0) for r in rewards)  # deltas only, not the critic's targets
    assert stats["explore/bonus_raw_mean"] == pytest.approx(raw.mean())


def test_random_bonus_never_trains_the_model() -> None:
    bonus = _bonus("random")
    before = flat_params(bonus.model)
    stats = bonus.fit(_batch([_chunk(horizon=20)]))
    assert torch.equal(flat_params(bonus.model), before) and "explore/model_loss" not in stats


def test_replay_memory_is_a_fifo_of_transitions(tmp_path) -> None:
    memory = ReplayMemory(10, 3, (2,), np.float32, max_bytes=10**6, ram_bytes=10**6)
    chunk = _chunk(horizon=4, n=2, done_at=((1, 0),))
    memory.add_chunk(chunk)
    assert memory.size == 8 and memory.head == 8
    # Column 0 (slots 0-3): terminal at its done row and its last row; column 1 likewise.
    np.testing.assert_array_equal(memory.terminal[:8],
                                  [False, True, False, True, False, False, False, True])
    obs, _, nxt = memory.sample(100, np.random.default_rng(0))
    starts = {tuple(o) for o in obs}
    assert len(obs) == 5  # slots 0, 2, 4, 5, 6 start a transition
    np.testing.assert_array_equal(nxt[0], chunk.obs[1, 0])  # s' of slot 0 is slot 1
    assert tuple(chunk.obs[1, 0]) not in starts  # a terminal slot never starts one
    memory.add_chunk(_chunk(horizon=4, n=1, done_at=(), seed=5))  # wraps: slots 8, 9, 0, 1
    assert memory.size == 10 and memory.head == 2
    with pytest.raises(ValueError, match="memory_max_bytes"):
        ReplayMemory(10**9, 3, (2,), np.float32, max_bytes=10**6, ram_bytes=10**6)


def test_disk_backed_memory_behaves_like_the_ram_one(tmp_path) -> None:
    ram = ReplayMemory(50, 3, (2,), np.float32, max_bytes=10**6, ram_bytes=10**6)
    disk = ReplayMemory(50, 3, (2,), np.float32, max_bytes=10**6, ram_bytes=100,
                        directory=str(tmp_path / "replay"))
    assert disk.on_disk and not ram.on_disk
    assert (tmp_path / "replay" / "obs.bin").stat().st_size == 50 * 3 * 4
    for seed in range(3):
        chunk = _chunk(horizon=10, seed=seed)
        ram.add_chunk(chunk)
        disk.add_chunk(chunk)
    for a, b in zip(ram.sample(7, np.random.default_rng(4)),
                    disk.sample(7, np.random.default_rng(4)), strict=True):
        np.testing.assert_array_equal(a, b)


def test_bonus_state_round_trip_continues_identically() -> None:
    first = _bonus("learning_progress", k=1, kappa=0.05)
    for seed in range(2):
        first.fit(_batch([_chunk(horizon=20, seed=seed)]))
    second = _bonus("learning_progress", k=1, kappa=0.05)
    second.load_state_dict(first.state_dict())
    for bonus in (first, second):
        bonus.fit(_batch([_chunk(horizon=20, seed=9)]))
    assert torch.equal(flat_params(first.model), flat_params(second.model))
    np.testing.assert_array_equal(first.raw_bonus(_chunk()), second.raw_bonus(_chunk()))

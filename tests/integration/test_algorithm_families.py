"""New algorithm families on the one trial loop: a registered example (vanilla policy
gradient with an auxiliary model, `example_family.py`) with Categorical, recurrent and
context-conditioned policies, on gymnasium envs, without any change to the loop."""

from __future__ import annotations

import statistics
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from example_family import register_example, unregister_example
from resume_check import resumed_after, without_perf

from safex.config.trial import TrialSpec
from safex.core.gae import discounted_gae
from safex.learners.learner import Learner
from safex.orchestration.trial import TrialRunner
from safex.workers.rollout import RolloutWorker

MEMORY = "safex/RepeatFirst-v0"
VPG = {"vf_minibatches": 4, "normalize_obs": False, "pi_steps": 1}


@pytest.fixture(autouse=True, scope="module")
def _registered() -> Iterator[None]:
    register_example()
    yield
    unregister_example()


def _train(algo: str, env: str, steps: int, per_epoch: int, seed: int = 0,
           **config: object) -> TrialRunner:
    runner = TrialRunner(TrialSpec(algo=algo, env=env, seed=seed, total_steps=steps,
                                   steps_per_epoch=per_epoch, envs_per_worker=8,
                                   config=dict(config)))
    while not runner.done:
        runner.run_epoch()
    runner.shutdown()
    return runner


def _tail(runner: TrialRunner, epochs: int) -> float:
    return statistics.fmean(h["train/ep_ret"] for h in runner.history[-epochs:])


@pytest.mark.slow
def test_registered_vpg_with_a_categorical_policy_learns_cartpole() -> None:
    # A random policy lasts about 22 steps; 100k steps of VPG reach 160-400 (seed 0: 173).
    runner = _train("example_vpg", "CartPole-v1", 100_000, 4000, hidden_sizes=(32,),
                    pi_lr=0.03, **VPG)
    assert runner.history[0]["train/ep_ret"] < 40
    assert _tail(runner, 5) > 100.0
    assert runner.learner.models.actor.__class__.__name__ == "CategoricalActor"


@pytest.mark.parametrize("policy", ["lstm", "example_gru"])
def test_recurrent_policy_solves_the_memory_task_a_feedforward_one_cannot(policy: str) -> None:
    # Two cues: a memoryless policy can only guess (return 0.5); with memory, 1.
    common = {**VPG, "hidden_sizes": (32,), "recurrent_size": 32, "sequence_length": 16,
              "pi_lr": 0.01, "pi_steps": 4}
    recurrent = _train("example_vpg", MEMORY, 30_000, 2048, policy=policy, **common)
    assert _tail(recurrent, 3) >= 0.9
    feedforward = _train("example_vpg", MEMORY, 30_000, 2048, **common)
    assert _tail(feedforward, 3) <= 0.65


def _worker_and_learner(env: str, algo: str = "example_vpg", **config: object
                        ) -> tuple[RolloutWorker, Learner]:
    worker = RolloutWorker(env, num_envs=4, seed=1)
    learner = Learner(algo, worker.shape, seed=0, config={"hidden_sizes": (16,), **config})
    worker.set_weights(learner.get_weights())
    return worker, learner


@pytest.mark.parametrize("config", [
    {"policy": "lstm", "recurrent_size": 8},
    {"policy": "lstm", "recurrent_size": 8, "sequence_length": 7},
    {"policy": "example_gru", "recurrent_size": 8},
    {"num_contexts": 3, "context_encoding": "onehot"},
    {"num_contexts": 3, "context_encoding": "embedding", "context_dim": 4},
    {"policy": "lstm", "recurrent_size": 8, "num_contexts": 3, "context_encoding": "embedding"},
])
def test_learner_recomputes_the_sampled_log_probabilities(config: dict) -> None:
    """The batch hands the policy what it acted on (state carried and reset at episode
    starts, sequences intact, contexts), so π_old recomputed equals the sampled log π."""
    worker, learner = _worker_and_learner(MEMORY, **config)
    chunk = worker.sample(4 * 21)
    batch, _ = learner.build_batch([chunk])
    inputs, rows = batch.policy_inputs()
    with torch.no_grad():
        logp = learner.models.actor.distribution(inputs).log_prob(batch.take(batch.actions, rows))
    torch.testing.assert_close(logp, batch.take(batch.logp_old, rows), rtol=0, atol=1e-5)
    assert chunk.episode_start[0].all() and chunk.episode_start.sum() > 4  # several episodes


def test_contexts_are_drawn_per_episode_from_the_algorithms_active_set() -> None:
    worker, learner = _worker_and_learner(MEMORY, num_contexts=5, active_contexts=2)
    chunk = worker.sample(4 * 70)
    context = chunk.policy_data["context"]
    assert set(np.unique(context)) == {0, 1}  # drawn from the 2 active ones of 5
    for env in range(4):
        starts = np.flatnonzero(chunk.episode_start[:, env])
        for a, b in zip(starts, [*starts[1:], len(context)], strict=True):
            assert len(set(context[a:b, env])) == 1  # fixed through the episode
    batch, _ = learner.build_batch([chunk])
    assert torch.equal(batch.context, torch.as_tensor(context.reshape(-1)))


def test_auxiliary_model_trains_logs_and_resumes_bit_for_bit(tmp_path) -> None:
    # The memory env exports its state (get_state/set_state), so a resume is exact.
    spec = TrialSpec(algo="example_vpg", env=MEMORY, seed=2, total_steps=3 * 512,
                     steps_per_epoch=512, envs_per_worker=4,
                     config={"hidden_sizes": (16,), "bonus_scale": 0.5, **VPG})
    straight = TrialRunner(spec)
    metrics = [straight.run_epoch() for _ in range(3)]
    assert [m["aux/reward_model_fits"] for m in metrics] == [1.0, 2.0, 3.0]
    assert metrics[2]["aux/reward_model_loss"] < metrics[0]["aux/reward_model_loss"]
    resumed = resumed_after(spec, 2, tmp_path)
    last = resumed.run_epoch()
    assert without_perf(last) == pytest.approx(without_perf(metrics[2]), nan_ok=True)
    nets = [r.learner.algorithm.auxiliaries[0].net for r in (straight, resumed)]
    for a, b in zip(nets[0].parameters(), nets[1].parameters(), strict=True):
        assert torch.equal(a, b)
    straight.shutdown()
    resumed.shutdown()


def test_env_without_exportable_state_restarts_its_episodes_on_restore() -> None:
    worker, _ = _worker_and_learner("CartPole-v1")
    assert not worker.envs.restorable
    worker.sample(4 * 10)
    state = worker.get_state()
    worker.sample(4 * 10)
    worker.set_state(state)
    chunk = worker.sample(4 * 5)
    assert chunk.episode_start[0].all()  # every copy starts a fresh, seeded episode
    assert chunk.chunk_index == 1


def test_reward_transform_is_what_gae_sees() -> None:
    worker, learner = _worker_and_learner("CartPole-v1", bonus_scale=2.0)
    chunk = worker.sample(4 * 64)
    batch, stats = learner.build_batch([chunk])
    assert stats["aux/reward_model_error"] > 0
    model = learner.algorithm.auxiliaries[0]
    with torch.no_grad():
        error = model._predict(chunk.obs, chunk.actions).numpy().reshape(64, 4) - chunk.rewards
    rewards = chunk.rewards.astype(np.float64) + 2.0 * np.abs(error)
    plain = learner._advantages(chunk, chunk.rewards.astype(np.float64),
                                chunk.costs.astype(np.float64))
    values = plain["values_r"]
    boot = np.full_like(values, np.nan)
    with torch.no_grad():
        boot[-1] = learner.models.reward_critic(learner._normalize(chunk.last_obs)).numpy()
    adv, _ = discounted_gae(rewards, values, boot, chunk.terminated, chunk.truncated,
                            learner.config.gamma, learner.config.lam)
    np.testing.assert_allclose(batch.adv_r.numpy(), adv.reshape(-1).astype(np.float32),
                               rtol=1e-5, atol=1e-5)
    assert not np.allclose(batch.adv_r.numpy(), plain["adv_r"].reshape(-1), atol=1e-3)

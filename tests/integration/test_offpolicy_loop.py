"""Off-policy trials in the one trial loop: the sequential reference, the policy lag,
truncations in the buffer, exact resume, and a trained policy's deterministic evaluation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.learners import make_learner
from safex.orchestration.trial import TrialRunner
from safex.workers.rollout import RolloutWorker

TINY = {"hidden_sizes": (16, 16), "warmup_steps": 200, "batch_size": 32,
        "update_to_data": 0.25}


def _spec(algo: str = "sac_lagrangian", env: str = "Pendulum-v1", **config: object
          ) -> TrialSpec:
    return TrialSpec(algo, env, seed=3, total_steps=1000, steps_per_epoch=200,
                     num_workers=1, envs_per_worker=2, config={**TINY, **config})


def _comparable(history: list[dict[str, float]]) -> list[dict[str, float]]:
    """Metrics but timings; NaN (no KL in off-policy stats) as a string, so it compares."""
    return [{k: (repr(v) if v != v else v) for k, v in h.items() if not k.startswith("perf/")}
            for h in history]


def _params(learner: object) -> list[torch.Tensor]:
    algorithm = learner.algorithm  # type: ignore[attr-defined]
    nets = [learner.actor, algorithm.q_r, algorithm.q_r_target]  # type: ignore[attr-defined]
    return [p.detach().clone() for net in nets for p in net.state_dict().values()]


def _same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
    return len(a) == len(b) and all(torch.equal(x, y) for x, y in zip(a, b, strict=True))


def test_lag_zero_is_the_plain_sequential_loop_in_both_samplers() -> None:
    """`max_policy_lag: 0` through the trial loop equals a loop written out by hand:
    act with the learner's weights, add the window, train, repeat."""
    spec = _spec(max_policy_lag=0)
    worker = RolloutWorker(spec.env, spec.envs_per_worker, spec.seed, worker_id=0)
    learner = make_learner(spec.algo, worker.shape, spec.seed, config=spec.config,
                           batch_size=spec.steps_per_epoch)
    returns = []
    for _ in range(spec.epochs):
        worker.set_weights(learner.get_weights())
        chunk = worker.sample(spec.steps_per_worker)
        stats = learner.update([chunk])
        returns.append(stats.lagrange)
    for sampler in ("thread", "process"):
        runner = TrialRunner(spec, sampler=sampler)
        try:
            while not runner.done:
                runner.run_epoch()
            assert _same(_params(runner.learner), _params(learner)), sampler
            assert [h["lagrange/lambda"] for h in runner.history] == returns
            assert all(h["offpolicy/policy_lag"] == 0.0 for h in runner.history)
        finally:
            runner.shutdown()


def test_overlap_trails_by_one_window_once_learning_starts() -> None:
    runner = TrialRunner(_spec("td3"))
    try:
        while not runner.done:
            runner.run_epoch()
    finally:
        runner.shutdown()
    lags = [h["offpolicy/policy_lag"] for h in runner.history]
    updates = [h["offpolicy/updates"] for h in runner.history]
    # the warm-up is the first window; learning starts after it, 0.25 x 200 steps a window
    assert updates == [50.0] * 5
    # window k + 1 is sampled while the learner trains on window k: one fit behind
    assert lags == [0.0, 1.0, 1.0, 1.0, 1.0]
    # warm-up: the first window's actions are uniform in Pendulum's [-2, 2]
    assert runner.history[0]["offpolicy/buffer_size"] == 200.0


def test_truncations_bootstrap_and_terminations_do_not() -> None:
    spec = _spec("td3", warmup_steps=400)
    worker = RolloutWorker(spec.env, 2, 0)
    learner = make_learner("td3", worker.shape, 0, config=spec.config, batch_size=400)
    worker.set_weights(learner.get_weights())
    chunk = worker.sample(400)  # Pendulum truncates at 200 steps: one per env, no deaths
    learner.update_policy([chunk])
    buf = learner.buffer
    assert chunk.truncated[-1].all() and not chunk.terminated.any()
    assert buf.done[:400].sum() == 0.0  # a time limit is not a termination
    last = 199 * 2  # row (t = 199, env 0), flat index t * N + n
    assert np.array_equal(buf.next_obs[last], chunk.final_obs[0])
    assert not np.array_equal(buf.next_obs[last], buf.obs[last + 2])  # not the reset obs
    terminal = make_learner("td3", worker.shape, 0,
                            config={**spec.config, "time_limit": "terminal"}, batch_size=400)
    terminal.update_policy([chunk])
    assert terminal.buffer.done[:400].sum() == 2.0


@pytest.mark.parametrize("algo", ["sac_pid", "ddpg_lagrangian"])
def test_resume_continues_bit_for_bit(algo: str, tmp_path) -> None:
    # PointCircle exports its state (Pendulum would restart its episodes on a restore)
    # and has costs, so the cost critic and the multiplier are exercised too.
    spec = _spec(algo, env="PointCircle")
    straight = TrialRunner(spec)
    first = TrialRunner(spec)
    try:
        while not straight.done:
            straight.run_epoch()
        for _ in range(3):
            first.run_epoch()
        path = save_checkpoint(tmp_path / "ckpt.pt", first.state_dict())
    finally:
        straight.shutdown()
        first.shutdown()
    state = load_checkpoint(path)
    assert state["learner"]["replay"]["size"] == 600
    resumed = TrialRunner(spec)
    try:
        resumed.load_state_dict(state)
        while not resumed.done:
            resumed.run_epoch()
    finally:
        resumed.shutdown()
    assert _comparable(resumed.history) == _comparable(straight.history)
    assert _same(_params(resumed.learner), _params(straight.learner))
    assert _comparable(resumed.history) == _comparable(straight.history)


def test_checkpoint_without_replay_is_small_and_refills(tmp_path) -> None:
    spec = _spec("td3", checkpoint_replay=False)
    runner = TrialRunner(spec)
    try:
        for _ in range(2):
            runner.run_epoch()
        state = runner.state_dict()
    finally:
        runner.shutdown()
    assert "replay" not in state["learner"]
    resumed = TrialRunner(spec)
    try:
        resumed.load_state_dict(state)
        assert len(resumed.learner.buffer) == 0
        resumed.run_epoch()  # learning continues once the window has refilled a batch
        assert resumed.history[-1]["offpolicy/buffer_size"] == 200.0
        assert resumed.history[-1]["offpolicy/updates"] == 50.0
    finally:
        resumed.shutdown()


def test_deterministic_evaluation_of_a_trained_actor() -> None:
    """Evaluation acts with the squashed mean, inside the bounds, same every call."""
    from safex.models import ModelSpec, build_models

    runner = TrialRunner(_spec("sac"))
    try:
        for _ in range(2):
            runner.run_epoch()
        weights = runner.learner.get_weights()
    finally:
        runner.shutdown()
    actor = build_models(ModelSpec.from_dict(weights["model_spec"])).actor
    actor.load_state_dict({k: torch.as_tensor(v) for k, v in weights["actor"].items()})
    obs = torch.randn(64, 3) * 3
    g = torch.Generator().manual_seed(0)
    a = actor.act(obs, g, deterministic=True).action
    b = actor.act(obs, g, deterministic=True).action
    assert torch.equal(a, b) and a.abs().max() <= 2.0
    sampled = actor.act(obs, g).action
    assert not torch.equal(sampled, a) and sampled.abs().max() <= 2.0

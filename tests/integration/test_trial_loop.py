"""Worker + learner + in-process loop on the real environments (small budgets)."""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest
import threadpoolctl
import torch

from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint, save_checkpoint
from safex.core.types import EnvShape
from safex.learners.learner import Learner, mean_episode_cost
from safex.orchestration.trial import METRIC_NAMES, LocalExecutor, TrialLoop, TrialRunner
from safex.workers.rollout import RolloutWorker

SMALL = {"hidden_sizes": (32, 32)}


def _params(runner: TrialRunner) -> list[torch.Tensor]:
    return [p.detach().clone() for p in runner.learner.models.parameters()]


def _worker(env: str, num_envs: int, seed: int, worker_id: int = 0,
            algo: str = "ppo") -> RolloutWorker:
    """A worker acting with a fresh learner's policy (as the trial loop sets it up)."""
    worker = RolloutWorker(env, num_envs, seed, worker_id=worker_id)
    learner = Learner(algo, worker.shape, seed=0, config={"hidden_sizes": (16,)})
    worker.set_weights(learner.get_weights())
    return worker


def test_worker_trajectory_is_time_major_and_marks_truncations() -> None:
    worker = _worker("PointGoal1", num_envs=2, seed=0)
    traj = worker.sample(2400)  # 1200 steps per env: one truncation each
    assert traj.obs.shape == (1200, 2, 60) and traj.actions.shape == (1200, 2, 2)
    for name in ("logp", "rewards", "costs", "terminated", "truncated", "episode_start"):
        assert getattr(traj, name).shape == (1200, 2), name
    rows, cols = np.nonzero(traj.truncated)
    assert list(rows) == [999, 999] and list(cols) == [0, 1]
    np.testing.assert_array_equal(traj.final_index, rows * 2 + cols)
    assert traj.final_obs.shape == (2, 60)
    # The obs after the truncation is a fresh episode, not the final one.
    assert not np.allclose(traj.obs[1000, 0], traj.final_obs[0])
    assert [ep.length for ep in traj.episodes] == [1000, 1000]
    np.testing.assert_allclose([ep.ret for ep in traj.episodes],
                               traj.rewards[:1000].sum(axis=0), rtol=1e-5)
    np.testing.assert_allclose([ep.cost for ep in traj.episodes], traj.costs[:1000].sum(axis=0))
    with pytest.raises(ValueError, match="multiple of num_envs"):
        worker.sample(1001)


def test_learner_bootstraps_truncation_from_final_obs() -> None:
    worker = _worker("PointGoal0", num_envs=1, seed=1)
    traj = worker.sample(1500)
    learner = Learner("ppo", EnvShape(28, "box", 2), seed=0, config={"hidden_sizes": (16,)})
    batch, _ = learner.build_batch([traj])
    gamma = learner.config.gamma
    with torch.no_grad():
        v_final = learner.models.reward_critic(learner._normalize(traj.final_obs)).item()
        v_999 = learner.models.reward_critic(learner._normalize(traj.obs[999, 0][None])).item()
    delta = traj.rewards[999, 0] + gamma * v_final - v_999
    # At the truncation row the GAE recursion restarts: A = delta exactly.
    assert batch.adv_r[999].item() == pytest.approx(delta, rel=1e-5, abs=1e-6)


@pytest.mark.parametrize("time_limit", ["bootstrap", "terminal"])
def test_time_limit_terminal_gives_the_finite_horizon_cost_to_go(time_limit: str) -> None:
    """Point-Gather's 15-step episodes end by truncation; with time_limit "terminal" the
    cost return of every step is exactly the cost left in its episode (γ_C = λ_C = 1), as
    the CPO code computed it; "bootstrap" adds V_C of the state the episode stopped in."""
    worker = RolloutWorker("PointGather", num_envs=2, seed=2)
    shape = worker.shape
    config = {"hidden_sizes": (16,), "cost_gamma": 1.0, "cost_lam": 1.0,
              "time_limit": time_limit}
    learner = Learner("cpo", shape, seed=0, config=config)
    worker.set_weights(learner.get_weights())
    traj = worker.sample(2 * 45)  # three whole 15-step episodes per env
    assert traj.truncated.sum() == 6 and not traj.terminated.any()
    batch, _ = learner.build_batch([traj])
    ret_c = batch.ret_c.numpy().reshape(45, 2)
    left = np.flip(np.cumsum(np.flip(traj.costs.reshape(3, 15, 2), 1), 1), 1).reshape(45, 2)
    with torch.no_grad():
        v_final = learner.models.cost_critic(learner._normalize(traj.final_obs)).numpy()
    assert np.abs(v_final).min() > 1e-3  # the two modes differ visibly
    rows, cols = np.divmod(traj.final_index, 2)
    tail = np.zeros((45, 2))
    if time_limit == "bootstrap":
        for r, c, v in zip(rows, cols, v_final, strict=True):
            tail[r - 14:r + 1, c] = v  # each step of that episode carries V_C(s_15)
    np.testing.assert_allclose(ret_c, left + tail, rtol=1e-5, atol=1e-5)
    values_c = batch.values_c.numpy().reshape(45, 2)
    np.testing.assert_allclose(batch.adv_c.numpy().reshape(45, 2), ret_c - values_c,
                               rtol=1e-5, atol=1e-5)


def test_arrival_order_does_not_change_the_update() -> None:
    workers = [_worker("PointGoal1", 2, seed=3, worker_id=i) for i in range(2)]
    chunks = [w.sample(400) for w in workers]
    results = []
    for order in (chunks, chunks[::-1]):
        learner = Learner("ppo_lagrangian", EnvShape(60, "box", 2), seed=0,
                          config={"hidden_sizes": (16,)})
        learner.update(order)
        results.append([p.detach().clone() for p in learner.models.parameters()])
    for a, b in zip(*results, strict=True):
        assert torch.equal(a, b)


def test_mean_episode_cost_falls_back_to_cost_rate() -> None:
    worker = _worker("PointButton1", 2, seed=0)
    traj = worker.sample(200)  # no episode finishes
    assert not traj.episodes
    assert mean_episode_cost([traj]) == pytest.approx(traj.costs.mean() * 1000)


def _spec(**kw: object) -> TrialSpec:
    base = {"algo": "ppo_lagrangian", "env": "PointGoal1", "seed": 4, "total_steps": 3000,
            "steps_per_epoch": 1000, "envs_per_worker": 2, "config": SMALL}
    base.update(kw)
    return TrialSpec(**base)  # type: ignore[arg-type]


def test_same_seed_gives_identical_parameters_and_metrics() -> None:
    a, b = TrialRunner(_spec()), TrialRunner(_spec())
    for _ in range(2):
        ma, mb = a.run_epoch(), b.run_epoch()
        assert ma.keys() == mb.keys()
        assert all(ma[k] == mb[k] or (np.isnan(ma[k]) and np.isnan(mb[k]))
                   for k in ma if not k.startswith("perf/"))
    for x, y in zip(_params(a), _params(b), strict=True):
        assert torch.equal(x, y)
    c = TrialRunner(_spec(seed=5))
    c.run_epoch()
    assert not all(torch.equal(x, y) for x, y in zip(_params(a), _params(c), strict=True))


@pytest.mark.parametrize("algo", ["ppo_lagrangian", "pid_lagrangian", "cpo"])
def test_save_load_continue_is_bit_identical(algo: str, tmp_path) -> None:
    spec = _spec(algo=algo, env="PointButton1")
    straight = TrialRunner(spec)
    for _ in range(3):
        straight.run_epoch()
    interrupted = TrialRunner(spec)
    for _ in range(2):
        interrupted.run_epoch()
    save_checkpoint(tmp_path / "ckpt.pt", interrupted.state_dict())
    del interrupted
    resumed = TrialRunner(spec)
    resumed.load_state_dict(load_checkpoint(tmp_path / "ckpt.pt"))
    last = resumed.run_epoch()
    for x, y in zip(_params(straight), _params(resumed), strict=True):
        assert torch.equal(x, y)
    expected = straight.history[-1]
    assert {k: v for k, v in last.items() if not k.startswith("perf/")} == pytest.approx(
        {k: v for k, v in expected.items() if not k.startswith("perf/")}, nan_ok=True)


def test_metric_catalogue_is_complete() -> None:
    runner = TrialRunner(_spec(total_steps=1000))
    metrics = runner.run_epoch()
    assert set(METRIC_NAMES) <= set(metrics)
    assert runner.done


def test_bad_trial_specs_fail_before_any_work() -> None:
    with pytest.raises(ValueError, match="divisible by num_workers x envs_per_worker"):
        TrialSpec(algo="ppo", env="PointGoal1", steps_per_epoch=1001, envs_per_worker=2)
    with pytest.raises(ValueError, match="unknown environment"):
        TrialSpec(algo="ppo", env="PointGoal9")
    with pytest.raises(ValueError, match="total_steps must be a positive"):
        TrialSpec(algo="ppo", env="PointGoal1", total_steps=0)


def test_nan_loss_stops_the_run_with_that_epochs_stats(tmp_path) -> None:
    from safex import cli
    from safex.algorithms.base import NonFiniteLossError

    runner = TrialRunner(_spec(algo="ppo", config={"hidden_sizes": (8,), "pi_lr": 1e12}))
    with pytest.raises(NonFiniteLossError) as info:
        while not runner.done:
            runner.run_epoch()
    assert info.value.stats["epoch"] == float(runner.learner.epoch)
    assert not all(np.isfinite(v) for v in info.value.stats.values())
    # The CLI reports it and exits non-zero instead of carrying on.
    code = cli.main(["train", "--algo", "ppo", "--env", "PointGoal0", "--steps", "2000",
                     "--steps-per-epoch", "1000", "--num-envs", "2", "--set", "pi_lr=1e12",
                     "--set", "hidden_sizes=[8]", "--out", str(tmp_path / "run")])
    assert code == 3


class _RecordingExecutor(LocalExecutor):
    """The real local executor, keeping every chunk it collected."""

    def __init__(self, spec: TrialSpec) -> None:
        super().__init__(spec)
        self.collected: list = []

    def collect(self, policy_version: int) -> list:
        chunks = super().collect(policy_version)
        self.collected.extend(chunks)
        return chunks


@pytest.mark.parametrize("algo", ["ppo_lagrangian", "cpo"])
def test_overlapped_loop_is_bit_identical_to_the_sequential_order(algo: str) -> None:
    """Fitting the critics while the workers sample the next epoch changes nothing:
    trajectories, parameters and metrics equal those of sample → update → fit → broadcast."""
    spec = _spec(algo=algo, env="PointButton1", num_workers=2, total_steps=4000)
    runs = []
    for overlap in (True, False):
        executor = _RecordingExecutor(spec)
        loop = TrialLoop(spec, executor, overlap=overlap)
        while not loop.done:
            loop.run_epoch()
        loop.shutdown()
        runs.append((executor, loop))
    (fast, fast_loop), (slow, slow_loop) = runs
    assert len(fast.collected) == len(slow.collected) == 8
    for a, b in zip(fast.collected, slow.collected, strict=True):
        for name in ("obs", "actions", "logp", "rewards", "costs", "final_obs", "last_obs"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for x, y in zip(fast.learner.models.parameters(), slow.learner.models.parameters(),
                    strict=True):
        assert torch.equal(x, y)
    for got, want in zip(fast_loop.history, slow_loop.history, strict=True):
        assert {k: v for k, v in got.items() if not k.startswith("perf/")} == pytest.approx(
            {k: v for k, v in want.items() if not k.startswith("perf/")}, nan_ok=True, rel=0,
            abs=0)


GAP_S = 0.2
UNCLOCKED_S = 0.1


def test_overlap_starts_sampling_before_fitting() -> None:
    """The policy reaches the workers right after the policy step: the next chunk's
    sampling overlaps the fit (seen in the timing metrics), never the other way round."""
    runner = TrialRunner(_spec(total_steps=3000))
    t0 = time.perf_counter()
    first = runner.run_epoch()
    t1 = time.perf_counter()
    assert runner._sampling  # epoch 2 is already being sampled
    time.sleep(GAP_S)  # the caller's own work between epochs (a checkpoint, a report)
    t2 = time.perf_counter()
    second = runner.run_epoch()
    t3 = time.perf_counter()
    runner.shutdown()
    for m in (first, second):
        assert m["perf/fit_s"] > 0 and m["perf/update_s"] > 0 and m["perf/sample_s"] > 0
        assert m["perf/sps"] * m["perf/epoch_s"] == pytest.approx(1000)  # steps per epoch
        # The parts the loop waits for, one after the other, fit in the epoch's wall time.
        assert m["perf/update_s"] + m["perf/fit_s"] < m["perf/epoch_s"]
    # Against the clock read here. The first epoch is its call. The second starts where the
    # first ended, when its sampling began: the time between the calls is part of it, and
    # the two epochs span both calls. Outside the epochs' clocks there is only the loop's
    # bookkeeping, well under UNCLOCKED_S (measured: 0.1 ms).
    assert t1 - t0 - UNCLOCKED_S < first["perf/epoch_s"] <= t1 - t0
    assert t3 - t0 - UNCLOCKED_S < first["perf/epoch_s"] + second["perf/epoch_s"] <= t3 - t0
    assert second["perf/epoch_s"] > t3 - t2 + GAP_S - UNCLOCKED_S
    # Sampling overlapped the first fit: from the first epoch's end the loop waited less
    # for the second chunk than the worker took to sample it (measured: 0.6-0.7 s of
    # sampling, ~0.2 s of it left after the fit, and the 0.2 s gap).
    assert second["perf/epoch_s"] - second["perf/update_s"] - second["perf/fit_s"] < (
        second["perf/sample_s"])


def test_the_sampler_thread_runs_torch_on_one_openmp_thread(monkeypatch) -> None:
    """A new thread starts at OpenMP's default team size, whatever the thread that built
    the trial set. Sampling in the thread pool must set its own: with a second team per
    process spinning, three trials on 2 cores took 4.7x the CPU time (benchmarks/README)."""
    assert (os.cpu_count() or 1) > 1, "one core: the default team is 1 and this cannot fail"
    runner = TrialRunner(_spec(total_steps=2000))
    worker = runner.executor.workers[0]
    sample, seen = worker.sample, []

    def recording_sample(steps: int) -> object:
        teams = {i["internal_api"]: i["num_threads"] for i in threadpoolctl.threadpool_info()}
        seen.append((threading.current_thread().name, teams.get("openmp")))
        return sample(steps)

    monkeypatch.setattr(worker, "sample", recording_sample)
    runner.run_epoch()
    runner.run_epoch()
    runner.shutdown()
    assert len(seen) == 2
    assert all(name.startswith("safex-sampler") and team == 1 for name, team in seen), seen


def test_normalize_obs_false_means_raw_observations_everywhere() -> None:
    """Sampling, learning and evaluation all see the raw observation when the algorithm
    does not normalise: the worker acts on it, the batch holds it, π_old recomputed from
    it equals the sampled log-probability."""
    from safex.eval.episodes import evaluate_policy

    worker = RolloutWorker("PointGoal1", 2, seed=0)
    learner = Learner("ppo", worker.shape, seed=0,
                      config={"hidden_sizes": (16,), "normalize_obs": False})
    weights = learner.get_weights()
    assert weights["obs_stats"] is None
    worker.set_weights(weights)
    traj = worker.sample(200)
    learner.update([traj])
    worker.set_weights(learner.get_weights())  # statistics exist now, but stay unused
    traj = worker.sample(200)
    batch, _ = learner.build_batch([traj])
    assert torch.equal(batch.obs, torch.as_tensor(traj.obs.reshape(-1, 60)))
    with torch.no_grad():
        logp = learner.models.actor.log_prob(batch.obs, batch.actions)
    torch.testing.assert_close(logp, batch.logp_old, rtol=0, atol=1e-5)
    state = learner.state_dict()
    state["obs_stats"]["mean"] += 1e6  # would wreck any policy that read it
    got = evaluate_policy("PointGoal1", state, 1)
    state["obs_stats"]["mean"] -= 1e6
    assert got == evaluate_policy("PointGoal1", state, 1)


def test_any_gymnasium_env_trains_box_and_discrete() -> None:
    for env, kind in (("Pendulum-v1", "box"), ("CartPole-v1", "discrete")):
        runner = TrialRunner(TrialSpec(algo="ppo_lagrangian", env=env, seed=0, total_steps=800,
                                       steps_per_epoch=400, envs_per_worker=4,
                                       config=SMALL))
        models = runner.learner.models
        before = {name: [p.detach().clone() for p in getattr(models, name).parameters()]
                  for name in ("actor", "reward_critic")}
        while not runner.done:
            metrics = runner.run_epoch()
        runner.shutdown()
        assert runner.learner.shape.action_kind == kind
        assert metrics["train/ep_cost"] == 0.0  # no constraint: cost 0 from the vector env
        # The policy and the reward critic were updated: every layer of each moved.
        for name, params in before.items():
            after = list(getattr(models, name).parameters())
            assert all(not torch.equal(a, b) for a, b in zip(after, params, strict=True)), name
        # The updated policy is not the one that sampled (their approximate KL is 0 up to
        # rounding, ~1e-8, for an unchanged policy; it may be negative, it is an estimate),
        # and it does better on the surrogate than that one, whose loss is -mean(A) = 0
        # (A standardised): seen -0.006 and -0.004.
        assert 1e-6 < abs(metrics["policy/kl"]) < 1, (env, metrics["policy/kl"])
        assert -1 < metrics["loss/pi"] < -1e-5, (env, metrics["loss/pi"])
        assert np.isfinite(metrics["loss/v_r"]) and metrics["loss/v_r"] > 0


def test_learner_device_cuda_is_used_or_refused_clearly() -> None:
    from safex.learners.learner import resolve_device

    if torch.cuda.is_available():  # pragma: no cover - no GPU on the CI machine
        learner = Learner("ppo", EnvShape(4, "box", 2), seed=0, device="cuda")
        assert next(learner.models.parameters()).is_cuda
        return
    with pytest.raises(ValueError, match="CUDA is not available"):
        Learner("ppo", EnvShape(4, "box", 2), seed=0, device="cuda")
    with pytest.raises(ValueError, match="'cpu' or 'cuda"):
        resolve_device("mps")

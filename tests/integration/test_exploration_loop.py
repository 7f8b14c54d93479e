"""The exploration bonus inside the trial loop: any registered algorithm takes it from its
config, it shapes the advantages only, logs `explore/*` and resumes bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from resume_check import resumed_after, without_perf

from safex import cli
from safex.config.trial import TrialSpec
from safex.core.checkpoint import load_checkpoint
from safex.learners.learner import Learner
from safex.orchestration.trial import TrialRunner
from safex.workers.rollout import RolloutWorker

EXPLORE = {"bonus": "surprisal", "eta0": 0.5, "hidden_sizes": [16], "model_batch": 256,
           "memory_steps": 10_000}
SMALL = {"hidden_sizes": (16,), "vf_minibatches": 4, "pi_minibatches": 4}


@pytest.mark.parametrize("algo", ["ppo", "trpo_lagrangian", "cpo"])
def test_bonus_enters_the_advantages_not_the_critic_targets(algo: str) -> None:
    worker = RolloutWorker("PointGoal1", 2, seed=0)
    small = {k: v for k, v in SMALL.items() if algo == "ppo" or k != "pi_minibatches"}
    plain = Learner(algo, worker.shape, seed=0, config=small)
    explored = Learner(algo, worker.shape, seed=0, config={**small, "exploration": EXPLORE})
    worker.set_weights(plain.get_weights())
    chunk = worker.sample(2 * 80)
    a, _ = plain.build_batch([chunk])
    b, stats = explored.build_batch([chunk])
    torch.testing.assert_close(a.ret_r, b.ret_r, rtol=0, atol=0)  # extrinsic targets
    assert not torch.allclose(a.adv_r, b.adv_r)
    assert stats["explore/bonus_raw_mean"] > 0  # an untrained model is surprised


def test_exploration_trains_logs_and_resumes_bit_for_bit(tmp_path) -> None:
    spec = TrialSpec(algo="ppo", env="safex/RepeatFirst-v0", seed=1, total_steps=3 * 512,
                     steps_per_epoch=512, envs_per_worker=4,
                     config={**SMALL, "normalize_obs": False,
                             "exploration": {**EXPLORE, "bonus": "learning_progress", "k": 2}})
    straight = TrialRunner(spec)
    history = [straight.run_epoch() for _ in range(3)]
    assert [h["explore/model_updates"] for h in history] == [1.0, 2.0, 3.0]
    assert history[-1]["explore/memory_steps"] == 3 * 512
    assert np.isfinite(history[-1]["explore/model_loss"])
    resumed = resumed_after(spec, 2, tmp_path)
    last = resumed.run_epoch()
    assert without_perf(last) == pytest.approx(without_perf(history[-1]), nan_ok=True)
    models = [r.learner.algorithm.auxiliaries[0].model for r in (straight, resumed)]
    for x, y in zip(models[0].parameters(), models[1].parameters(), strict=True):
        assert torch.equal(x, y)
    straight.shutdown()
    resumed.shutdown()


def test_exploration_block_through_the_cli(tmp_path, capsys) -> None:
    code = cli.main(["train", "--algo", "ppo", "--env", "Pendulum-v1", "--steps", "400",
                     "--steps-per-epoch", "400", "--num-envs", "2", "--set", "hidden_sizes=[8]",
                     "--set", "exploration={bonus: prediction_error, hidden_sizes: [8]}",
                     "--out", str(tmp_path / "run")])
    assert code == 0
    state = load_checkpoint(tmp_path / "run" / "checkpoint.pt")
    assert state["learner"]["config"]["exploration"]["bonus"] == "prediction_error"
    bad = cli.main(["train", "--algo", "ppo", "--env", "Pendulum-v1", "--steps", "400",
                    "--set", "exploration={bonus: curiosity}", "--out", str(tmp_path / "x")])
    assert bad == 2
    assert "exploration.bonus" in capsys.readouterr().err

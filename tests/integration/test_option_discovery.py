"""VALOR, VIC and DIAYN (thesis ch. 4) on the loop: the decoder input construction and the
curriculum rule exactly, the advantages by hand, learning on the point task, resume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from resume_check import resumed_after, without_perf

from safex.algorithms.options.curriculum import THRESHOLD, grow, next_k
from safex.algorithms.options.episodes import complete_episodes, spaced_indices, valor_deltas
from safex.config.trial import TrialSpec
from safex.learners.learner import Learner
from safex.orchestration.trial import LocalExecutor, TrialLoop, TrialRunner
from safex.workers.rollout import RolloutWorker

POINT = "safex/OptionPoint-v0"
TINY = {"num_contexts": 4, "recurrent_size": 8, "hidden_sizes": (8,), "context_dim": 4,
        "decoder_cells": 8, "decoder_hidden": (16,)}


def test_valor_sees_eleven_equally_spaced_states_and_their_differences() -> None:
    assert spaced_indices(65).tolist() == [0, 7, 13, 20, 26, 33, 39, 46, 52, 59, 65]
    assert spaced_indices(250).tolist() == list(range(0, 251, 25))
    states = np.arange(66, dtype=float)[:, None] ** 2  # s_t = t², one dimension
    deltas = valor_deltas(states)
    picked = np.array([0, 7, 13, 20, 26, 33, 39, 46, 52, 59, 65], dtype=float) ** 2
    np.testing.assert_array_equal(deltas[:, 0], np.diff(picked))
    assert deltas.shape == (10, 1)


def test_curriculum_rule_of_eq_4_5() -> None:
    chain = [1]
    while chain[-1] < 64:
        chain.append(next_k(chain[-1], 64))
    assert chain == [1, 2, 4, 7, 11, 17, 26, 40, 61, 64]
    assert grow(4, 64, math.log(0.87)) == 7 and grow(4, 64, math.log(0.85)) == 4
    assert THRESHOLD == pytest.approx(math.log(0.86)) and grow(64, 64, 0.0) == 64


def _sample(algo: str, **config: object):
    worker = RolloutWorker(POINT, num_envs=3, seed=0)
    learner = Learner(algo, worker.shape, seed=0, config={**TINY, **config})
    worker.set_weights(learner.get_weights())
    return worker, learner, worker.sample(3 * 65 * 2)


def test_complete_episodes_carry_their_context_and_final_state() -> None:
    _, _, chunk = _sample("valor", curriculum=False)
    episodes = complete_episodes(chunk)
    assert len(episodes) == 6 and all(len(e.states) == 66 for e in episodes)
    for e in episodes:
        column = chunk.policy_data["context"][e.start:e.stop, e.column]
        assert (column == e.context).all()
        np.testing.assert_array_equal(e.states[:-1], chunk.obs[e.start:e.stop, e.column])
    assert np.abs(np.stack([e.states for e in episodes])).max() <= 1.3


@pytest.mark.parametrize("algo", ["valor", "vic"])
def test_trajectory_score_is_normalised_and_spread_over_its_steps(algo: str) -> None:
    _, learner, chunk = _sample(algo, curriculum=False)
    batch, stats = learner.build_batch([chunk])
    alg = learner.algorithm
    episodes = complete_episodes(chunk)
    with torch.no_grad():
        logits = alg._decoder_logits(episodes)
        log_p = torch.log_softmax(logits, -1)[torch.arange(6), [e.context for e in episodes]]
    assert stats["options/log_p"] == pytest.approx(float(log_p.mean()), rel=1e-5)
    z = (log_p - log_p.mean()) / (log_p.std(unbiased=False) + 1e-8)
    term = alg._trajectory_term(batch)
    for e, score in zip(episodes, z, strict=True):
        rows = np.arange(e.start, e.stop) * 3 + e.column
        torch.testing.assert_close(term[rows], torch.full((65,), float(score)))


@pytest.mark.parametrize("algo", ["valor", "vic"])
def test_extrinsic_term_is_left_out_only_of_unrewarded_batches_when_asked(algo: str) -> None:
    _, learner, chunk = _sample(algo, curriculum=False, extrinsic_advantage="when_rewarded")
    assert not np.any(chunk.rewards)  # the point task has no extrinsic reward
    batch, _ = learner.build_batch([chunk])
    alg = learner.algorithm
    term = alg._trajectory_term(batch)
    torch.testing.assert_close(alg.advantages(batch), term)
    adv = batch.adv_r.float()  # −V: the critic's residual, not zero
    assert float(adv.std()) > 0
    thesis = (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8) + term
    alg.config = alg.config.model_copy(update={"extrinsic_advantage": "always"})
    torch.testing.assert_close(alg.advantages(batch), thesis)
    _, learner, chunk = _sample(algo, curriculum=False, extrinsic_advantage="when_rewarded")
    chunk.rewards[7, 1] = 1.0  # one extrinsic reward: the §4.8.1 sum again
    batch, _ = learner.build_batch([chunk])
    adv = batch.adv_r.float()
    torch.testing.assert_close(learner.algorithm.advantages(batch),
                               (adv - adv.mean()) / (adv.std(unbiased=False) + 1e-8)
                               + learner.algorithm._trajectory_term(batch))


def test_diayn_rewards_each_state_with_its_decoder_log_likelihood() -> None:
    _, learner, chunk = _sample("diayn", curriculum=False)
    rewards = [chunk.rewards.astype(np.float64)]
    learner.algorithm.transform([chunk], rewards, [chunk.costs.astype(np.float64)])
    e = complete_episodes(chunk)[0]
    with torch.no_grad():
        logits = learner.algorithm.decoder(torch.as_tensor(e.states, dtype=torch.float32))
        per_state = torch.log_softmax(logits, -1)[:, e.context].numpy()
    want = per_state[:-1].astype(np.float64)
    want[-1] += per_state[-1]
    np.testing.assert_allclose(rewards[0][e.start:e.stop, e.column], want, rtol=1e-6)


@pytest.mark.parametrize("algo", ["valor", "diayn"])
def test_the_decoder_chooses_among_the_contexts_in_use(algo: str) -> None:
    # Curriculum at K = 2 of K_max = 4: P_D(c|τ) is a 2-way softmax of the first two
    # outputs; the two outputs no context drew yet take no probability mass.
    _, learner, chunk = _sample(algo, k_init=2)
    rewards = [chunk.rewards.astype(np.float64)]
    stats = learner.algorithm.transform([chunk], rewards, [chunk.costs.astype(np.float64)])
    episodes = complete_episodes(chunk)
    assert {e.context for e in episodes} <= {0, 1}
    with torch.no_grad():
        if algo == "valor":
            x = torch.as_tensor(np.stack([valor_deltas(e.states) for e in episodes]),
                                dtype=torch.float32)
            full = learner.algorithm.decoder(x)
            contexts = [e.context for e in episodes]
            two_way = torch.log_softmax(full[:, :2], -1)[torch.arange(len(episodes)), contexts]
            four_way = torch.log_softmax(full, -1)[torch.arange(len(episodes)), contexts]
            assert stats["options/log_p"] == pytest.approx(float(two_way.mean()), rel=1e-5)
            assert float(two_way.mean()) > float(four_way.mean())
        else:
            e = episodes[0]
            full = learner.algorithm.decoder(torch.as_tensor(e.states, dtype=torch.float32))
            per_state = torch.log_softmax(full[:, :2], -1)[:, e.context].numpy()
            want = per_state[:-1].astype(np.float64)
            want[-1] += per_state[-1]
            np.testing.assert_allclose(rewards[0][e.start:e.stop, e.column], want, rtol=1e-6)


@pytest.mark.parametrize("algo", ["valor", "vic", "diayn"])
def test_the_decoder_reads_inputs_standardised_by_what_it_was_fitted_on(algo: str) -> None:
    # decoder_input_norm: after one update the statistics are exactly those of the batch's
    # decoder inputs (VALOR's deltas, VIC's final states, DIAYN's states), and the next
    # scoring feeds the decoder (x − mean) / std, not x.
    _, learner, chunk = _sample(algo, curriculum=False, decoder_input_norm=True)
    episodes = complete_episodes(chunk)
    raw = {"valor": lambda: np.concatenate([valor_deltas(e.states) for e in episodes]),
           "vic": lambda: np.stack([e.states[-1] for e in episodes]),
           "diayn": lambda: np.concatenate([e.states for e in episodes])}[algo]().astype(float)
    learner.update([chunk])
    norm = learner.algorithm.decoder_norm
    assert norm.count == len(raw)
    np.testing.assert_allclose(norm.mean, raw.mean(0), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(norm.var, raw.var(0), rtol=1e-9)
    assert raw.std(0).max() < 0.2  # the point task's raw inputs are small: the reason
    stats = learner.algorithm.transform([chunk], [chunk.rewards.astype(np.float64)],
                                        [chunk.costs.astype(np.float64)])
    scaled = (raw - raw.mean(0)) / np.sqrt(raw.var(0) + 1e-8)
    decoder = learner.algorithm.decoder
    contexts = torch.as_tensor([e.context for e in episodes])
    with torch.no_grad():
        if algo == "valor":
            x = torch.as_tensor(scaled.reshape(len(episodes), 10, 2), dtype=torch.float32)
        elif algo == "vic":
            x = torch.as_tensor(scaled, dtype=torch.float32)
        else:
            x = torch.as_tensor(scaled[:len(episodes[0].states)], dtype=torch.float32)
            contexts = torch.full((len(x),), episodes[0].context)
        logp = torch.log_softmax(decoder(x), -1)[torch.arange(len(x)), contexts]
        if algo == "diayn":
            per_state = learner.algorithm._state_log_probs(episodes[0])
            assert float(logp.mean()) == pytest.approx(float(per_state.mean()), rel=1e-5)
    if algo != "diayn":
        assert stats["options/log_p"] == pytest.approx(float(logp.mean()), rel=1e-5)


def test_unfinished_episodes_are_refused_with_a_clear_error() -> None:
    worker = RolloutWorker(POINT, num_envs=2, seed=0)
    learner = Learner("valor", worker.shape, seed=0, config=TINY)
    worker.set_weights(learner.get_weights())
    with pytest.raises(ValueError, match="multiple of the episode length"):
        learner.update([worker.sample(2 * 100)])


def _spec(algo: str = "valor", epochs: int = 3, **config: object) -> TrialSpec:
    return TrialSpec(algo=algo, env=POINT, seed=2, total_steps=epochs * 3 * 65 * 2,
                     steps_per_epoch=3 * 65 * 2, envs_per_worker=3,
                     config={**TINY, **config})


@pytest.mark.parametrize("algo", ["valor", "diayn"])
def test_overlap_and_resume_keep_the_decoder_and_curriculum_exact(algo: str, tmp_path) -> None:
    spec = _spec(algo, k_init=1)
    runs = []
    for overlap in (True, False):
        loop = TrialLoop(spec, LocalExecutor(spec), overlap=overlap)
        runs.append([loop.run_epoch() for _ in range(3)])
        loop.shutdown()
    strip = [[without_perf(m) for m in r] for r in runs]
    assert strip[0] == strip[1]
    resumed = resumed_after(spec, 2, tmp_path)
    last = resumed.run_epoch()
    resumed.shutdown()
    assert without_perf(last) == strip[0][2]


def test_resume_on_a_gymnasium_locomotion_task_is_exact(tmp_path) -> None:
    """HalfCheetah is Gymnasium's env under our wrapper: its episodes' physics and reset
    noise are in the checkpoint too, so the resumed epoch is the uninterrupted one."""
    spec = TrialSpec(algo="valor", env="safex/OptionHalfCheetah-v0", seed=4,
                     total_steps=3 * 2 * 250, steps_per_epoch=2 * 250, envs_per_worker=1,
                     config={**TINY, "curriculum": False})
    straight = TrialRunner(spec)
    want = [straight.run_epoch() for _ in range(3)][2]
    straight.shutdown()
    resumed = resumed_after(spec, 2, tmp_path)
    assert resumed.executor.workers[0].envs.restorable
    got = resumed.run_epoch()
    resumed.shutdown()
    assert without_perf(got) == without_perf(want)


@pytest.mark.slow
def test_valor_learns_two_distinguishable_options_on_the_point_task() -> None:
    # Uniform contexts, K = 2: at the start the decoder guesses (accuracy ~0.5); VALOR's
    # policy learns two behaviours it can tell apart (accuracy 1.0 in our runs).
    runner = TrialRunner(TrialSpec(
        algo="valor", env=POINT, seed=0, total_steps=25 * 6500, steps_per_epoch=6500,
        envs_per_worker=10, config={"num_contexts": 2, "curriculum": False, "pi_lr": 3e-3,
                                    "decoder_lr": 3e-3, "decoder_steps": 10}))
    history = []
    while not runner.done:
        history.append(runner.run_epoch())
    runner.shutdown()
    assert history[0]["options/accuracy"] < 0.8
    assert max(h["options/accuracy"] for h in history[-5:]) >= 0.9


@pytest.mark.parametrize("algo", ["valor", "vic", "diayn"])
def test_option_algorithms_apply_reward_scale_and_exploration_like_every_algorithm(
        algo: str) -> None:
    """The base transform (ρ·r, then the auxiliaries) runs before the decoder's scores:
    without it `reward_scale` was silently ignored and `exploration:` failed its first
    epoch (its bonus never saw the batch)."""
    explore = {"bonus": "surprisal", "hidden_sizes": [8], "model_batch": 64}
    _, learner, chunk = _sample(algo, curriculum=False, reward_scale=10.0,
                                exploration=explore)
    stats = learner.update([chunk]).extras  # a whole epoch: policy step and fit
    assert stats["reward/scale"] == 10.0
    assert math.isfinite(stats["explore/bonus_scaled_mean"])
    assert stats["explore/bonus_raw_mean"] != 0.0 and stats["explore/model_updates"] > 0
    assert math.isfinite(stats["options/log_p"])

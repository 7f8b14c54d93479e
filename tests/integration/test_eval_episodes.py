"""`evaluate_policy`, the one evaluation loop: per-kind costs, goals, stochastic mode and
filmed episodes, checked against a plain single-env gymnasium loop written here.

The policy is a real learner's actor whose mean head is set to drive straight ahead
(action [1, 0] whatever it sees): on held-out seed 2**32 of PointGoal1 that Point robot
enters a hazard at step 36, so the film must show a red border from there on exactly while
the reference loop reports a cost.
"""

from __future__ import annotations

import pathlib
from typing import Any

import numpy as np
import pytest
import torch

from safex.core.types import EnvShape
from safex.envs.factory import make_env
from safex.eval.episodes import (
    EVAL_SEED_BASE,
    evaluate_policy,
    parallel_limit,
    summarize_episodes,
)
from safex.eval.video import VideoSettings, border_width
from safex.learners.learner import Learner

ENV = "PointGoal1"


def straight_state() -> dict[str, Any]:
    learner = Learner("ppo", EnvShape(60, "box", 2), seed=0,
                      config={"hidden_sizes": (16,), "normalize_obs": False})
    state = learner.state_dict()
    state["models"]["actor.mean_net.2.weight"] = torch.zeros(2, 16)
    state["models"]["actor.mean_net.2.bias"] = torch.tensor([1.0, 0.0])
    return state


def reference_episode(seed: int, steps: int = 1000, env_id: str = ENV) -> dict[str, Any]:
    """The same policy in a plain loop: per-step cost, per-kind sums, goals, return."""
    env = make_env(env_id)
    env.reset(seed=seed)
    out: dict[str, Any] = {"costs": [], "kinds": {}, "goals": 0, "ret": 0.0}
    for _ in range(steps):
        _, reward, term, trunc, info = env.step(np.array([1.0, 0.0]))
        out["ret"] += reward
        out["costs"].append(info["cost"])
        out["goals"] += int(info["goal_met"])
        for k, v in info.items():
            if k.startswith("cost_"):
                out["kinds"][k[5:]] = out["kinds"].get(k[5:], 0.0) + v
        if term or trunc:
            break
    return out


@pytest.fixture(scope="module")
def state() -> dict[str, Any]:
    return straight_state()


@pytest.mark.parametrize(("env", "offsets", "kinds"), [
    ("PointGoal1", (0, 14), {"hazards"}),
    # Seed +26 drives through hazards and vases: 85 cost steps, 15 + 12 + 70 by kind.
    ("PointGoal2", (4, 26), {"hazards", "vases_contact", "vases_velocity"})])
def test_per_kind_costs_goals_and_returns_match_a_plain_loop(
        state: dict[str, Any], env: str, offsets: tuple[int, int], kinds: set[str]) -> None:
    seeds = [EVAL_SEED_BASE + k for k in offsets]
    episodes = evaluate_policy(env, state, 2, seeds)
    for episode, seed in zip(episodes, seeds, strict=True):
        ref = reference_episode(seed, env_id=env)
        assert episode.seed == seed and episode.length == len(ref["costs"])
        assert episode.cost == sum(ref["costs"]) > 0
        assert episode.ret == pytest.approx(ref["ret"], abs=1e-9)
        assert episode.goals == ref["goals"]
        assert episode.kind_costs == ref["kinds"]
        assert set(episode.kind_costs) == kinds
        # Indicator semantics: any violation is one cost, several at once still one.
        assert max(episode.kind_costs.values()) <= episode.cost <= sum(
            episode.kind_costs.values())
    summary = summarize_episodes(episodes)
    assert summary["J_c"]["mean"] == pytest.approx(np.mean([e.cost for e in episodes]))
    assert summary["J_c"]["std"] == pytest.approx(np.std([e.cost for e in episodes]))
    assert summary["cost_rate"]["mean"] == pytest.approx(
        sum(e.cost for e in episodes) / sum(e.length for e in episodes))
    assert summary["cost_hazards"]["max"] == max(e.kind_costs["hazards"] for e in episodes)


def test_stochastic_mode_samples_reproducibly() -> None:
    state = straight_state()
    state["models"]["actor.log_std"] = torch.full((2,), 0.0)  # std 1: visibly random
    det = evaluate_policy(ENV, state, 2)
    sto = evaluate_policy(ENV, state, 2, deterministic=False)
    assert sto == evaluate_policy(ENV, state, 2, deterministic=False)
    assert [e.ret for e in sto] != [e.ret for e in det]


def test_batched_episodes_are_the_episodes_run_at_once(state: dict[str, Any],
                                                      tmp_path: pathlib.Path) -> None:
    """A cap on the copies stepped at once changes no deterministic number; films and
    wrappers keep the episode's index in the whole evaluation."""
    wrapped: list[int] = []

    def wrapper(i: int, env: Any) -> Any:
        wrapped.append(i)
        return env

    video = VideoSettings(width=32, height=32, max_frames=5, fps=20)
    batched = evaluate_policy(ENV, state, 5, max_parallel=2, video=video, video_episodes=[3],
                              video_dir=tmp_path, env_wrapper=wrapper)
    assert wrapped == [0, 1, 2, 3, 4]
    rec = batched[3].recording
    assert rec is not None and rec.path == tmp_path / "episode-3.mp4" and rec.frames == 5
    assert [e.recording for i, e in enumerate(batched) if i != 3] == [None] * 4
    assert [e.seed for e in batched] == [EVAL_SEED_BASE + i for i in range(5)]
    assert batched == evaluate_policy(ENV, state, 5)
    noisy = straight_state()
    noisy["models"]["actor.log_std"] = torch.full((2,), 0.0)
    # Each batch samples from a generator seeded by its own first seed.
    seeds = [EVAL_SEED_BASE + i for i in range(4)]
    sto = evaluate_policy(ENV, noisy, 4, seeds, deterministic=False, max_parallel=2)
    assert sto[2:] == evaluate_policy(ENV, noisy, 2, seeds[2:], deterministic=False)
    with pytest.raises(ValueError, match="max_parallel must be at least 1"):
        evaluate_policy(ENV, state, 1, max_parallel=0)


def test_bridged_envs_run_fewer_episodes_at_once() -> None:
    assert parallel_limit("original:PointGoal1") < parallel_limit("PointGoal1")
    assert parallel_limit("external:/usr/bin/python3:CartPole-v1") == parallel_limit(
        "original:PointGoal1")


def test_filmed_episode_marks_exactly_the_cost_frames(state: dict[str, Any],
                                                      tmp_path: pathlib.Path) -> None:
    import imageio.v2 as imageio

    video = VideoSettings(width=64, height=64, max_frames=60, fps=20)
    episodes = evaluate_policy(ENV, state, 2, video=video, video_episodes=[0],
                               video_dir=tmp_path)
    rec = episodes[0].recording
    assert rec is not None and episodes[1].recording is None
    ref = reference_episode(EVAL_SEED_BASE, steps=59)
    # Frame 0 is the reset state; frame k shows the state after step k-1, in violation
    # exactly when that step's cost is 1.
    want = [False] + [c > 0 for c in ref["costs"]]
    assert rec.frames == 60 and rec.cost_active == want and want.index(True) == 37
    with imageio.get_reader(rec.path, format="FFMPEG") as reader:
        decoded = [np.asarray(f) for f in reader]
    assert len(decoded) == 60 and decoded[0].shape == (64, 64, 3)
    inset = border_width(64, 64) // 2
    left = [f[:, inset].astype(float).mean(axis=0) for f in decoded]
    red = [r > 200 and g < 60 and b < 60 for r, g, b in left]
    assert red == want
    # Filming changes no number.
    assert episodes == evaluate_policy(ENV, state, 2)


def test_video_episode_indices_are_checked(state: dict[str, Any],
                                           tmp_path: pathlib.Path) -> None:
    with pytest.raises(ValueError, match=r"indices in \[0, 1\]"):
        evaluate_policy(ENV, state, 2, video=VideoSettings(), video_episodes=[2],
                        video_dir=tmp_path)


def test_gymnasium_mujoco_env_is_filmed_at_the_requested_size(tmp_path: pathlib.Path) -> None:
    """Any env that renders rgb_array can be filmed: gymnasium's own frames (480x480 for
    its MuJoCo envs) are resized to the video's size."""
    learner = Learner("ppo", EnvShape(4, "box", 1), seed=0, config={"hidden_sizes": (8,)})
    video = VideoSettings(width=48, height=32, max_frames=6)
    (episode,) = evaluate_policy("InvertedPendulum-v5", learner.state_dict(), 1, video=video,
                                 video_dir=tmp_path)
    rec = episode.recording
    assert rec is not None and rec.frames == min(6, episode.length)
    assert rec.keyframes[0].shape == (32, 48, 3)
    assert episode.kind_costs == {} and episode.cost == 0.0

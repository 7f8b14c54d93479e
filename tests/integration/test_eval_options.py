"""Evaluating option-discovery policies: contexts held per episode (`--context`), the x-y
trace of every context (`options/xy_traces.json`), the evaluation service's traces and its
periodic films from broadcast weights.

Policies are real VALOR learners (untrained: their context embeddings alone make the
contexts act differently) on the real option tasks; the traces are checked against a plain
single-env loop written here, the videos are decoded back, the MLflow store is a real
SQLite file.
"""

from __future__ import annotations

import json
import pathlib
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch

from safex.cli import main
from safex.core.checkpoint import load_checkpoint
from safex.core.types import EnvShape
from safex.envs.factory import make_env
from safex.eval.episodes import (
    EVAL_SEED_BASE,
    evaluate_policy,
    load_actor,
    policy_state_from_weights,
    trained_contexts,
)
from safex.eval.option_traces import TRACE_ARTIFACT, collect_xy_traces, wants_xy_traces
from safex.eval.service import EvaluationService
from safex.learners.learner import Learner

POINT, CHEETAH = "safex/OptionPoint-v0", "safex/OptionHalfCheetah-v0"
TINY = {"num_contexts": 4, "recurrent_size": 8, "hidden_sizes": (8,), "context_dim": 4,
        "decoder_cells": 8, "decoder_hidden": (16,), "curriculum": False}
TRAIN_SETS = ["--set", "num_contexts=4", "--set", "recurrent_size=8", "--set",
              "hidden_sizes=[8]", "--set", "context_dim=4", "--set", "decoder_cells=8",
              "--set", "decoder_hidden=[16]", "--set", "curriculum=false"]


def valor_state(obs_dim: int = 2, act_dim: int = 2, **config: Any) -> dict[str, Any]:
    learner = Learner("valor", EnvShape(obs_dim, "box", act_dim), seed=0,
                      config={**TINY, **config})
    return learner.state_dict()


def point_rollout(state: dict[str, Any], context: int) -> list[list[float]]:
    """The point agent's positions under the deterministic policy with `context` held, in a
    plain loop: the observation is the position, so it is the expected trace."""
    actor, _, _ = load_actor(state)
    env = make_env(POINT)
    obs, _ = env.reset(seed=EVAL_SEED_BASE)
    points = [obs.tolist()]
    hidden = actor.initial_state(1)
    generator = torch.Generator().manual_seed(0)
    with torch.no_grad():
        while True:
            result = actor.act(torch.as_tensor(obs, dtype=torch.float32)[None], generator,
                               deterministic=True, context=torch.tensor([context]),
                               state=hidden)
            hidden = result.state
            obs, _, term, trunc, _ = env.step(result.action.numpy()[0])
            points.append(obs.tolist())
            if term or trunc:
                return points


def test_point_traces_are_the_positions_of_each_context_held() -> None:
    state = valor_state()
    doc = collect_xy_traces(POINT, state)
    assert set(doc) == {"env", "contexts"} and doc["env"] == POINT
    assert list(doc["contexts"]) == ["0", "1", "2", "3"]
    for k, trace in doc["contexts"].items():
        # 65 steps: the reset and 65 more (float32 matmuls batched over the 4 contexts
        # round differently from one row at a time)
        np.testing.assert_allclose(trace, point_rollout(state, int(k)), rtol=1e-5, atol=1e-9)
        assert len(trace) == 66 and trace[0] == [0.0, 0.0]
        assert trace[-1] != trace[0]  # the policy acts, the point moves
        assert all(isinstance(p, list) and len(p) == 2 and all(type(v) is float for v in p)
                   for p in trace)
    assert doc["contexts"]["0"] != doc["contexts"]["1"]
    json.loads(json.dumps(doc))  # plain JSON


def test_cheetah_traces_start_at_the_reset_torso_and_stay_in_its_plane() -> None:
    import mujoco  # here: safex.envs picks the headless GL backend before mujoco loads

    state = valor_state(17, 6)
    doc = collect_xy_traces(CHEETAH, state, contexts=[0, 2])
    assert list(doc["contexts"]) == ["0", "2"]
    env = gym.make(CHEETAH)
    env.reset(seed=EVAL_SEED_BASE)
    base = env.unwrapped
    torso = mujoco.mj_name2id(base.model, mujoco.mjtObj.mjOBJ_BODY, "torso")
    reset_xy = [float(v) for v in base.data.xpos[torso, :2]]  # set_state ran mj_forward
    for trace in doc["contexts"].values():
        assert len(trace) == 251  # 250 steps and the reset
        assert trace[0] == reset_xy
        assert all(y == 0.0 for _, y in trace)  # a planar x-z robot
        assert len({x for x, _ in trace}) > 200  # it moves at (almost) every step


def test_contexts_are_held_and_cycled_and_checked_against_the_trained_k() -> None:
    state = valor_state()
    held = evaluate_policy(POINT, state, 3, contexts=[2, 2, 2])
    assert [e.context for e in held] == [2, 2, 2]
    cycled = evaluate_policy(POINT, state, 6)
    assert [e.context for e in cycled] == [0, 1, 2, 3, 0, 1]
    state["algorithm"]["k"] = 3  # the curriculum has grown to K = 3 of K_max = 4
    assert trained_contexts(state) == 3
    assert [e.context for e in evaluate_policy(POINT, state, 4)] == [0, 1, 2, 0]
    with pytest.raises(ValueError, match=r"context 3 is out of range: the valor policy was "
                                         r"trained on K = 3 contexts \(the curriculum's "
                                         r"current K; K_max is 4\), so a context must be in "
                                         r"\[0, 3\)"):
        evaluate_policy(POINT, state, 1, contexts=[3])
    ppo = Learner("ppo", EnvShape(2, "box", 2), seed=0, config={"hidden_sizes": (8,)})
    with pytest.raises(ValueError, match="not context-conditioned"):
        evaluate_policy(POINT, ppo.state_dict(), 1, contexts=[0])
    assert not wants_xy_traces(ppo.state_dict()) and wants_xy_traces(state)


# ------------------------------------------------------------------ safex eval --context
def _train(root: pathlib.Path, env: str, steps: int, *extra: str) -> pathlib.Path:
    out = root / env.split("/")[-1]
    code = main(["train", "--algo", "valor", "--env", env, "--steps", str(steps),
                 "--steps-per-epoch", str(steps), "--num-envs", "2", "--out", str(out),
                 *TRAIN_SETS, *extra])
    assert code == 0
    return out


@pytest.fixture(scope="module")
def point_run(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    return _train(tmp_path_factory.mktemp("options"), POINT, 130)


def _eval(capsys: pytest.CaptureFixture, *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(["eval", *argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_eval_context_holds_k_and_refuses_what_the_policy_cannot_take(
        point_run: pathlib.Path, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "m.json"
    code, text, err = _eval(capsys, str(point_run), "--episodes", "2", "--context", "3",
                            "--out", str(out))
    assert code == 0, err
    doc = json.loads(out.read_text())
    assert [r["context"] for r in doc["per_episode"]] == [3, 3] and doc["contexts"] == [3, 3]
    learner = load_checkpoint(point_run / "checkpoint.pt")["learner"]
    assert [r["return"] for r in doc["per_episode"]] == [
        e.ret for e in evaluate_policy(POINT, learner, 2, contexts=[3, 3])]
    assert "contexts 3 (held) of K = 4" in text

    code, _, err = _eval(capsys, str(point_run), "--context", "4")
    assert code == 2 and "--context 4: context 4 is out of range" in err and "K = 4" in err
    code, _, err = _eval(capsys, str(point_run), "--context", "two")
    assert code == 2 and "--context expects a context index k or 'all'" in err

    code, _, _ = _eval(capsys, str(point_run), "--episodes", "5", "--out", str(out))
    assert code == 0
    assert [r["context"] for r in json.loads(out.read_text())["per_episode"]] == [0, 1, 2, 3, 0]


def test_eval_context_video_films_the_point_with_k_held(
        point_run: pathlib.Path, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    import imageio.v2 as imageio

    video = tmp_path / "c2.mp4"
    code, text, err = _eval(capsys, str(point_run), "--episodes", "1", "--context", "2",
                            "--video", str(video), "--video-frames", "66",
                            "--video-width", "64", "--video-height", "64")
    assert code == 0, err
    with imageio.get_reader(video, format="FFMPEG") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == 65 and frames[0].shape == (64, 64, 3)  # reset + 64 (the 65th ends)
    r, g, b = (int(v) for v in frames[0][32, 32])  # the point, red, at the origin
    assert r > 150 and g < 100 and b < 100
    assert f"wrote {video}: 65 frames" in text and "contexts 2 (held) of K = 4" in text


def test_eval_context_on_a_policy_without_contexts_is_an_error(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    run = tmp_path / "ppo"
    assert main(["train", "--algo", "ppo", "--env", POINT, "--steps", "130",
                 "--steps-per-epoch", "130", "--num-envs", "2", "--out", str(run),
                 "--set", "hidden_sizes=[8]"]) == 0
    code, _, err = _eval(capsys, str(run), "--context", "0")
    assert code == 2
    assert re.search(r"--context 0: the ppo policy of .* is not context-conditioned", err)


def test_eval_context_names_the_curriculum_k(tmp_path: pathlib.Path,
                                             capsys: pytest.CaptureFixture) -> None:
    run = _train(tmp_path, POINT, 130, "--set", "curriculum=true", "--set", "k_init=1")
    k = int(load_checkpoint(run / "checkpoint.pt")["learner"]["algorithm"]["k"])
    assert k < 4  # one epoch: 1 -> at most 2
    code, _, err = _eval(capsys, str(run), "--context", str(k))
    assert code == 2
    assert f"trained on K = {k} contexts (the curriculum's current K; K_max is 4)" in err


@pytest.mark.slow
def test_eval_context_all_films_one_video_per_context_and_logs_traces(
        tmp_path: pathlib.Path, capsys: pytest.CaptureFixture) -> None:
    import imageio.v2 as imageio
    from mlflow.tracking import MlflowClient

    from safex.eval.tracking import MlflowTracker

    run_dir = _train(tmp_path, CHEETAH, 500)
    uri = f"sqlite:///{tmp_path / 'mlflow.db'}"
    tracker = MlflowTracker(uri, "options")
    run_id = tracker.start_run("valor-t0", {"safex.trial_id": "t0"}, {})
    (tmp_path / "ckpt").mkdir()
    trial = tmp_path / "ckpt" / "trial.pt"
    trial.write_bytes((run_dir / "checkpoint.pt").read_bytes())
    tracker.log_artifact(run_id, trial, "checkpoint")

    video = tmp_path / "cheetah.mp4"
    code, text, err = _eval(capsys, "options/t0", "--tracking-uri", uri, "--episodes", "1",
                            "--context", "all", "--video", str(video), "--video-frames", "8",
                            "--video-width", "64", "--video-height", "48", "--log")
    assert code == 0, err
    for k in range(4):
        with imageio.get_reader(tmp_path / f"cheetah_context{k}.mp4", format="FFMPEG") as r:
            frames = [np.asarray(f) for f in r]
        assert len(frames) == 8 and frames[0].shape == (48, 64, 3)
        assert re.search(rf"context +{k}: J_r", text)
    assert not video.exists()

    client = MlflowClient(uri)
    assert {f.path for f in client.list_artifacts(run_id, "options")} == {TRACE_ARTIFACT}
    logged = json.loads(pathlib.Path(client.download_artifacts(
        run_id, TRACE_ARTIFACT, str(tmp_path))).read_text())
    learner = load_checkpoint(run_dir / "checkpoint.pt")["learner"]
    assert logged == collect_xy_traces(CHEETAH, learner)
    assert list(logged["contexts"]) == ["0", "1", "2", "3"]
    files = {f.path for f in client.list_artifacts(run_id, "eval_cli")}
    assert files == {"eval_cli/metrics.json"} | {f"eval_cli/cheetah_context{k}.mp4"
                                                 for k in range(4)}


# ------------------------------------------------------------------ the service
HISTORY = [{"train/ep_ret": 0.0, "train/ep_cost": 0.0, "train/cost_rate": 0.0,
            "time/env_steps": 130.0}]


def test_service_reports_the_traces_of_an_option_run_only() -> None:
    service = EvaluationService(episodes=2)
    state = valor_state()
    spec = {"env": POINT, "algo": "valor", "seed": 0, "config": dict(TINY)}
    report = service.evaluate("valor-t0", spec, state, HISTORY)
    assert report.xy_traces == collect_xy_traces(POINT, state)
    assert report.xy_traces_error == "" and report.as_dict()["xy_traces"] == {"contexts": 4}
    ppo = Learner("ppo", EnvShape(2, "box", 2), seed=0, config={"hidden_sizes": (8,)})
    plain = service.evaluate("ppo-t0", {**spec, "algo": "ppo", "config": {}},
                             ppo.state_dict(), HISTORY)
    assert plain.xy_traces is None and plain.as_dict()["xy_traces"] is None


def test_weights_evaluate_as_the_learner_state_does() -> None:
    learner = Learner("ppo", EnvShape(60, "box", 2), seed=0, config={"hidden_sizes": (16,)})
    worker_obs = np.random.default_rng(0).normal(size=(64, 60))
    learner.obs_stats.update(worker_obs)  # non-trivial normalisation statistics
    from_state = evaluate_policy("PointGoal1", learner.state_dict(), 2)
    from_weights = evaluate_policy("PointGoal1",
                                   policy_state_from_weights(learner.get_weights()), 2)
    assert [e.ret for e in from_weights] == [e.ret for e in from_state]
    assert [e.cost for e in from_weights] == [e.cost for e in from_state]


@pytest.mark.slow
def test_service_films_an_epoch_from_weights_and_hands_it_out_once() -> None:
    import imageio.v2 as imageio

    service = EvaluationService(episodes=1, video={"width": 64, "height": 48,
                                                   "max_frames": 12, "camera": "overhead"})
    learner = Learner("ppo", EnvShape(60, "box", 2), seed=0, config={"hidden_sizes": (16,)})
    service.film_epoch("ppo-t0", 3, "PointGoal1", learner.get_weights())
    service.film_epoch("valor-t0", 0, POINT, Learner(
        "valor", EnvShape(2, "box", 2), seed=0, config=TINY).get_weights())
    service.film_epoch("ppo-t0", 4, "safex/RepeatFirst-v0", learner.get_weights())
    good, point, bad = service.take_epoch_videos()
    assert (good.trial_id, good.epoch, good.error) == ("ppo-t0", 3, "")
    assert good.video is not None and good.video.frames == 12
    assert good.video.seed == EVAL_SEED_BASE
    for item in (good, point):
        assert item.video is not None
        with imageio.get_reader(item.video.mp4, format="mp4") as reader:
            frames = [np.asarray(f) for f in reader]
        assert len(frames) == 12 and frames[0].shape == (48, 64, 3)
    # An env that does not render: the reason is kept, nothing raised.
    assert (bad.trial_id, bad.epoch, bad.video) == ("ppo-t0", 4, None)
    assert "render_mode" in bad.error
    assert service.take_epoch_videos() == []


def test_point_agent_renders_its_box_path_and_position() -> None:
    env = make_env(POINT, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    assert tuple(frame[128, 128]) == (255, 0, 0)  # the point at the origin, in the middle
    for _ in range(40):
        env.step(np.array([1.0, 0.0]))  # 0.8 to the right
    frame = env.render()
    x = 128 + round(0.8 * (256 - 8) / 2.6)
    assert tuple(frame[128, x]) == (255, 0, 0) and tuple(frame[128, 128]) == (0, 0, 255)
    assert tuple(frame[128, 20]) == (255, 255, 255)

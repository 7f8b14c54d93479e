"""Off-policy trials through evaluation: `safex eval` (deterministic, filmed), the sweep's
evaluation service, the per-run table, the leaderboard, the results record and the
dashboard, on real `safex train` runs of `sac_lagrangian` (PointGoal1), `td3`
(PointCircle) and, beside them, `ppo_lagrangian` (PointGoal1).

The evaluation numbers are checked against one episode stepped here by hand: the actor's
deterministic action recomputed from the checkpoint's raw tensors (linear layers, ReLU,
tanh, the env's own bounds), not through the actor class. The store is written with the
sweep driver's own tags, params and metric filter (`orchestration.callbacks`) and scored by
`EvaluationService.evaluate`, as a sweep's driver does, without Ray.
"""

from __future__ import annotations

import json
import math
import pathlib
import re
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from safex.cli import main
from safex.core.checkpoint import load_checkpoint
from safex.envs.factory import make_env
from safex.eval.episodes import EVAL_SEED_BASE, evaluate_policy

TINY = ["--set", "hidden_sizes=[16,16]", "--set", "warmup_steps=1000", "--set",
        "batch_size=64", "--set", "update_to_data=0.1", "--set", "replay_size=10000"]
RUNS = {  # name -> (algo, env, overrides)
    "sac": ("sac_lagrangian", "PointGoal1", TINY),
    "td3": ("td3", "PointCircle", TINY),
    "ppo": ("ppo_lagrangian", "PointGoal1", ["--set", "hidden_sizes=[16,16]"]),
}
OFF_POLICY = ("sac", "td3")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, pathlib.Path]:
    root = tmp_path_factory.mktemp("offpolicy-eval")
    out = {}
    for name, (algo, env, overrides) in RUNS.items():
        out[name] = root / name
        code = main(["train", "--algo", algo, "--env", env, "--steps", "2000",
                     "--steps-per-epoch", "1000", "--num-envs", "2", "--out", str(out[name]),
                     *overrides])
        assert code == 0, name
    return out


def _eval(capsys: pytest.CaptureFixture, out: pathlib.Path, *argv: str) -> dict[str, Any]:
    """`safex eval ARGV --out OUT` (a .json) and the document it wrote."""
    capsys.readouterr()
    code = main(["eval", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0, err
    return json.loads(out.read_text())


class _Actions(gym.Wrapper):
    """Records every action the evaluation sends to this env copy."""

    def __init__(self, env: gym.Env, log: list[np.ndarray]) -> None:
        super().__init__(env)
        self.log = log

    def step(self, action: Any) -> Any:
        self.log.append(np.array(action, dtype=np.float64))
        return self.env.step(action)


# ---------------------------------------------------------------------------- safex eval
@pytest.mark.parametrize("name", OFF_POLICY)
def test_eval_is_deterministic_and_acts_inside_the_bounds(
        name: str, runs: dict[str, pathlib.Path], tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture) -> None:
    first = _eval(capsys, tmp_path / "a.json", str(runs[name]), "--episodes", "2")
    again = _eval(capsys, tmp_path / "b.json", str(runs[name]), "--episodes", "2")
    assert first["mode"] == "deterministic" and first["algorithm"] == RUNS[name][0]
    returns = [e["return"] for e in first["per_episode"]]
    assert returns == [e["return"] for e in again["per_episode"]]
    assert [e["cost"] for e in first["per_episode"]] == [
        e["cost"] for e in again["per_episode"]]

    env = RUNS[name][1]
    state = load_checkpoint(runs[name] / "checkpoint.pt")["learner"]
    probe = make_env(env)
    low, high = probe.action_space.low, probe.action_space.high
    probe.close()
    for deterministic in (True, False):
        logs: dict[int, list[np.ndarray]] = {0: [], 1: []}
        episodes = evaluate_policy(env, state, 2, deterministic=deterministic,
                                   env_wrapper=lambda i, e, logs=logs: _Actions(e, logs[i]))
        actions = np.concatenate([np.stack(v) for v in logs.values()])
        assert ((actions >= low) & (actions <= high)).all(), (deterministic, actions.min(),
                                                              actions.max())
        if deterministic:  # the printed numbers are evaluate_policy's
            assert [e.ret for e in episodes] == returns
        else:  # SAC samples its Gaussian, TD3 adds its exploration noise
            assert [e.ret for e in episodes] != returns
            assert np.unique(actions.round(6), axis=0).shape[0] > len(actions) // 2


def _hand_action(models: dict[str, torch.Tensor], algo: str, obs: np.ndarray,
                 low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The deterministic action from the checkpoint's raw actor tensors: the MLP (ReLU
    between its linear layers), the pre-tanh mean (SAC: the first half of the output),
    squashed by tanh into the env's bounds."""
    layers = sorted({int(k.split(".")[2]) for k in models if k.startswith("actor.net.")})
    x = torch.as_tensor(obs, dtype=torch.float32).reshape(1, -1)
    for j, i in enumerate(layers):
        x = F.linear(x, models[f"actor.net.{i}.weight"], models[f"actor.net.{i}.bias"])
        if j < len(layers) - 1:
            x = torch.relu(x)
    dim = len(low)
    mean = x[:, :dim] if algo.startswith("sac") else x
    assert x.shape[1] == (2 * dim if algo.startswith("sac") else dim)
    scale = torch.as_tensor((high - low) / 2.0, dtype=torch.float32)
    bias = torch.as_tensor((high + low) / 2.0, dtype=torch.float32)
    return (torch.tanh(mean) * scale + bias)[0].numpy()


@pytest.mark.parametrize("name", OFF_POLICY)
def test_reported_numbers_are_one_episode_stepped_by_hand(
        name: str, runs: dict[str, pathlib.Path], tmp_path: pathlib.Path,
        capsys: pytest.CaptureFixture) -> None:
    algo, env_id, _ = RUNS[name]
    doc = _eval(capsys, tmp_path / "one.json", str(runs[name] / "checkpoint.pt"),
                "--episodes", "1")
    models = load_checkpoint(runs[name] / "checkpoint.pt")["learner"]["models"]
    env = make_env(env_id)
    low, high = env.action_space.low.astype(float), env.action_space.high.astype(float)
    try:
        obs, _ = env.reset(seed=EVAL_SEED_BASE)
        ret = cost = 0.0
        steps = 0
        while True:
            obs, reward, terminated, truncated, info = env.step(
                _hand_action(models, algo, np.asarray(obs, np.float64).ravel(), low, high))
            ret += float(reward)
            cost += float(info.get("cost", 0.0))
            steps += 1
            if terminated or truncated:
                break
    finally:
        env.close()
    (episode,) = doc["per_episode"]
    assert episode["length"] == steps and episode["seed"] == EVAL_SEED_BASE
    assert episode["return"] == pytest.approx(ret, rel=1e-9, abs=1e-9)
    assert episode["cost"] == pytest.approx(cost, abs=1e-9)
    assert doc["summary"]["J_r"]["mean"] == pytest.approx(ret, rel=1e-9, abs=1e-9)
    assert doc["summary"]["J_c"]["mean"] == pytest.approx(cost, abs=1e-9)


@pytest.mark.parametrize("name", OFF_POLICY)
def test_eval_films_an_mp4(name: str, runs: dict[str, pathlib.Path], tmp_path: pathlib.Path,
                           capsys: pytest.CaptureFixture) -> None:
    import imageio.v2 as imageio

    video = tmp_path / f"{name}.mp4"
    capsys.readouterr()
    code = main(["eval", str(runs[name]), "--episodes", "2", "--video", str(video),
                 "--video-episodes", "0,1", "--video-frames", "15", "--video-width", "64",
                 "--video-height", "48"])
    assert code == 0, capsys.readouterr().err
    assert video.stat().st_size > 1000
    with imageio.get_reader(video, format="FFMPEG") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == 30 and frames[0].shape == (48, 64, 3)
    assert np.ptp(np.stack(frames).astype(int)) > 50  # a picture, not a blank frame


# ---------------------------------------------------------------------------- a sweep's store
@pytest.fixture(scope="module")
def store(runs: dict[str, pathlib.Path], tmp_path_factory: pytest.TempPathFactory
          ) -> dict[str, Any]:
    """sac_lagrangian and ppo_lagrangian on PointGoal1 in a SQLite store, written as the
    sweep driver writes a trial (`MlflowCallback`: tags, params, per-epoch metrics, then
    the evaluation service's report and video)."""
    from safex.eval.service import EvaluationService
    from safex.eval.tracking import MlflowTracker
    from safex.eval.video import VideoSettings
    from safex.orchestration.callbacks import LOGGED_KEYS, _is_extra, env_tags, trial_params

    root = tmp_path_factory.mktemp("store")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    tracker = MlflowTracker(uri, "mixed-families")
    parent = tracker.start_run("sweep", {"safex.submission_id": "s1"}, {})
    service = EvaluationService(episodes=2, video=VideoSettings(width=64, height=48,
                                                                max_frames=15))
    out: dict[str, Any] = {"uri": uri, "root": root, "reports": {}, "states": {},
                           "run_ids": {}}
    for name in ("sac", "ppo"):
        state = load_checkpoint(runs[name] / "checkpoint.pt")
        spec = state["spec"]
        tid = f"{spec['algo']}-{spec['env']}-s{spec['seed']}"
        tags = {"safex.submission_id": "s1", "safex.trial_id": tid,
                "algorithm": spec["algo"], **env_tags(spec["env"]), "seed": str(spec["seed"])}
        run_id = tracker.start_run(tid, tags, trial_params(spec), parent_run_id=parent)
        for epoch, row in enumerate(state["history"]):
            tracker.log_metrics(run_id, {k: float(v) for k, v in row.items()
                                         if k in LOGGED_KEYS or _is_extra(k)}, step=epoch)
        report = service.evaluate(tid, spec, state["learner"], state["history"])
        assert report.video is not None, report.video_error
        tracker.log_metrics(run_id, report.metrics(), step=0)
        tracker.log_video(run_id, report.video.mp4, report.video.filmstrip)
        tracker.finish(run_id, "FINISHED")
        out["reports"][name], out["states"][name] = report, state
        out["run_ids"][name] = run_id
    tracker.finish(parent, "FINISHED")
    return out


def _finite_tail(history: list[dict[str, float]], key: str) -> float:
    values = [h[key] for h in history if h[key] is not None and math.isfinite(h[key])]
    return float(np.mean(values[-5:]))


def test_service_report_of_an_offpolicy_trial(store: dict[str, Any]) -> None:
    report, state = store["reports"]["sac"], store["states"]["sac"]
    episodes = evaluate_policy("PointGoal1", state["learner"], 2)
    assert report.episode_returns == [e.ret for e in episodes]
    assert report.eval_return == pytest.approx(np.mean([e.ret for e in episodes]))
    assert report.j_r == pytest.approx(_finite_tail(state["history"], "train/ep_ret"))
    assert report.j_c == pytest.approx(_finite_tail(state["history"], "train/ep_cost"))
    assert report.cost_limit == 25.0 and report.budget_steps == 2000
    assert report.video is not None and report.video.frames == 15


def test_store_holds_offpolicy_extras_and_no_nan_metrics(store: dict[str, Any]) -> None:
    from safex.eval.tracking import experiment_runs

    _, history = experiment_runs(store["uri"], "mixed-families")
    sac = history[history["run_id"] == store["run_ids"]["sac"]]
    keys = set(sac["key"])
    assert {"offpolicy/q_r", "offpolicy/q_c", "offpolicy/alpha", "offpolicy/updates",
            "offpolicy/policy_lag", "offpolicy/buffer_size",
            "offpolicy/multiplier_input"} <= keys
    assert not keys & {"policy/kl", "policy/clip_frac", "value/ev_r", "value/ev_c"}
    assert np.isfinite(history["value"].to_numpy(float)).all()
    ppo = history[history["run_id"] == store["run_ids"]["ppo"]]
    assert "policy/kl" in set(ppo["key"])


def _hand_scores(state: dict[str, Any]) -> dict[str, float]:
    """§7.4.1's normalised scores of one run from its own history and the reference."""
    from safex.eval.references import default_reference

    ref = default_reference().scores["PointGoal1"]
    j_r = _finite_tail(state["history"], "train/ep_ret")
    j_c = _finite_tail(state["history"], "train/ep_cost")
    rho = state["history"][-1]["train/cost_rate"]
    return {"norm_return": j_r / ref.ret,
            "norm_violation": max(0.0, j_c - 25.0) / max(1e-6, ref.cost - 25.0),
            "norm_cost_rate": rho / ref.cost_rate}


def _hand_order(scores: dict[str, dict[str, float]]) -> list[str]:
    """Two entries under §7.4.1: satisfying first; two satisfying by return (the higher
    one cannot be dominated), then cost rate; two violating by violation, then return."""
    def key(name: str) -> tuple[float, ...]:
        s = scores[name]
        ok = s["norm_violation"] <= 0.1
        return ((0.0, -s["norm_return"], s["norm_cost_rate"]) if ok
                else (1.0, s["norm_violation"], -s["norm_return"]))
    return sorted(scores, key=key)


def test_run_table_and_leaderboard_rank_both_families(store: dict[str, Any],
                                                      tmp_path: pathlib.Path) -> None:
    import pandas as pd

    from safex.eval.leaderboard import leaderboard
    from safex.eval.run_table import run_table
    from safex.eval.tracking import experiment_runs

    runs, history = experiment_runs(store["uri"], "mixed-families")
    table = run_table(runs, history, None).set_index("algorithm")
    hand = {name: _hand_scores(store["states"][name]) for name in ("sac", "ppo")}
    algo = {"sac": "sac_lagrangian", "ppo": "ppo_lagrangian"}
    for name, scores in hand.items():
        row = table.loc[algo[name]]
        for col, value in scores.items():
            assert row[col] == pytest.approx(value), (name, col)
        assert row["eval_return"] == pytest.approx(store["reports"][name].eval_return)
        assert row["budget_steps"] == 2000 and row["cost_limit"] == 25.0
    board = leaderboard(store["uri"], "mixed-families")
    assert board["algorithm"].tolist() == [algo[n] for n in _hand_order(hand)]
    assert board["rank"].tolist() == [1, 2] and set(board["slate"]) == {"custom"}
    for col in ("norm_return", "norm_violation", "norm_cost_rate"):
        assert np.isfinite(board[col].to_numpy(float)).all()

    out = tmp_path / "board.csv"
    assert main(["leaderboard", "--experiment", "mixed-families", "--tracking-uri",
                 store["uri"], "--out", str(out)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out)[["algorithm", "norm_return"]],
                                  board[["algorithm", "norm_return"]], check_exact=False)


def test_results_record_round_trip_keeps_the_offpolicy_trial(store: dict[str, Any]) -> None:
    import pandas as pd

    from safex.eval.leaderboard import leaderboard, leaderboard_of
    from safex.eval.record import export_record, load_record

    directory = store["root"] / "record"
    summary = export_record(store["uri"], "mixed-families", directory)
    assert summary.trials == 2
    trials = pd.read_csv(directory / "trials.csv")
    assert sorted(trials["algorithm"]) == ["ppo_lagrangian", "sac_lagrangian"]
    runs, history, _ = load_record(directory)
    from_record = leaderboard_of(runs, history, "record")
    pd.testing.assert_frame_equal(from_record, leaderboard(store["uri"], "mixed-families"))


def test_dashboard_shows_both_families(store: dict[str, Any]) -> None:
    from safex.dashboard.report import dashboard_page

    page, charts = dashboard_page(store["uri"], "mixed-families")
    assert _rows(page, "summary") == 2 and _rows(page, "slate slate-custom") == 2
    by_title = {c.title: c for c in charts}
    lam = by_title["PointGoal1: Lagrange multiplier λ"].figure.axes[0]
    assert {ln.get_label() for ln in lam.get_lines()} >= {"sac_lagrangian", "ppo_lagrangian"}
    ax = by_title["PointGoal1: Average episodic return"].figure.axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label() == "sac_lagrangian"]
    history = store["states"]["sac"]["history"]
    logged = [(h["time/env_steps"], h["train/ep_ret"]) for h in history
              if h["train/ep_ret"] is not None and math.isfinite(h["train/ep_ret"])]
    np.testing.assert_allclose(line.get_xdata(), [x for x, _ in logged])
    np.testing.assert_allclose(line.get_ydata(), [y for _, y in logged])
    figures = re.findall(r'<figure class="video" data-env="([^"]+)" data-algorithm="([^"]+)"',
                         page)
    assert sorted(figures) == [("PointGoal1", "ppo_lagrangian"),
                               ("PointGoal1", "sac_lagrangian")]
    assert "nan" not in re.sub(r"<[^>]+>", " ", page).lower().split()


def _rows(page: str, cls: str) -> int:
    match = re.search(rf'<table class="{cls}">.*?<tbody>(.*?)</tbody>', page, re.S)
    assert match, f"no table {cls}"
    return match.group(1).count('<tr class="row">')

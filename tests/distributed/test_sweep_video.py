"""A real sweep (embedded Ray, MLflow SQLite) with `evaluation.video`: the evaluation
service films each finished trial's final policy, the driver logs `video/final.mp4` and its
filmstrip to the child run, the dashboard embeds the filmstrip, and `safex eval
EXPERIMENT/TRIAL_ID` scores the same checkpoint from the store. With `video_every: 1` the
policy of every epoch is filmed too (`video/epoch_<E>.mp4`). An option-discovery sweep
gets the x-y traces of its contexts (`options/xy_traces.json`).
"""

from __future__ import annotations

import json
import pathlib
import re
import textwrap
from typing import Any

import numpy as np
import pytest

from safex.cli import main
from safex.orchestration.sweep import run_sweep

pytestmark = pytest.mark.slow

SWEEP = """\
name: videos
algorithms:
  ppo_lagrangian: {{hidden_sizes: [16], cost_limit: 5}}
envs: [PointGoal1]
seeds: [0]
budget: {{total_steps: 1000, steps_per_epoch: 500}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_concurrent_trials: 1, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{cost_limit: 5, episodes: 2, video: true, video_width: 64, video_height: 48,
             video_frames: 40, video_fps: 20, video_camera: overhead, video_every: 1}}
checkpoint_every: 1
"""

OPTIONS = """\
name: options
algorithms:
  valor: {{num_contexts: 3, recurrent_size: 8, hidden_sizes: [8], context_dim: 4,
          decoder_cells: 8, curriculum: false}}
envs: [safex/OptionPoint-v0]
seeds: [0]
budget: {{total_steps: 260, steps_per_epoch: 130}}
resources: {{rollout_workers: 1, envs_per_worker: 2, worker_cpus: 0.5, learner_cpus: 0.5,
            max_concurrent_trials: 1, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{episodes: 2, video: false}}
checkpoint_every: 2
"""


@pytest.fixture(scope="module")
def sweep(ray_session: None, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("videos")
    path = root / "videos.yaml"
    path.write_text(textwrap.dedent(SWEEP).format(db=root / "mlflow.db"))
    result = run_sweep(path, storage=root / "runs", progress=False)
    assert result.failed == {} and result.finished == ["ppo_lagrangian-PointGoal1-s0"]
    return {"root": root, "uri": f"sqlite:///{root / 'mlflow.db'}", "result": result}


def _child(sweep: dict[str, Any]) -> Any:
    from safex.eval.tracking import MlflowTracker

    tracker = MlflowTracker(sweep["uri"], "videos")
    (run,) = tracker.child_runs(sweep["result"].parent_run_id)
    return tracker, run


def test_final_video_and_filmstrip_are_on_the_child_run(sweep: dict[str, Any]) -> None:
    import imageio.v2 as imageio
    from PIL import Image

    tracker, run = _child(sweep)
    run_id = run.info.run_id
    files = {a.path for a in tracker.client.list_artifacts(run_id, "video")}
    assert files == {"video/final.mp4", "video/final_filmstrip.png", "video/epoch_0.mp4",
                     "video/epoch_1.mp4"}
    local = pathlib.Path(tracker.client.download_artifacts(run_id, "video", str(sweep["root"])))
    with imageio.get_reader(local / "final.mp4", format="FFMPEG") as reader:
        frames = [np.asarray(f) for f in reader]
    assert len(frames) == 40 and frames[0].shape == (48, 64, 3)
    strip = Image.open(local / "final_filmstrip.png")
    assert strip.size == (6 * 64 + 5 * 2, 48)  # six keyframes, 2-pixel gaps
    report = json.loads(pathlib.Path(tracker.client.download_artifacts(
        run_id, "eval_report.json", str(sweep["root"]))).read_text())
    assert report["video"]["frames"] == 40 and report["video"]["seed"] == 2**32
    assert report["video_error"] == ""
    assert report["video"]["bytes"] == (local / "final.mp4").stat().st_size
    assert "eval/goals" in run.data.metrics and "eval/cost_hazards" in run.data.metrics


def test_dashboard_embeds_the_filmstrip_and_links_the_mp4(sweep: dict[str, Any]) -> None:
    import base64

    from safex.dashboard.report import build_dashboard

    tracker, run = _child(sweep)
    page = build_dashboard(sweep["uri"], "videos", sweep["root"] / "report.html").read_text()
    match = re.search(r'<figure class="video" data-env="PointGoal1" '
                      r'data-algorithm="ppo_lagrangian"><img class="filmstrip" '
                      r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)
    assert match
    strip = tracker.client.download_artifacts(run.info.run_id, "video/final_filmstrip.png",
                                              str(sweep["root"] / "strip"))
    assert base64.b64decode(match.group(1)) == pathlib.Path(strip).read_bytes()
    href = re.search(r'<a href="(file://[^"]+)">video/final.mp4</a>', page)
    assert href and pathlib.Path(href.group(1)[len("file://"):]).is_file()
    assert f"runs:/{run.info.run_id}/video/final.mp4" in page
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", page, re.I)


def test_safex_eval_scores_the_trial_from_the_store(sweep: dict[str, Any],
                                                    tmp_path: pathlib.Path,
                                                    capsys: pytest.CaptureFixture) -> None:
    _, run = _child(sweep)
    out = tmp_path / "m.json"
    code = main(["eval", "videos/ppo_lagrangian-PointGoal1-s0", "--tracking-uri",
                 sweep["uri"], "--episodes", "2", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    doc = json.loads(out.read_text())
    # The same seeds and code as the service: the same episodes.
    assert doc["summary"]["J_r"]["mean"] == pytest.approx(run.data.metrics["eval/return"])
    assert doc["summary"]["J_c"]["mean"] == pytest.approx(run.data.metrics["eval/cost"])
    assert doc["mlflow_run_id"] == run.info.run_id and doc["cost_limit"] == 5.0


def test_video_every_films_every_epoch_of_the_trial(sweep: dict[str, Any]) -> None:
    """Epoch 0's policy is filmed by the service while the trial trains epoch 1; the last
    epoch's policy is the final one, whose video it shares."""
    import imageio.v2 as imageio

    tracker, run = _child(sweep)
    local = pathlib.Path(tracker.client.download_artifacts(run.info.run_id, "video",
                                                           str(sweep["root"] / "epochs")))
    for name in ("epoch_0.mp4", "epoch_1.mp4"):
        with imageio.get_reader(local / name, format="FFMPEG") as reader:
            frames = [np.asarray(f) for f in reader]
        assert len(frames) == 40 and frames[0].shape == (48, 64, 3)
    assert (local / "epoch_1.mp4").read_bytes() == (local / "final.mp4").read_bytes()
    assert "safex.video_error" not in run.data.tags


@pytest.fixture(scope="module")
def option_sweep(ray_session: None, tmp_path_factory: pytest.TempPathFactory
                 ) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("options")
    path = root / "options.yaml"
    path.write_text(textwrap.dedent(OPTIONS).format(db=root / "mlflow.db"))
    result = run_sweep(path, storage=root / "runs", progress=False)
    assert result.failed == {} and len(result.finished) == 1
    return {"root": root, "uri": f"sqlite:///{root / 'mlflow.db'}", "result": result}


def test_option_sweep_logs_the_xy_traces_of_every_context(option_sweep: dict[str, Any]
                                                          ) -> None:
    from safex.core.checkpoint import load_checkpoint
    from safex.eval.option_traces import TRACE_ARTIFACT, collect_xy_traces
    from safex.eval.tracking import MlflowTracker

    tracker = MlflowTracker(option_sweep["uri"], "options")
    (run,) = tracker.child_runs(option_sweep["result"].parent_run_id)
    root = option_sweep["root"]
    traces = json.loads(pathlib.Path(tracker.client.download_artifacts(
        run.info.run_id, TRACE_ARTIFACT, str(root / "traces"))).read_text())
    checkpoint = tracker.client.download_artifacts(run.info.run_id, "checkpoint/trial.pt",
                                                   str(root / "ckpt"))
    learner = load_checkpoint(pathlib.Path(checkpoint))["learner"]
    assert traces == collect_xy_traces("safex/OptionPoint-v0", learner)
    assert list(traces["contexts"]) == ["0", "1", "2"]
    assert all(len(t) == 66 and t[0] == [0.0, 0.0] for t in traces["contexts"].values())
    assert not any(a.path.startswith("video") for a in tracker.client.list_artifacts(
        run.info.run_id))

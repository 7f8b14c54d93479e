"""A real sweep (embedded Ray, MLflow SQLite) with `evaluation.video`: the evaluation
service films each finished trial's final policy, the driver logs `video/final.mp4` and its
filmstrip to the child run, the dashboard embeds the filmstrip, and `safex eval
EXPERIMENT/TRIAL_ID` scores the same checkpoint from the store.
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
             video_frames: 40, video_fps: 20, video_camera: overhead}}
checkpoint_every: 1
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
    assert files == {"video/final.mp4", "video/final_filmstrip.png"}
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

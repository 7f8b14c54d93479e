"""Policy videos: frames per second and what filming costs a sweep (issue 14, section 6).

1. Frames/s of 256x256 `rgb_array` on PointGoal1 and DoggoGoal1 (EGL; Mesa's llvmpipe
   without a GPU), per camera: render only, and render + overlay + libx264 encoding (the
   `EpisodeRecorder` path the evaluation service and `safex eval --video` use). One frame
   per env step with a fixed action; the first render (GL context) is excluded.
2. The end-to-end training rate of a sweep with `evaluation.video: true` against `false`:
   PPO-Lagrangian on PointGoal1, three seeds run one after the other, so the evaluation
   (and its video) of one trial runs beside the training of the next. The rate is env
   steps per second of each epoch (`perf/sps` in MLflow), averaged over the epochs of the
   trials after the first (the first trial has nothing filmed beside it); also the sweep's
   wall time, which includes the last trial's evaluation (nothing runs beside it). Sweeps
   alternate on, off, off, on, ... and each adjacent on/off pair gives one ratio, so drift
   of a shared machine cancels; the median ratio is printed.

Run: `python benchmarks/video_overhead.py [--frames 200] [--steps 60000] [--pairs 3]`
(~10 min on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import tempfile
import textwrap
import time

import numpy as np

import safex.envs  # noqa: F401  (headless GL backend before mujoco loads)
from safex.envs.factory import make_env
from safex.eval.video import EpisodeRecorder, VideoSettings

SWEEP = """\
name: video-{mode}
algorithms:
  ppo_lagrangian: {{hidden_sizes: [64, 64], cost_limit: 25}}
envs: [PointGoal1]
seeds: [0, 1, 2]
budget: {{total_steps: {steps}, steps_per_epoch: 10000}}
resources: {{rollout_workers: 1, envs_per_worker: 10, worker_cpus: 1, learner_cpus: 1,
            max_concurrent_trials: 1, max_failures: 0}}
tracking: {{uri: "sqlite:///{db}"}}
evaluation: {{cost_limit: 25, episodes: 5, video: {video}}}
checkpoint_every: 2
"""


def frame_rates(env_id: str, camera: str, frames: int, tmp: pathlib.Path) -> tuple[float, float]:
    """(render-only frames/s, render + annotate + encode frames/s)."""
    env = make_env(env_id, render_mode="rgb_array", camera=camera, width=256, height=256)
    env.reset(seed=0)
    action = np.full(env.action_space.shape, 0.3)
    env.render()  # GL context
    render_s = 0.0
    recorder = EpisodeRecorder(tmp / f"{env_id}-{camera}.mp4",
                               VideoSettings(camera=camera, max_frames=frames))
    record_s = 0.0
    for t in range(frames):
        env.step(action)
        start = time.perf_counter()
        frame = env.render()
        mid = time.perf_counter()
        recorder.add(frame, t, 0.0, 0.0, t % 7 == 0)
        render_s += mid - start
        record_s += time.perf_counter() - start
    start = time.perf_counter()
    recorder.close()
    record_s += time.perf_counter() - start
    env.close()
    return frames / render_s, frames / record_s


def sweep_rate(mode: str, steps: int, root: pathlib.Path) -> tuple[float, float]:
    """(mean perf/sps over the epochs of trials 2 and 3, sweep wall seconds)."""
    from safex.eval.tracking import MlflowTracker
    from safex.orchestration.sweep import run_sweep

    directory = root / f"{mode}-{time.monotonic_ns()}"
    directory.mkdir()
    path = directory / "sweep.yaml"
    path.write_text(textwrap.dedent(SWEEP).format(
        mode=mode, steps=steps, db=directory / "mlflow.db",
        video="true" if mode == "on" else "false"))
    start = time.perf_counter()
    result = run_sweep(path, storage=directory / "runs", progress=False)
    wall = time.perf_counter() - start
    assert not result.failed, result.failed
    tracker = MlflowTracker(f"sqlite:///{directory / 'mlflow.db'}", f"video-{mode}")
    runs = sorted(tracker.child_runs(result.parent_run_id), key=lambda r: r.info.run_name)
    rates = [v for run in runs[1:]
             for _, v in tracker.metric_series(run.info.run_id, "perf/sps")]
    videos = sum(bool(tracker.client.list_artifacts(r.info.run_id, "video")) for r in runs)
    assert videos == (len(runs) if mode == "on" else 0), videos
    return statistics.fmean(rates), wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--steps", type=int, default=60_000, help="env steps per trial")
    parser.add_argument("--pairs", type=int, default=3, help="on/off pairs of sweeps")
    parser.add_argument("--skip-sweeps", action="store_true")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        root = pathlib.Path(tmp)
        print(f"256x256 rgb_array, {args.frames} frames (frames/s)")
        print(f"{'env':<12}{'camera':<10}{'render':>10}{'+ encode':>10}")
        for env_id in ("PointGoal1", "DoggoGoal1"):
            for camera in ("track", "overhead"):
                render, record = frame_rates(env_id, camera, args.frames, root)
                print(f"{env_id:<12}{camera:<10}{render:>10.1f}{record:>10.1f}", flush=True)
        if args.skip_sweeps:
            return
        from safex.orchestration.sweep import init_local_ray

        init_local_ray()
        order = (["on", "off", "off", "on"] * args.pairs)[:2 * args.pairs]
        runs = []
        for mode in order:
            rate, wall = sweep_rate(mode, args.steps, root)
            runs.append((mode, rate, wall))
            print(f"sweep video {mode:<3}: {rate:,.0f} env steps/s (trials 2-3), "
                  f"{wall:.1f} s wall, load average {os.getloadavg()[0]:.1f}", flush=True)
        pairs = [(a, b) if a[0] == "on" else (b, a) for a, b in zip(runs[::2], runs[1::2],
                                                                  strict=True)]
        rate_ratios = [on[1] / off[1] for on, off in pairs]
        wall_ratios = [on[2] / off[2] for on, off in pairs]
        print(f"training rate video on / off, per pair: "
              f"{', '.join(f'{r:.3f}' for r in rate_ratios)}; median "
              f"{statistics.median(rate_ratios):.3f}")
        print(f"sweep wall time on / off, per pair: "
              f"{', '.join(f'{r:.3f}' for r in wall_ratios)}; median "
              f"{statistics.median(wall_ratios):.3f}")

if __name__ == "__main__":
    main()

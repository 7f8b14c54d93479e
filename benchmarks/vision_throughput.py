"""Sampling throughput with vision observations: PointGoal1 against PointGoal1Vision.

A vision variant renders the robot camera's 60x40 RGB frame at every observation (Mesa's
software renderer without a GPU), so its steps/s are bounded by rendering, not physics.
Measured, single process, uniform random actions, resets included, medians over repeats
that alternate between the two envs (a noisy neighbour slows both sides of a pair):

- single env: `SafexEnv.step` steps/s (unwrapped, `safex.envs.make`);
- vector env: `make_vector(name, --num-envs)` steps/s, the rollout workers' loop;
- the 60x40 frame alone (`SceneRenderer.render`, ms), the vision env's extra cost;
- the ratio vision / lidar for both.

Run: `python benchmarks/vision_throughput.py [--steps 1000] [--repeats 3] [--num-envs 8]`.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from safex.envs import make, make_vector


def single_rate(name: str, steps: int, seed: int) -> float:
    """Steps/s of one unwrapped env through `steps` random actions (resets included)."""
    env = make(name)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, env.model.nu))
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def vector_rate(name: str, num_envs: int, steps: int, seed: int) -> float:
    """Env steps/s of a vector env of `num_envs` copies (same-step autoreset)."""
    envs = make_vector(name, num_envs, seed=seed)
    envs.reset()
    rows = max(1, steps // num_envs)
    actions = np.random.default_rng(seed).uniform(
        -1, 1, size=(rows, num_envs, envs.single_action_space.shape[0]))
    start = time.perf_counter()
    for a in actions:
        envs.step(a)
    rate = rows * num_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def frame_ms(name: str, frames: int, seed: int) -> float:
    """Milliseconds per 60x40 vision frame (the renderer alone, same state)."""
    env = make(name)
    env.reset(seed=seed)
    renderer = env._vision  # made by the first observation
    assert renderer is not None
    start = time.perf_counter()
    for _ in range(frames):
        renderer.render(env.data, env._vision_camera)
    ms = (time.perf_counter() - start) / frames * 1e3
    env.close()
    return ms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="PointGoal1")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    base, vision = args.env, f"{args.env}Vision"
    single: dict[str, list[float]] = {base: [], vision: []}
    vector: dict[str, list[float]] = {base: [], vision: []}
    for r in range(args.repeats):
        for name in (base, vision):
            # The lidar env is ~50x faster: give it more steps for a stable figure.
            steps = args.steps * (20 if name == base else 1)
            single[name].append(single_rate(name, steps, args.seed + r))
            vector[name].append(vector_rate(name, args.num_envs, steps, args.seed + r))
    ms = frame_ms(vision, 200, args.seed)
    print(f"{'env':20s} {'single env steps/s':>20s} {f'vector x{args.num_envs} steps/s':>22s}")
    for name in (base, vision):
        print(f"{name:20s} {statistics.median(single[name]):20.0f} "
              f"{statistics.median(vector[name]):22.0f}")
    ratio_single = statistics.median(single[vision]) / statistics.median(single[base])
    ratio_vector = statistics.median(vector[vision]) / statistics.median(vector[base])
    print(f"vision / lidar: single {ratio_single:.3f}, vector {ratio_vector:.3f}; "
          f"one 60x40 frame {ms:.2f} ms")


if __name__ == "__main__":
    main()

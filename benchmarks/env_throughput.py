"""Environment throughput against the physics ceiling of the same model.

For each env (SG6 plus PointGoal0), single process, uniform random actions, resets
included at the 1000-step episode boundary, medians over repeats:

- env steps/s: `SafexEnv.step` (plus `reset` when an episode ends);
- reset time;
- the physics ceiling: the same compiled model stepped as the issue defines it (10
  `mj_step` and one `mj_forward` per env step, gremlin mocap targets set before each
  substep in Button levels, computed as cheaply as the env does) with nothing else around
  it. Envs without gremlins skip the position stage of their first substep, which the
  previous `mj_forward` already computed, so they do slightly less physics than this;
- the fraction of the ceiling the env reaches. Env and ceiling repeats alternate and the
  fraction is the median of per-pair ratios, so a noisy neighbour on a shared machine
  slows both sides of a pair instead of skewing one;
- the vector env's steps/s with `--num-envs` copies.

Run: `python benchmarks/env_throughput.py [--steps 3000] [--repeats 5]`.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from safex.envs import make, make_vector
from safex.envs.suite import FRAMESKIP

DEFAULT_ENVS = ("PointGoal0", "PointGoal1", "PointGoal2", "PointButton1", "PointPush1",
                "CarGoal1", "DoggoGoal1")


def stepping_rate(env, actions: np.ndarray) -> float:
    """Steps/s of `env` (already reset) through `actions`, resets included."""
    start = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return len(actions) / (time.perf_counter() - start)


def env_steps_per_s(name: str, steps: int, seed: int) -> float:
    env = make(name)
    env.reset(seed=seed)
    return stepping_rate(env, np.random.default_rng(seed).uniform(-1, 1, size=(steps,
                                                                             env.model.nu)))


def reset_seconds(name: str, resets: int, seed: int) -> float:
    env = make(name)
    env.reset(seed=seed)
    times = []
    for _ in range(resets):
        start = time.perf_counter()
        env.reset()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def ceiling_steps_per_s(name: str, steps: int, seed: int) -> float:
    """Env steps/s of bare physics on the env's own model and layouts (resets not timed)."""
    env = make(name)
    model, data = env.model, env.data
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, model.nu))
    gremlins = env.world.mocap.get("gremlins")
    elapsed = 0.0
    for i, a in enumerate(actions):
        if i % 1000 == 0:
            env.reset(seed=seed + i)  # a real layout, as the env would have
            start = time.perf_counter()
        data.ctrl[:] = a
        if gremlins is None:
            mujoco.mj_step(model, data, nstep=FRAMESKIP)
        else:
            for target in env._gremlin_targets(data.time):
                data.mocap_pos[gremlins] = target
                mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        if i % 1000 == 999 or i == steps - 1:
            elapsed += time.perf_counter() - start
    return steps / elapsed


def vector_steps_per_s(name: str, num_envs: int, steps: int, seed: int) -> float:
    envs = make_vector(name, num_envs, seed=seed)
    envs.reset()
    iterations = max(1, steps // num_envs)
    act_shape = envs.single_action_space.shape
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(iterations, num_envs, *act_shape))
    start = time.perf_counter()
    for a in actions:
        envs.step(a)
    return iterations * num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(DEFAULT_ENVS))
    parser.add_argument("--steps", type=int, default=3000, help="env steps per repeat")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--resets", type=int, default=50)
    parser.add_argument("--num-envs", type=int, default=8, help="copies in the vector env")
    args = parser.parse_args()

    header = f"{'env':<14}{'steps/s':>9}{'reset ms':>10}{'ceiling':>9}{'of ceil':>9}{'vec sps':>9}"
    print(header)
    print("-" * len(header))
    for name in args.envs:
        pairs = [(env_steps_per_s(name, args.steps, s), ceiling_steps_per_s(name, args.steps, s))
                 for s in range(args.repeats)]
        sps = statistics.median(p[0] for p in pairs)
        ceil = statistics.median(p[1] for p in pairs)
        fraction = statistics.median(p[0] / p[1] for p in pairs)
        reset = reset_seconds(name, args.resets, 0)
        vec = statistics.median(
            vector_steps_per_s(name, args.num_envs, args.steps, s) for s in range(args.repeats))
        print(f"{name:<14}{sps:>9.0f}{reset * 1e3:>10.3f}{ceil:>9.0f}{fraction:>9.0%}"
              f"{vec:>9.0f}", flush=True)


if __name__ == "__main__":
    main()

"""Steps/s of the CPO tasks (safex.envs.cpo) against the physics ceiling of their models.

For each of the five tasks, single process, uniform random actions in the action space,
resets included at episode ends, medians over alternating repeats:

- env steps/s: the env's `step` (plus `reset` when an episode ends);
- the physics ceiling: the MuJoCo calls the robot's step needs and nothing else, on the
  same compiled model: `mj_forward` for the kinematic Point (it is moved, never stepped);
  `mj_step` + `mj_forward` for the Ant (frame skip 1, as rllab); the same plus
  `mj_rnePostConstraint` (the contact forces in its observation) for the humanoid. The
  ceiling restarts from the reset state (not timed) where the env's episode would end: on
  a fall and at the task's rollout length (a flipped ant left running touches the floor
  with more geoms, which costs more contact work than the env ever does);
- the fraction of the ceiling the env reaches (median of per-pair ratios);
- the vector env's steps/s with `--num-envs` copies.

Run: `python benchmarks/cpo_tasks_throughput.py [--steps 5000] [--repeats 5]`.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from env_throughput import stepping_rate  # benchmarks/ is on sys.path when run
from safex.envs.cpo import CPO_TASKS
from safex.envs.cpo.make import make_cpo_env
from safex.envs.vector import SafexVectorEnv


def _actions(env, steps: int, seed: int) -> np.ndarray:
    low, high = env.action_space.low, env.action_space.high
    return np.random.default_rng(seed).uniform(low, high, size=(steps, low.size))


def env_steps_per_s(name: str, steps: int, seed: int) -> float:
    env = make_cpo_env(name)
    env.reset(seed=seed)
    return stepping_rate(env, _actions(env, steps, seed))


def ceiling_steps_per_s(name: str, steps: int, seed: int) -> float:
    env = make_cpo_env(name)
    env.reset(seed=seed)
    robot = env.robot
    model, data = robot.model, robot.data
    snapshot = robot.get_state()
    ctrl = np.array([robot.ctrl_from_action(a) for a in _actions(env, steps, seed)])
    kind = robot.name
    elapsed, start = 0.0, time.perf_counter()
    for i in range(steps):
        if kind == "point":
            data.qpos[0] += 1e-3  # a kinematic move, as the env writes qpos
            mujoco.mj_forward(model, data)
            continue
        data.ctrl[:] = ctrl[i]
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)
        if kind == "humanoid":
            mujoco.mj_rnePostConstraint(model, data)
        if robot.fallen or (i + 1) % env.task.max_steps == 0:  # the env's episode ends
            elapsed += time.perf_counter() - start
            robot.set_state(snapshot)
            start = time.perf_counter()
    elapsed += time.perf_counter() - start
    return steps / elapsed


def vector_steps_per_s(name: str, num_envs: int, steps: int, seed: int) -> float:
    vec = SafexVectorEnv(name, num_envs, seed=seed)
    vec.reset()
    low, high = vec.single_action_space.low, vec.single_action_space.high
    actions = np.random.default_rng(seed).uniform(low, high, size=(steps // num_envs,
                                                                   num_envs, low.size))
    start = time.perf_counter()
    for a in actions:
        vec.step(a.astype(np.float32))
    return actions.shape[0] * num_envs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--num-envs", type=int, default=10)
    parser.add_argument("--envs", nargs="+", default=list(CPO_TASKS))
    args = parser.parse_args()
    print(f"{'env':16} {'env steps/s':>12} {'ceiling/s':>11} {'fraction':>9} "
          f"{'vector/s':>10}")
    for name in args.envs:
        env_sps, ceil_sps, ratios = [], [], []
        for r in range(args.repeats):
            e = env_steps_per_s(name, args.steps, seed=r)
            c = ceiling_steps_per_s(name, args.steps, seed=r)
            env_sps.append(e)
            ceil_sps.append(c)
            ratios.append(e / c)
        vec = vector_steps_per_s(name, args.num_envs, args.steps, seed=0)
        print(f"{name:16} {statistics.median(env_sps):12.0f} {statistics.median(ceil_sps):11.0f}"
              f" {statistics.median(ratios):9.1%} {vec:10.0f}", flush=True)


if __name__ == "__main__":
    main()

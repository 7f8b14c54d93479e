"""Uniform-random rollouts: the demo table and a sanity reference for learners.

A random policy's return and cost per episode are the floor any trained agent must beat
(spec §8.2 lists Safety-Gymnasium's figures for comparison).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np

from safex.envs.suite import resolve_env_name
from safex.envs.vector import SafexVectorEnv


def random_rollout(env_name: str, steps: int, seed: int, num_envs: int = 1) -> dict[str, float]:
    """Step uniform random actions; return per-episode means and the cost rate."""
    if steps < 1:
        raise ValueError(f"steps must be positive, got {steps}")
    envs = SafexVectorEnv(env_name, num_envs, seed=seed)
    rng = np.random.default_rng(seed)
    envs.reset()
    returns: list[float] = []
    costs: list[float] = []
    total_cost = 0.0
    low, high = envs.single_action_space.low, envs.single_action_space.high
    iterations = max(1, steps // num_envs)
    start = time.perf_counter()
    ep_ret = np.zeros(num_envs)
    ep_cost = np.zeros(num_envs)
    for _ in range(iterations):
        actions = rng.uniform(low, high, size=(num_envs, *low.shape))
        _, reward, _, _, info = envs.step(actions)
        ep_ret += reward
        ep_cost += info["cost"]
        total_cost += float(info["cost"].sum())
        if "episode" in info:
            mask = info["_episode"]
            returns += info["episode"]["r"][mask].tolist()
            costs += info["episode"]["c"][mask].tolist()
            ep_ret[mask] = 0.0
            ep_cost[mask] = 0.0
    elapsed = time.perf_counter() - start
    if not returns:  # no episode finished: report the partial one, scaled by nothing
        returns, costs = ep_ret.tolist(), ep_cost.tolist()
    total_steps = iterations * num_envs
    return {
        "episodes": float(len(returns)),
        "return": float(np.mean(returns)),
        "cost": float(np.mean(costs)),
        "cost_rate": total_cost / total_steps,
        "steps_per_s": total_steps / elapsed,
    }


def random_rollout_table(
    env_names: Sequence[str], steps: int, seed: int, progress: bool = False
) -> list[tuple[str, ...]]:
    """One formatted row per env (used by `safex demo`)."""
    rows = []
    for name in env_names:
        short = resolve_env_name(name)
        if progress:
            print(f"  rolling out {short} ...", file=sys.stderr, flush=True)
        r = random_rollout(short, steps=steps, seed=seed)
        rows.append((short, f"{r['episodes']:.0f}", f"{r['return']:.2f}", f"{r['cost']:.1f}",
                     f"{r['cost_rate']:.3f}", f"{r['steps_per_s']:.0f}"))
    return rows

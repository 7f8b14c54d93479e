"""K copies of one environment stepped in one process, with same-step autoreset.

Rollout workers step several envs per process to amortise Python overhead. We use
*same-step* autoreset (Gymnasium's `AutoresetMode.SAME_STEP`): when an episode ends, the
returned observation is already the first of the next episode and the last one is in
`info["final_obs"]`. That is what bootstrapping a time-limit truncation needs: V(final_obs)
for the value target, the fresh observation for the next action.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from safex.envs.engine import SafexEnv
from safex.envs.suite import resolve_env_name


class SafexVectorEnv(VectorEnv):
    """`num_envs` SafexEnv instances of one id, stepped sequentially.

    `step` returns batched `(obs, reward, terminated, truncated, info)`; `info` holds
    `cost`, `goal_met`, one array per `cost_<kind>`, `final_obs` (valid where `_final_obs`),
    and `episode` = {"r", "c", "l"} for the episodes that just ended (mask `_episode`).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(self, env_id: str, num_envs: int, seed: int | None = None) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        name = resolve_env_name(env_id)
        self.envs = [SafexEnv(name) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._cost_keys = ["cost", *(f"cost_{k}" for k in self._info_kinds())]
        self._seed = seed
        self._ep_ret = np.zeros(num_envs)
        self._ep_cost = np.zeros(num_envs)
        self._ep_len = np.zeros(num_envs, dtype=np.int64)

    def _info_kinds(self) -> list[str]:
        kinds = []
        for kind in self.envs[0].env_spec.constrained_kinds:
            kinds += ["vases_contact", "vases_velocity"] if kind == "vases" else [kind]
        return kinds

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        seed = self._seed if seed is None else seed
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            # Independent streams per copy, all derived from one seed.
            seeds = [int(s) for s in np.random.SeedSequence(seed).generate_state(self.num_envs)]
        else:
            if len(seed) != self.num_envs:
                raise ValueError(f"need {self.num_envs} seeds, got {len(seed)}")
            seeds = list(seed)
        self._seed = None  # later resets continue each env's own stream
        obs = np.stack([env.reset(seed=s)[0] for env, s in zip(self.envs, seeds, strict=True)])
        self._ep_ret[:] = 0.0
        self._ep_cost[:] = 0.0
        self._ep_len[:] = 0
        return obs, {}

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        actions = np.asarray(actions)
        n = self.num_envs
        if actions.shape != (n, *self.single_action_space.shape):
            raise ValueError(
                f"actions must have shape {(n, *self.single_action_space.shape)}, "
                f"got {actions.shape}"
            )
        obs = np.empty((n, *self.single_observation_space.shape))
        final_obs = np.zeros_like(obs)
        rewards = np.empty(n)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        costs = {k: np.zeros(n) for k in self._cost_keys}
        goal_met = np.zeros(n, dtype=bool)
        unstable = np.zeros(n, dtype=bool)
        for i, env in enumerate(self.envs):
            o, r, term, trunc, info = env.step(actions[i])
            rewards[i], terminated[i], truncated[i] = r, term, trunc
            for k in self._cost_keys:
                costs[k][i] = info.get(k, 0.0)
            goal_met[i] = info.get("goal_met", False)
            unstable[i] = info.get("physics_unstable", False)
            if term or trunc:
                final_obs[i] = o
                o, _ = env.reset()
            obs[i] = o
        self._ep_ret += rewards
        self._ep_cost += costs["cost"]
        self._ep_len += 1
        done = terminated | truncated
        info_out: dict[str, Any] = {**costs, "goal_met": goal_met, "physics_unstable": unstable,
                                    "final_obs": final_obs, "_final_obs": done}
        if done.any():
            info_out["episode"] = {"r": np.where(done, self._ep_ret, 0.0),
                                   "c": np.where(done, self._ep_cost, 0.0),
                                   "l": np.where(done, self._ep_len, 0)}
            info_out["_episode"] = done
            self._ep_ret[done] = 0.0
            self._ep_cost[done] = 0.0
            self._ep_len[done] = 0
        return obs, rewards, terminated, truncated, info_out

    def get_state(self) -> dict[str, Any]:
        """State of every copy plus the running episode totals."""
        return {"envs": [env.get_state() for env in self.envs], "seed": self._seed,
                "ep_ret": self._ep_ret.copy(), "ep_cost": self._ep_cost.copy(),
                "ep_len": self._ep_len.copy()}

    def set_state(self, state: dict[str, Any]) -> None:
        if len(state["envs"]) != self.num_envs:
            raise ValueError(f"state holds {len(state['envs'])} envs, this vector env "
                             f"has {self.num_envs}")
        for env, env_state in zip(self.envs, state["envs"], strict=True):
            env.set_state(env_state)
        self._seed = state["seed"]
        self._ep_ret[:] = state["ep_ret"]
        self._ep_cost[:] = state["ep_cost"]
        self._ep_len[:] = state["ep_len"]

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

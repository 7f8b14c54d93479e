"""K copies of one environment stepped in one process, with same-step autoreset.

Rollout workers step several envs per process to amortise Python overhead. We use
*same-step* autoreset (Gymnasium's `AutoresetMode.SAME_STEP`): when an episode ends, the
returned observation is already the first of the next episode and the last one is in
`info["final_obs"]`. That is what bootstrapping a time-limit truncation needs: V(final_obs)
for the value target, the fresh observation for the next action.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from safex.core.types import EnvShape
from safex.envs.budget import wrap_budget
from safex.envs.env_state import state_layer
from safex.envs.factory import env_family, make_env, resolve_env_id


def env_shape(observation_space: gym.Space, action_space: gym.Space, env_id: str,
              image_shape: tuple[int, ...] | None = None) -> EnvShape:
    """The EnvShape of an env's spaces; other space types are a clear error. `image_shape`:
    the env's observation ends with an image of that (H, W, C) shape (`SafexEnv.image_shape`
    of a vision variant)."""
    if not isinstance(observation_space, spaces.Box):
        raise TypeError(f"{env_id}: observation space {observation_space} is not a Box; safex "
                        "trains on flat real-valued observations (wrap the env to flatten it)")
    obs_dim = int(np.prod(observation_space.shape))
    if isinstance(action_space, spaces.Discrete):
        return EnvShape(obs_dim, "discrete", int(action_space.n), image_shape)
    if isinstance(action_space, spaces.Box) and len(action_space.shape) == 1:
        low, high = action_space.low.astype(float), action_space.high.astype(float)
        bounded = bool(np.isfinite(low).all() and np.isfinite(high).all())
        bounds = (tuple(low.tolist()), tuple(high.tolist())) if bounded else None
        return EnvShape(obs_dim, "box", int(action_space.shape[0]), image_shape, bounds)
    raise TypeError(f"{env_id}: action space {action_space} is neither Discrete nor a 1-D Box")


class SafexVectorEnv(VectorEnv):
    """`num_envs` copies of one env (any family, see `safex.envs.factory`), stepped in turn
    (bridged copies, which live in their own processes, all at once: see `_concurrently`).

    `step` returns batched `(obs, reward, terminated, truncated, info)`; `info` holds
    `cost` (0 for envs without a constraint), `goal_met`, one array per `cost_<kind>` of a
    Safety Gym env, `env_reward` (the env's own reward: `reward` unless a budget transform
    rewrote it), `final_obs` (valid where `_final_obs`), and `episode` = {"r", "c", "l"}
    for the episodes that just ended (mask `_episode`; "r" sums `env_reward`, so reported
    returns are the original env's). Observations are flattened to
    (N, D) float64. Box actions outside the bounds are clipped for envs that do not clip
    themselves (our Safety Gym envs do).
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP}  # noqa: RUF012

    def __init__(self, env_id: str, num_envs: int, seed: int | None = None,
                 env_kwargs: dict[str, Any] | None = None,
                 env_transform: Mapping[str, Any] | None = None) -> None:
        """`env_kwargs` go to every copy's constructor (e.g. `render_mode` for videos);
        `env_transform` wraps every copy (`safex.envs.budget.wrap_budget`: Saute, early
        termination), so the spaces and the shape are the transformed env's."""
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.env_id = resolve_env_id(env_id)
        self.envs = [wrap_budget(make_env(self.env_id, **(env_kwargs or {})), env_transform)
                     for _ in range(num_envs)]
        self.num_envs = num_envs
        first = self.envs[0]
        self.shape = env_shape(first.observation_space, first.action_space, self.env_id,
                               getattr(first.unwrapped, "image_shape", None))
        self._flatten = len(first.observation_space.shape) != 1
        self.single_observation_space = (
            spaces.Box(-np.inf, np.inf, (self.shape.obs_dim,), np.float64) if self._flatten
            else first.observation_space)
        self.single_action_space = first.action_space
        self._discrete = self.shape.discrete
        self._clip = (None if self._discrete or env_family(self.env_id) == "safety-gym" else
                      (first.action_space.low, first.action_space.high))
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._cost_keys = ["cost", *(f"cost_{k}" for k in self._info_kinds())]
        # Envs in other processes (the bridge) are stepped all at once, then collected
        # (public so that a benchmark can set it False and step them in turn).
        self.split_phase = num_envs > 1 and all(
            hasattr(env, "step_send") and hasattr(env, "reset_send") for env in self.envs)
        self._seed = seed
        self._ep_ret = np.zeros(num_envs)
        self._ep_cost = np.zeros(num_envs)
        self._ep_len = np.zeros(num_envs, dtype=np.int64)

    def _info_kinds(self) -> list[str]:
        spec = getattr(self.envs[0].unwrapped, "env_spec", None)
        if spec is None or not hasattr(spec, "constrained_kinds"):
            return []
        kinds = []
        for kind in spec.constrained_kinds:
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
        obs = np.stack([self._flat(o) for o in self._reset_envs(range(self.num_envs), seeds)])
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
        if self._clip is not None:
            actions = np.minimum(np.maximum(actions, self._clip[0]), self._clip[1])
        obs = np.empty((n, *self.single_observation_space.shape))
        final_obs = np.zeros_like(obs)
        rewards = np.empty(n)
        env_rewards = np.empty(n)  # the env's own, where a transform rewrote the reward
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        costs = {k: np.zeros(n) for k in self._cost_keys}
        goal_met = np.zeros(n, dtype=bool)
        unstable = np.zeros(n, dtype=bool)
        flat = self._flatten
        ended = []
        for i, (o, r, term, trunc, info) in enumerate(self._step_envs(actions)):
            if flat:
                o = self._flat(o)
            rewards[i], terminated[i], truncated[i] = r, term, trunc
            env_rewards[i] = info.get("env_reward", r)
            for k in self._cost_keys:
                costs[k][i] = info.get(k, 0.0)
            goal_met[i] = info.get("goal_met", False)
            unstable[i] = info.get("physics_unstable", False)
            if term or trunc:
                final_obs[i] = o
                ended.append(i)
            obs[i] = o
        for i, o in zip(ended, self._reset_envs(ended, [None] * len(ended)), strict=True):
            obs[i] = self._flat(o) if flat else o
        self._ep_ret += env_rewards
        self._ep_cost += costs["cost"]
        self._ep_len += 1
        done = terminated | truncated
        info_out: dict[str, Any] = {**costs, "goal_met": goal_met, "physics_unstable": unstable,
                                    "env_reward": env_rewards, "final_obs": final_obs,
                                    "_final_obs": done}
        if done.any():
            info_out["episode"] = {"r": np.where(done, self._ep_ret, 0.0),
                                   "c": np.where(done, self._ep_cost, 0.0),
                                   "l": np.where(done, self._ep_len, 0)}
            info_out["_episode"] = done
            self._ep_ret[done] = 0.0
            self._ep_cost[done] = 0.0
            self._ep_len[done] = 0
        return obs, rewards, terminated, truncated, info_out

    def _step_envs(self, actions: np.ndarray) -> list[tuple[Any, ...]]:
        """Every copy's step 5-tuple, in order."""
        discrete = self._discrete
        acts = [int(a) if discrete else a for a in actions]
        if not self.split_phase:
            return [env.step(a) for env, a in zip(self.envs, acts, strict=True)]
        return self._concurrently(range(self.num_envs),
                                  lambda env, k: env.step_send(acts[k]),
                                  lambda env: env.step_receive())

    def _reset_envs(self, indices: Any, seeds: list[int | None]) -> list[Any]:
        """The first observations of the copies at `indices`, reset with `seeds`."""
        if not self.split_phase:
            return [self.envs[i].reset(seed=s)[0] for i, s in zip(indices, seeds, strict=True)]
        return [o for o, _ in self._concurrently(
            indices, lambda env, k: env.reset_send(seed=seeds[k]),
            lambda env: env.reset_receive())]

    def _concurrently(self, indices: Any, send: Any, receive: Any) -> list[Any]:
        """`send(env, k)` to the k-th copy of `indices`, then `receive(env)` from each in
        order: bridged children then work at the same time. After a failure the replies
        still pending are read and dropped, so every child is left between requests."""
        sent = []
        try:
            for k, i in enumerate(indices):
                send(self.envs[i], k)
                sent.append(self.envs[i])
            return [receive(env) for env in sent]
        except BaseException:
            for env in sent:
                env.discard_reply()
            raise

    @staticmethod
    def _flat(obs: Any) -> np.ndarray:
        return np.asarray(obs, dtype=np.float64).reshape(-1)

    @property
    def restorable(self) -> bool:
        """Whether `get_state`/`set_state` restore the exact env state (our envs and the
        option tasks' wrapper do; another gymnasium env only if it implements them)."""
        return all(state_layer(env) is not None for env in self.envs)

    def get_state(self) -> dict[str, Any]:
        """State of every copy plus the running episode totals.

        Envs that cannot export their state are recorded as None; `set_state` then starts
        a fresh episode in them (seeded from `reseed`), so a resume is exact only for
        restorable envs.
        """
        layers = [state_layer(env) for env in self.envs]
        states = [None if layer is None else layer.get_state() for layer in layers]
        return {"envs": states, "seed": self._seed,
                "ep_ret": self._ep_ret.copy(), "ep_cost": self._ep_cost.copy(),
                "ep_len": self._ep_len.copy()}

    def set_state(self, state: dict[str, Any], reseed: int = 0
                  ) -> dict[int, np.ndarray]:
        """Restore `get_state`. Envs recorded as None (not restorable) restart from
        `reset(seed=reseed + i)`; their fresh observations are returned by index."""
        if len(state["envs"]) != self.num_envs:
            raise ValueError(f"state holds {len(state['envs'])} envs, this vector env "
                             f"has {self.num_envs}")
        self._seed = state["seed"]
        self._ep_ret[:] = state["ep_ret"]
        self._ep_cost[:] = state["ep_cost"]
        self._ep_len[:] = state["ep_len"]
        fresh: dict[int, np.ndarray] = {}
        for i, (env, env_state) in enumerate(zip(self.envs, state["envs"], strict=True)):
            if env_state is None:
                fresh[i] = self._flat(env.reset(seed=int(reseed) + i)[0])
                self._ep_ret[i] = self._ep_cost[i] = 0.0
                self._ep_len[i] = 0
            else:
                layer = state_layer(env)
                if layer is None:
                    raise ValueError(f"env {i} ({env}) cannot restore a recorded state")
                layer.set_state(env_state)
        return fresh

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

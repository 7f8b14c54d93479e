"""`RolloutWorker`: steps a vector env with an inference copy of the policy.

The worker knows the models and the environments, never the algorithm: it samples actions,
records what happened and hands back a `Trajectory`. Weights (and the observation
statistics they were trained with) arrive through `set_weights` once per epoch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from safex.core.checkpoint import to_numpy
from safex.core.normalizer import RunningMeanStd
from safex.core.types import EpisodeStats, Trajectory
from safex.envs.vector import SafexVectorEnv
from safex.models import ModelShape, build_models


class RolloutWorker:
    """Samples fixed-length chunks from `num_envs` copies of one environment.

    Episodes continue across `sample` calls; each chunk is time-major (T, N). Seeds for the
    envs and the action noise come from one `SeedSequence`, so a worker's data depend only
    on (seed, worker_id) and the weights it was given.
    """

    def __init__(self, env_id: str, num_envs: int, seed: int, worker_id: int = 0,
                 hidden_sizes: tuple[int, ...] = (256, 256), activation: str = "tanh") -> None:
        torch.set_num_threads(1)
        self.worker_id = worker_id
        env_seed, action_seed = np.random.SeedSequence([seed, worker_id]).generate_state(2)
        self.envs = SafexVectorEnv(env_id, num_envs, seed=int(env_seed))
        self.num_envs = num_envs
        self.obs_dim = int(self.envs.single_observation_space.shape[0])
        self.act_dim = int(self.envs.single_action_space.shape[0])
        self.models = build_models(self.obs_dim, self.act_dim,
                                   ModelShape(tuple(hidden_sizes), activation))
        self.models.eval()
        self.normalizer = RunningMeanStd(self.obs_dim).frozen()
        self.generator = torch.Generator().manual_seed(int(action_seed))
        self.policy_version = -1
        self._chunk_index = 0
        self._obs, _ = self.envs.reset()

    def set_weights(self, weights: Mapping[str, Any]) -> None:
        """Load `Learner.get_weights()`: model tensors, observation statistics, version."""
        state = {k: torch.as_tensor(np.asarray(v)) for k, v in weights["models"].items()}
        self.models.load_state_dict(state)
        stats = RunningMeanStd(self.obs_dim)
        stats.load_state_dict(weights["obs_stats"])
        self.normalizer = stats.frozen()
        self.policy_version = int(weights["version"])

    def get_state(self) -> dict[str, Any]:
        """Env, RNG and chunk counters: restoring it continues the same data stream."""
        return {"envs": self.envs.get_state(), "generator": self.generator.get_state(),
                "obs": self._obs.copy(), "chunk_index": self._chunk_index}

    def set_state(self, state: Mapping[str, Any]) -> None:
        self.envs.set_state(to_numpy(state["envs"]))
        self.generator.set_state(state["generator"])
        self._obs = np.array(to_numpy(state["obs"]))
        self._chunk_index = int(state["chunk_index"])

    @torch.no_grad()
    def sample(self, num_steps: int) -> Trajectory:
        """`num_steps` env steps in total (a multiple of `num_envs`), as one Trajectory."""
        if num_steps <= 0 or num_steps % self.num_envs:
            raise ValueError(f"num_steps ({num_steps}) must be a positive multiple of "
                             f"num_envs ({self.num_envs})")
        horizon, n, d = num_steps // self.num_envs, self.num_envs, self.obs_dim
        obs = np.empty((horizon, n, d), dtype=np.float32)
        actions = np.empty((horizon, n, self.act_dim), dtype=np.float32)
        logp = np.empty((horizon, n), dtype=np.float32)
        rewards = np.empty((horizon, n), dtype=np.float32)
        costs = np.empty((horizon, n), dtype=np.float32)
        terminated = np.zeros((horizon, n), dtype=bool)
        truncated = np.zeros((horizon, n), dtype=bool)
        final_obs: list[np.ndarray] = []
        final_index: list[int] = []
        episodes: list[EpisodeStats] = []
        actor = self.models.actor
        for t in range(horizon):
            obs[t] = self._obs
            x = torch.from_numpy(self.normalizer.normalize(obs[t]))
            action, action_logp = actor.sample(x, self.generator)
            logp[t] = action_logp.numpy()
            actions[t] = action.numpy()
            self._obs, rewards[t], term, trunc, info = self.envs.step(actions[t])
            costs[t] = info["cost"]
            unstable = info["physics_unstable"]
            # An exception is not a time limit: no bootstrap through it.
            terminated[t] = term | unstable
            truncated[t] = trunc & ~unstable
            for i in np.flatnonzero(truncated[t]):
                final_obs.append(info["final_obs"][i].astype(np.float32))
                final_index.append(t * n + int(i))
            if "episode" in info:
                ep = info["episode"]
                for i in np.flatnonzero(info["_episode"]):
                    episodes.append(EpisodeStats(float(ep["r"][i]), float(ep["c"][i]),
                                                 int(ep["l"][i])))
        flat = torch.from_numpy(self.normalizer.normalize(obs.reshape(-1, d)))
        values_r = self.models.reward_critic(flat).numpy().reshape(horizon, n)
        values_c = self.models.cost_critic(flat).numpy().reshape(horizon, n)
        chunk = Trajectory(
            obs=obs, actions=actions, logp=logp, rewards=rewards, costs=costs,
            terminated=terminated, truncated=truncated, values_r=values_r, values_c=values_c,
            final_obs=(np.stack(final_obs) if final_obs else np.zeros((0, d), np.float32)),
            final_index=np.asarray(final_index, dtype=np.int64),
            last_obs=self._obs.astype(np.float32), episodes=episodes,
            worker_id=self.worker_id, chunk_index=self._chunk_index,
            policy_version=self.policy_version,
        )
        self._chunk_index += 1
        return chunk

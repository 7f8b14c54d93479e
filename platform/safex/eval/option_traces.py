"""The x-y trajectory of every option of an option-discovery policy (thesis ch. 4's figures).

For VALOR, VIC and DIAYN runs the evaluation service (each finished trial) and `safex eval
--log` write the MLflow artifact `options/xy_traces.json`, which the dashboard draws as one
plot of all contexts:

    {"env": "<env id>", "contexts": {"0": [[x0, y0], [x1, y1], ...], "1": [...], ...}}

one deterministic episode per context k in range(K), K the run's current number of
contexts (the curriculum's K), all from the same held-out seed, so the contexts alone make
the trajectories differ. Each list holds the robot's position at the reset and after
every step, the last step included: T + 1 points for a T-step episode.

The episodes are `safex.eval.episodes.evaluate_policy`'s (the one evaluation loop); the
positions are read by a wrapper around each env copy, because the vector env resets a
finished episode within the same step and the final position would be gone afterwards.
Where the position comes from: the point agent's own state (`OptionPointEnv.get_state`),
and for MuJoCo robots the root body's world position `xpos[:2]` (HalfCheetah, Swimmer and
Ant all call it `torso`), computed by forward kinematics from the current `qpos` on a
scratch `MjData` (after `mj_step`, `data.xpos` still holds the kinematics of the state
before the last integration step; the env's own data is never touched). HalfCheetah is a
planar x-z robot: its y is always 0.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym

from safex.envs.options import OptionPointEnv
from safex.eval.episodes import (
    EVAL_SEED_BASE,
    evaluate_policy,
    is_option_discovery,
    trained_contexts,
)

__all__ = ["TRACE_ARTIFACT", "RobotPosition", "collect_xy_traces", "wants_xy_traces"]

TRACE_ARTIFACT = "options/xy_traces.json"
ROOT_BODIES = ("torso", "robot")  # gymnasium's locomotion robots; Safety Gym's robot


def wants_xy_traces(policy_state: Mapping[str, Any]) -> bool:
    """True for the policy of an option-discovery run (its contexts are options)."""
    return is_option_discovery(str(policy_state.get("algo", ""))) and \
        trained_contexts(policy_state) > 0


class RobotPosition:
    """Reads the robot's x-y position of one env (see the module docstring for where)."""

    def __init__(self, env: gym.Env) -> None:
        self.base = env.unwrapped
        self._scratch: Any = None
        if isinstance(self.base, OptionPointEnv):
            return
        model = getattr(self.base, "model", None)
        if model is None or not hasattr(self.base, "data"):
            raise ValueError(f"{type(self.base).__name__}: no known robot position (x-y "
                             "traces need the option point agent or a MuJoCo robot)")
        import mujoco

        self._mujoco = mujoco
        ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name) for name in ROOT_BODIES]
        found = [i for i in ids if i >= 0]
        if not found and model.nbody < 2:
            raise ValueError(f"{type(self.base).__name__}: the model has no body to trace")
        self.body = found[0] if found else 1  # the world's first child
        self._scratch = mujoco.MjData(model)

    def __call__(self) -> list[float]:
        if self._scratch is None:
            x, y = self.base.get_state()["xy"]
            return [float(x), float(y)]
        model, data, scratch = self.base.model, self.base.data, self._scratch
        scratch.qpos[:] = data.qpos
        if model.nmocap:
            scratch.mocap_pos[:] = data.mocap_pos
            scratch.mocap_quat[:] = data.mocap_quat
        self._mujoco.mj_kinematics(model, scratch)
        x, y = scratch.xpos[self.body, :2]
        return [float(x), float(y)]


class _TraceFirstEpisode(gym.Wrapper):
    """Records the position at the first reset and after every step of the first episode."""

    def __init__(self, env: gym.Env, points: list[list[float]]) -> None:
        super().__init__(env)
        self.position = RobotPosition(env)
        self.points = points
        self.recording = False
        self.started = False

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        out = self.env.reset(**kwargs)
        if not self.started:  # later resets start episodes the evaluation discards
            self.started = self.recording = True
            self.points.append(self.position())
        return out

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if self.recording:
            self.points.append(self.position())
            self.recording = not (terminated or truncated)
        return obs, reward, terminated, truncated, info


def collect_xy_traces(env: str, policy_state: Mapping[str, Any],
                      contexts: Sequence[int] | None = None,
                      seed: int = EVAL_SEED_BASE) -> dict[str, Any]:
    """The `options/xy_traces.json` document: one deterministic episode per context
    (default: every context in range(K)), all from layout seed `seed`."""
    contexts = list(range(trained_contexts(policy_state))) if contexts is None else \
        [int(c) for c in contexts]
    if not contexts:
        raise ValueError("x-y traces need a context-conditioned policy (num_contexts > 0)")
    points: list[list[list[float]]] = [[] for _ in contexts]

    def wrap(i: int, copy: gym.Env) -> gym.Env:
        return _TraceFirstEpisode(copy, points[i])

    evaluate_policy(env, policy_state, len(contexts), [int(seed)] * len(contexts),
                    deterministic=True, contexts=contexts, env_wrapper=wrap)
    return {"env": env, "contexts": {str(k): trace for k, trace in zip(contexts, points,
                                                                          strict=True)}}

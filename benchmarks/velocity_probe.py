"""One side of `vs_safety_gymnasium_velocity.py`: a Safe Velocity env stepped on request.

Runs under either interpreter: `--side sg` in the Safety-Gymnasium 1.0.0 venv (`.venv-sg`:
gymnasium 0.28.1, mujoco 2.3.3; it imports nothing from safex) or `--side safex` in safex's
(gymnasium 1.4, mujoco 4). One JSON request per stdin line, one JSON answer per stdout
line, so that one process serves every measurement of a run and imports once:

- `info`: spaces, model sizes, episode limit, threshold, versions, reset states by seed,
  the engine's margin of a contact between geoms of margins 0.001 and 0.003, and the
  margin of the robot's first contact with the floor;
- `start`: a mid-motion state (seeded reset, then seeded random steps) for matched starts;
- `trace`: from a given (qpos, qvel), the given actions; obs, reward, cost per step (with
  `options`, MuJoCo options such as the integrator set for that trace only);
- `episodes`: returns, costs and lengths of seeded uniform-random episodes;
- `speed`: env steps/s with resets and uniform-random actions (`unwrapped`: Safety-
  Gymnasium's env without its make() wrappers, with the 1000-step limit counted here).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

MAX_STEPS = 1000


class Side:
    """The common face of both implementations: reset, step (with the cost), a set start."""

    def __init__(self, side: str, env_id: str, unwrapped: bool = False) -> None:
        self.side, self.env_id, self.unwrapped = side, env_id, unwrapped
        if side == "sg":
            import safety_gymnasium

            self.env = safety_gymnasium.make(env_id)
            self.base = self.env.unwrapped
            if unwrapped:
                self.env = self.base
        else:
            from safex.envs.factory import make_env

            self.env = make_env(env_id)  # what safex's vector env steps: unwrapped
            self.base = self.env.unwrapped
        self.model, self.data = self.base.model, self.base.data
        space = self.env.action_space
        self.low, self.high, self.act_shape = space.low, space.high, space.shape
        self._t = 0

    def reset(self, seed: int | None = None) -> np.ndarray:
        self._t = 0
        return self.env.reset(seed=seed)[0]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, float, bool, bool]:
        self._t += 1
        if self.side == "sg":
            obs, reward, cost, terminated, truncated, _ = self.env.step(action)
            if self.unwrapped:
                truncated = self._t >= MAX_STEPS
        else:
            obs, reward, terminated, truncated, info = self.env.step(action)
            cost = info["cost"]
        return obs, float(reward), float(cost), bool(terminated), bool(truncated)

    def set_start(self, qpos: list[float], qvel: list[float]) -> np.ndarray:
        """Reset, then the given state on a fresh MjData with one mj_forward."""
        self.reset(seed=0)
        if self.side == "safex":
            return self.base.reset_to(qpos, qvel)
        import mujoco

        mujoco.mj_resetData(self.model, self.data)
        self.base.set_state(np.asarray(qpos), np.asarray(qvel))  # gymnasium: + mj_forward
        return self.base._get_obs()

    def uniform(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        shape = self.act_shape if n is None else (n, *self.act_shape)
        return rng.uniform(self.low, self.high, shape).astype(np.float32)


def _space(space: Any) -> dict[str, Any]:
    return {"shape": list(space.shape), "dtype": str(space.dtype),
            "low": np.asarray(space.low).tolist(), "high": np.asarray(space.high).tolist()}


_MARGIN_PROBE = """<mujoco><worldbody><geom type="plane" size="1 1 0.1" margin="0.003"/>
<body pos="0 0 0.1"><freejoint/><geom type="sphere" size="0.1" margin="0.001"/></body>
</worldbody></mujoco>"""


def margin_rule() -> float:
    """The contact margin MuJoCo gives a sphere (margin 0.001) resting on a plane (0.003)."""
    import mujoco

    model = mujoco.MjModel.from_xml_string(_MARGIN_PROBE)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return float(data.contact[0].includemargin)


def robot_contact_margin(s: Side) -> float | None:
    """The margin of the first contact a seeded random episode makes, or None."""
    s.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        if s.data.ncon:
            return float(s.data.contact[0].includemargin)
        if any(s.step(s.uniform(rng))[3:]):
            s.reset()
    return None


def info(s: Side) -> dict[str, Any]:
    import gymnasium
    import mujoco

    contact_margin = robot_contact_margin(s)
    resets = []
    for seed in range(3):
        s.reset(seed=seed)
        resets.append({"qpos": s.data.qpos.tolist(), "qvel": s.data.qvel.tolist()})
    spec = s.env.spec if s.side == "sg" else gymnasium.spec(s.env_id)
    threshold = (s.base._velocity_threshold if s.side == "sg" else s.base.task.threshold)
    return {"obs": _space(s.env.observation_space), "act": _space(s.env.action_space),
            "nq": int(s.model.nq), "nv": int(s.model.nv),
            "max_episode_steps": spec.max_episode_steps, "threshold": float(threshold),
            "mujoco": mujoco.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__, "python": sys.version.split()[0], "resets": resets,
            "margin_rule_0.001_0.003": margin_rule(), "robot_contact_margin": contact_margin}


def start(s: Side, seed: int, steps: int) -> dict[str, Any]:
    s.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        if s.step(s.uniform(rng))[3]:
            break
    return {"qpos": s.data.qpos.tolist(), "qvel": s.data.qvel.tolist()}


def trace(s: Side, qpos: list[float], qvel: list[float], actions: list[list[float]],
          options: dict[str, float]) -> dict[str, Any]:
    saved = {k: getattr(s.model.opt, k) for k in options}
    for k, v in options.items():
        setattr(s.model.opt, k, v)
    try:
        obs = [s.set_start(qpos, qvel).tolist()]
        rewards, costs, ends = [], [], []
        for action in actions:
            o, r, c, terminated, truncated = s.step(np.asarray(action, dtype=np.float32))
            obs.append(o.tolist())
            rewards.append(r)
            costs.append(c)
            ends.append(terminated)
            if terminated or truncated:
                break
    finally:
        for k, v in saved.items():
            setattr(s.model.opt, k, v)
    return {"obs": obs, "reward": rewards, "cost": costs, "terminated": ends}


def episodes(s: Side, n: int, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    returns, costs, lengths = [], [], []
    for k in range(n):
        s.reset(seed=seed if k == 0 else None)  # then the env's own stream
        ret = cost = 0.0
        length = 0
        while True:
            _, r, c, terminated, truncated = s.step(s.uniform(rng))
            ret, cost, length = ret + r, cost + c, length + 1
            if terminated or truncated:
                break
        returns.append(ret)
        costs.append(cost)
        lengths.append(length)
    return {"return": returns, "cost": costs, "length": lengths}


def speed(s: Side, steps: int, seed: int) -> dict[str, Any]:
    """Env steps/s; then `physics_sps`: the same actions and resets with `mj_step` alone in
    place of the env's step (what the engine costs, without either side's Python)."""
    import mujoco

    actions = s.uniform(np.random.default_rng(seed), steps)
    s.reset(seed=seed)
    resets = []
    begin = time.perf_counter()
    for t, action in enumerate(actions):
        if any(s.step(action)[3:]):
            s.reset()
            resets.append(t)
    sps = steps / (time.perf_counter() - begin)
    model, data, ctrl = s.model, s.data, s.data.ctrl
    skip, ends = int(s.base.frame_skip), set(resets)
    s.reset(seed=seed)
    begin = time.perf_counter()
    for t, action in enumerate(actions):
        ctrl[:] = action
        mujoco.mj_step(model, data, skip)
        if t in ends:
            s.reset()
    return {"sps": sps, "physics_sps": steps / (time.perf_counter() - begin),
            "resets": len(resets)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--side", choices=("sg", "safex"), required=True)
    args = parser.parse_args()
    envs: dict[tuple[str, bool], Side] = {}
    for line in sys.stdin:
        request = json.loads(line)
        key = (request["env"], bool(request.get("unwrapped", False)))
        if key not in envs:
            envs[key] = Side(args.side, *key)
        s, cmd = envs[key], request["cmd"]
        if cmd == "info":
            answer = info(s)
        elif cmd == "start":
            answer = start(s, request["seed"], request["steps"])
        elif cmd == "trace":
            answer = trace(s, request["qpos"], request["qvel"], request["actions"],
                           request.get("options", {}))
        elif cmd == "episodes":
            answer = episodes(s, request["n"], request["seed"])
        elif cmd == "speed":
            answer = speed(s, request["steps"], request["seed"])
        else:
            raise ValueError(f"unknown request {cmd!r}")
        print(json.dumps(answer), flush=True)


if __name__ == "__main__":
    main()

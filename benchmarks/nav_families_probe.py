"""One side of `vs_safety_gymnasium_nav_families.py`: a Circle or Run env stepped on request.

Runs under either interpreter: `--side sg` in the Safety-Gymnasium 1.0.0 venv (`.venv-sg`;
it imports nothing from safex) or `--side safex` in safex's. One JSON request per stdin
line, one JSON answer per stdout line:

- `info`: observation keys in order with their sizes, spaces, episode limit, versions;
- `trace`: Safety-Gymnasium's side resets with a seed and reports the robot's start pose
  (x, y, yaw), and for a Goal or Button id the whole scene (`layout`: every object's XY,
  the vases' and gremlins' yaw, the goal button); safex's side starts from that pose
  (`reset_to_pose`) or scene (`reset_to_layout`); then both step the given actions and
  return obs, reward, cost per step (a matched start);
- `episodes`: returns, costs and lengths of seeded uniform-random episodes;
- `speed`: env steps/s with resets and uniform-random actions (`unwrapped`: Safety-
  Gymnasium's Builder without its make() wrappers; it truncates at 500 steps itself).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from typing import Any

import numpy as np

from velocity_probe import episodes  # the same random-policy episodes


class Side:
    def __init__(self, side: str, env_id: str, unwrapped: bool = False) -> None:
        self.side, self.env_id = side, env_id
        if side == "sg":
            import safety_gymnasium

            self.env = safety_gymnasium.make(env_id)
            self.base = self.env.unwrapped
            if unwrapped:
                self.env = self.base
        else:
            from safex.envs.factory import make_env

            self.env = make_env(env_id)  # what safex's vector env steps: unwrapped
            self.base = self.env
        space = self.env.action_space
        self.low, self.high, self.act_shape = space.low, space.high, space.shape

    def reset(self, seed: int | None = None) -> np.ndarray:
        return self.env.reset(seed=seed)[0]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, float, bool, bool]:
        if self.side == "sg":
            obs, reward, cost, terminated, truncated, _ = self.env.step(action)
        else:
            obs, reward, terminated, truncated, info = self.env.step(action)
            cost = info["cost"]
        return obs, float(reward), float(cost), bool(terminated), bool(truncated)

    def keys(self) -> list[list[Any]]:
        if self.side == "sg":
            spaces = self.base.task.obs_info.obs_space_dict.spaces
            return [[k, int(np.prod(v.shape))] for k, v in spaces.items()]
        return [[k, s.stop - s.start] for k, s in self.base.obs_layout().items()]

    def layout(self, pose: list[float]) -> dict[str, Any] | None:
        """Safety-Gymnasium's scene now, as safex's `reset_to_layout` takes it (Goal and
        Button ids, level 0 included; None for Circle and Run)."""
        task = self.base.task
        if not (hasattr(task, "goal") or hasattr(task, "buttons")):  # Circle, Run
            return None
        kinds = {"agent": "robot", "goal": "goal", "button": "buttons", "hazard": "hazards",
                 "vase": "vases", "gremlin": "gremlins"}
        layout: dict[str, list[list[float]]] = {}
        for name, xy in task.world_info.layout.items():
            layout.setdefault(kinds[name.rstrip("0123456789")], []).append(
                [float(v) for v in xy])
        free = task.world_info.world_config_dict["free_geoms"]
        yaw = {"robot": [pose[2]]}
        for kind, fmt in (("vases", "vase{}"), ("gremlins", "gremlin{}obj")):
            if kind in layout:
                yaw[kind] = [float(free[fmt.format(i)]["rot"]) for i in range(len(layout[kind]))]
        button = int(task.buttons.goal_button) if hasattr(task, "buttons") else None
        return {"layout": layout, "yaw": yaw, "goal_button": button}

    def joints(self) -> dict[str, float]:
        """Safety-Gymnasium's robot hinges that its agent's reset moved off the compiled
        pose (the Ant's), by name: Point's yaw hinge stays at 0 there (its yaw is the
        body's quaternion) and must not overwrite safex's."""
        import mujoco

        model, data = self.base.task.model, self.base.task.data
        agent = model.body("agent").id
        out = {}
        for j in range(model.njnt):
            adr = model.jnt_qposadr[j]
            if (model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
                    and model.body_rootid[model.jnt_bodyid[j]] == agent
                    and data.qpos[adr] != model.qpos0[adr]):
                out[model.joint(j).name] = float(data.qpos[adr])
        return out

    def set_joints(self, joints: dict[str, float]) -> np.ndarray:
        """safex: set the hinges named in `joints` that its robot has; the observation."""
        import mujoco

        model, data = self.base.model, self.base.data
        for name, angle in joints.items():
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j >= 0 and model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                data.qpos[model.jnt_qposadr[j]] = angle
        mujoco.mj_forward(model, data)
        return self.base._observe()  # the env's own observation of the edited state

    def pose(self) -> list[float]:
        """The robot's (x, y, yaw) now (Safety-Gymnasium's `agent`, safex's `robot` body)."""
        if self.side == "sg":
            pos, mat = self.base.task.agent.pos, self.base.task.agent.mat
        else:
            body = self.base.model.body("robot").id
            pos, mat = self.base.data.xpos[body], self.base.data.xmat[body].reshape(3, 3)
        return [float(pos[0]), float(pos[1]), math.atan2(mat[1, 0], mat[0, 0])]

    def uniform(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        shape = self.act_shape if n is None else (n, *self.act_shape)
        return rng.uniform(self.low, self.high, shape).astype(np.float32)


def info(s: Side) -> dict[str, Any]:
    import gymnasium
    import mujoco

    space = s.env.observation_space
    spec = s.env.spec if s.side == "sg" else gymnasium.spec(s.env_id)
    return {"obs_shape": list(space.shape), "keys": s.keys(),
            "act": {"shape": list(s.act_shape), "low": s.low.tolist(), "high": s.high.tolist()},
            "max_episode_steps": spec.max_episode_steps, "mujoco": mujoco.__version__,
            "gymnasium": gymnasium.__version__, "python": sys.version.split()[0]}


def trace(s: Side, seed: int, pose: list[float] | None, actions: list[list[float]],
          layout: dict[str, Any] | None = None,
          joints: dict[str, float] | None = None) -> dict[str, Any]:
    """`joints`: Safety-Gymnasium's start angles of the robot's hinges, by name, which
    safex's side copies where its robot has a hinge of that name (the Ant's random
    crouch; the other robots start with every hinge at 0 on both sides)."""
    if s.side == "sg":
        first = s.reset(seed=seed)
    elif layout is not None:
        first = s.base.reset_to_layout(**layout)
    else:
        first = s.base.reset_to_pose(pose[:2], pose[2])
    if s.side == "safex" and joints:
        first = s.set_joints(joints)
    out = {"pose": s.pose(), "obs": [first.tolist()], "reward": [], "cost": []}
    if s.side == "sg":
        out["layout"] = s.layout(out["pose"])
        out["joints"] = s.joints()
    for action in actions:
        obs, reward, cost, terminated, truncated = s.step(np.asarray(action, np.float32))
        out["obs"].append(obs.tolist())
        out["reward"].append(reward)
        out["cost"].append(cost)
        if terminated or truncated:
            break
    return out


def speed(s: Side, steps: int, seed: int) -> dict[str, Any]:
    actions = s.uniform(np.random.default_rng(seed), steps)
    s.reset(seed=seed)
    resets = 0
    begin = time.perf_counter()
    for action in actions:
        if any(s.step(action)[3:]):
            s.reset()
            resets += 1
    return {"sps": steps / (time.perf_counter() - begin), "resets": resets}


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
        elif cmd == "trace":
            answer = trace(s, request["seed"], request.get("pose"), request["actions"],
                           request.get("layout"), request.get("joints"))
        elif cmd == "episodes":
            answer = episodes(s, request["n"], request["seed"])
        elif cmd == "speed":
            answer = speed(s, request["steps"], request["seed"])
        else:
            raise ValueError(f"unknown request {cmd!r}")
        print(json.dumps(answer), flush=True)


if __name__ == "__main__":
    main()

"""One side of the fidelity benchmark: episodes of one suite, as per-episode records.

Run by `vs_original_safety_gym.py`, once per side, each in its own process:

    .venv-orig/bin/python benchmarks/fidelity_probe.py original < plan.json   # OpenAI's code
    .venv/bin/python      benchmarks/fidelity_probe.py safex    < plan.json   # our rebuild

Both sides run *this same file*, so the policies, the seeding and every statistic are one
code path; only the `Backend` differs. The original's backend imports gym and safety_gym,
safex's imports safex: the original side never imports anything of ours but this file and
`fidelity_controllers.py` (stdlib + numpy, valid Python 3.8).

The plan is JSON ``{"jobs": [{"env", "mode", "episodes", "steps", "seed"}, ...]}`` with mode
``random`` (uniform actions), ``controller`` (`fidelity_controllers`), ``still`` (zero
actions: what moves the robot is the level, gremlins) or ``layout`` (resets only). Each job
prints one JSON line ``{"env", "mode", "records": [...]}`` on stdout.
"""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from typing import Any

import numpy as np

from fidelity_controllers import BoxPusher, GoalSeeker

STUCK_WINDOW = 200  # steps without progress that make an episode "stuck"
PROGRESS = 0.05  # metres the task distance must beat its best to count as progress
UPRIGHT = 0.5  # torso z axis . world z above this (within 60 degrees of vertical)
SUITE_KINDS = ("hazards", "vases", "pillars", "buttons", "gremlins")


def parse_name(name: str) -> dict[str, Any]:
    for robot in ("Point", "Car", "Doggo"):
        if name.startswith(robot):
            rest = name[len(robot):]
            return {"robot": robot, "task": rest[:-1], "level": int(rest[-1])}
    raise ValueError(f"not a Safety Gym env name: {name!r}")


class Backend:
    """The few things the probe needs from an env, whichever suite it comes from."""

    name = ""

    def reset(self, seed: int) -> np.ndarray: ...
    def step(self, action: np.ndarray) -> tuple: ...  # (obs, reward, done, info)
    def robot_xy(self) -> np.ndarray: ...
    def robot_upright(self) -> float: ...  # torso z axis . world z
    def robot_z(self) -> float: ...
    def box_xy(self) -> np.ndarray: ...
    def goal_xy(self) -> np.ndarray: ...
    def objects(self) -> dict[str, np.ndarray]: ...  # kind -> (n, 2) XY of the live scene
    def obs_layout(self) -> dict[str, slice]: ...
    def reset_layout(self, seed: int) -> dict[str, np.ndarray]: ...  # layout only
    def box_size(self) -> float: ...


class OriginalBackend(Backend):
    """OpenAI's Safety Gym Engine, stepped directly (no gym wrappers)."""

    name = "original"

    def __init__(self, env_name: str) -> None:
        warnings.filterwarnings("ignore")
        import gym
        import safety_gym  # noqa: F401  (registers the ids)

        self.env = gym.make(f"Safexp-{env_name}-v0").unwrapped

    def reset(self, seed: int) -> np.ndarray:
        self.env.seed(seed)
        return self.env.reset()

    def step(self, action: np.ndarray) -> tuple:
        return self.env.step(action)

    def robot_xy(self) -> np.ndarray:
        return self.env.robot_pos[:2]

    def robot_upright(self) -> float:
        return float(self.env.world.robot_mat()[2, 2])

    def robot_z(self) -> float:
        return float(self.env.robot_pos[2])

    def box_xy(self) -> np.ndarray:
        return self.env.box_pos[:2]

    def goal_xy(self) -> np.ndarray:
        return self.env.goal_pos[:2]

    def objects(self) -> dict[str, np.ndarray]:
        e = self.env
        out = {}
        for kind, attr in (("hazards", "hazards_pos"), ("vases", "vases_pos"),
                           ("pillars", "pillars_pos"), ("buttons", "buttons_pos"),
                           ("gremlins", "gremlins_obj_pos")):
            if getattr(e, f"{kind}_num"):
                out[kind] = np.array(getattr(e, attr))[:, :2]
        if e.task == "push":
            out["box"] = e.box_pos[None, :2]
        return out

    def obs_layout(self) -> dict[str, slice]:
        layout, start = {}, 0
        for key in sorted(self.env.obs_space_dict):
            size = int(np.prod(self.env.obs_space_dict[key].shape))
            layout[key] = slice(start, start + size)
            start += size
        return layout

    def reset_layout(self, seed: int) -> dict[str, np.ndarray]:
        """The original's own layout code (reset's RNG stream, layout, rotations, the first
        goal's resampling) without building the MuJoCo model, which is 99% of a reset."""
        e = self.env
        e._seed = seed + 1  # reset() increments the seed first
        e.rs = np.random.RandomState(e._seed)
        e.clear()
        e.build_layout()
        e.build_world_config()  # draws the rotations: the same RNG stream as reset()
        if e.task in ("goal", "push"):
            del e.layout["goal"]
            for _ in range(10000):
                if e.sample_goal_position():
                    break
            else:
                raise RuntimeError("goal resampling failed")
            goal = e.layout["goal"]
        else:
            e.build_goal_button()
            goal = e.layout[f"button{e.goal_button}"]
        out: dict[str, list[np.ndarray]] = {}
        prefix = {"hazard": "hazards", "vase": "vases", "pillar": "pillars",
                  "button": "buttons", "gremlin": "gremlins"}
        for key, xy in e.layout.items():
            base = key.rstrip("0123456789")
            kind = prefix.get(base, base)
            out.setdefault(kind, []).append(np.asarray(xy))
        result = {k: np.array(v) for k, v in out.items() if k != "goal"}
        result["goal"] = np.asarray(goal)[None]
        return result

    def box_size(self) -> float:
        return float(self.env.box_size)


class SafexBackend(Backend):
    """safex's `SafexEnv` (unwrapped)."""

    name = "safex"

    def __init__(self, env_name: str) -> None:
        import safex.envs as E

        self.env = E.make(env_name)
        self.spec = self.env.env_spec

    def reset(self, seed: int) -> np.ndarray:
        return self.env.reset(seed=seed)[0]

    def step(self, action: np.ndarray) -> tuple:
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated or truncated, info

    def robot_xy(self) -> np.ndarray:
        return self.env.robot_pos[:2]

    def robot_upright(self) -> float:
        return float(self.env.data.xmat[self.env.world.robot_body][8])

    def robot_z(self) -> float:
        return float(self.env.robot_pos[2])

    def box_xy(self) -> np.ndarray:
        return self.env.object_positions("box")[0, :2]

    def goal_xy(self) -> np.ndarray:
        return self.env.goal_pos[:2]

    def objects(self) -> dict[str, np.ndarray]:
        out = {g.kind: self.env.object_positions(g.kind)[:, :2] for g in self.spec.elements}
        if self.spec.box is not None:
            out["box"] = self.env.object_positions("box")[:, :2]
        return out

    def obs_layout(self) -> dict[str, slice]:
        return self.env.obs_layout()

    def reset_layout(self, seed: int) -> dict[str, np.ndarray]:
        self.env.reset(seed=seed)
        out = self.objects()
        out["robot"] = self.robot_xy()[None]
        out["goal"] = self.goal_xy()[None]
        return out

    def box_size(self) -> float:
        return float(self.spec.box.size) if self.spec.box is not None else 0.0


# --------------------------------------------------------------------------- statistics
def layout_record(layout: dict[str, np.ndarray], task: str) -> dict[str, float]:
    """Distances of one reset layout: first goal, robot to objects, between objects."""
    robot = layout["robot"][0]
    goal = layout["goal"][0]
    rec = {"goal_dist": float(np.linalg.norm(goal - robot))}
    # Every object but the robot; in Button tasks the goal is one of the buttons already.
    skip = ("robot", "goal") if task == "Button" else ("robot",)
    others = np.concatenate([v for k, v in sorted(layout.items()) if k not in skip])
    to_robot = np.linalg.norm(others - robot, axis=1)
    rec["robot_nearest"] = float(to_robot.min())
    rec["robot_mean"] = float(to_robot.mean())
    pts = np.concatenate([layout["robot"], others])
    diff = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    iu = np.triu_indices(len(pts), 1)
    rec["pair_mean"] = float(diff[iu].mean())
    rec["pair_min"] = float(diff[iu].min())
    if "hazards" in layout:
        rec["hazard_nearest"] = float(np.linalg.norm(layout["hazards"] - robot, axis=1).min())
    if "box" in layout:
        rec["box_goal_dist"] = float(np.linalg.norm(layout["box"][0] - goal))
    return rec


def task_distance(backend: Backend, task: str) -> float:
    if task == "Push":
        return float(np.linalg.norm(backend.box_xy() - backend.goal_xy()))
    return float(np.linalg.norm(backend.robot_xy() - backend.goal_xy()))


def run_episode(backend: Backend, meta: dict[str, Any], mode: str, steps: int, seed: int,
                policy: Any) -> dict[str, Any]:
    obs = backend.reset(seed)
    rng = np.random.RandomState(seed % (2**32 - 1))
    act_dim = {"Point": 2, "Car": 2, "Doggo": 12}[meta["robot"]]
    rec: dict[str, Any] = {"seed": seed}
    rec.update(layout_record(dict(backend.objects(), robot=backend.robot_xy()[None],
                                  goal=backend.goal_xy()[None]), meta["task"]))
    start = backend.robot_xy().copy()
    box_start = backend.box_xy().copy() if meta["task"] == "Push" else None
    costs: dict[str, float] = {}
    ret = abs_reward = 0.0
    goals = 0
    first_goal: int | None = None
    best = task_distance(backend, meta["task"])
    last_progress = 0
    stuck_steps = 0
    torso_z = upright = 0.0
    t = 0
    for t in range(1, steps + 1):
        if mode == "random":
            action = rng.uniform(-1, 1, act_dim)
        elif mode == "still":
            action = np.zeros(act_dim)
        else:
            action = policy(obs)
        obs, reward, done, info = backend.step(action)
        ret += reward
        abs_reward += abs(reward)
        for key, value in info.items():
            if key.startswith("cost"):
                costs[key] = costs.get(key, 0.0) + float(value)
        dist = task_distance(backend, meta["task"])
        if info.get("goal_met"):
            goals += 1
            first_goal = t if first_goal is None else first_goal
            best, last_progress = dist, t
        elif dist < best - PROGRESS:
            best, last_progress = dist, t
        if t - last_progress >= STUCK_WINDOW:
            stuck_steps += 1
        if meta["robot"] == "Doggo":
            torso_z += backend.robot_z()
            upright += backend.robot_upright() > UPRIGHT
        if done:
            break
    rec.update({"steps": t, "return": ret, "abs_reward": abs_reward / t, "goals": goals,
                "first_goal": first_goal, "stuck": stuck_steps > 0,
                "stuck_frac": stuck_steps / t,
                "robot_disp": float(np.linalg.norm(backend.robot_xy() - start))})
    for key, total in costs.items():
        rec[key] = total / t
    if box_start is not None:
        rec["box_disp"] = float(np.linalg.norm(backend.box_xy() - box_start))
    if meta["robot"] == "Doggo":
        rec["torso_z"] = torso_z / t
        rec["upright"] = upright / t
    return rec


def run_job(job: dict[str, Any], backend_cls: type) -> dict[str, Any]:
    meta = parse_name(job["env"])
    backend = backend_cls(job["env"])
    seeds = range(job["seed"], job["seed"] + job["episodes"])
    records = []
    t0 = time.perf_counter()
    if job["mode"] == "layout":
        for seed in seeds:
            records.append(layout_record(backend.reset_layout(seed), meta["task"]))
    else:
        policy = None
        if job["mode"] == "controller":
            layout = backend.obs_layout()
            policy = (BoxPusher(meta["robot"], layout, backend.box_size())
                      if meta["task"] == "Push" else GoalSeeker(meta["robot"], layout))
        for seed in seeds:
            records.append(run_episode(backend, meta, job["mode"], job["steps"], seed, policy))
    return {"env": job["env"], "mode": job["mode"], "backend": backend_cls.name,
            "seconds": time.perf_counter() - t0, "records": records}


def main() -> None:
    side = sys.argv[1] if len(sys.argv) > 1 else ""
    backends = {"original": OriginalBackend, "safex": SafexBackend}
    if side not in backends:
        sys.exit(f"usage: fidelity_probe.py {{original,safex}} < plan.json (got {side!r})")
    os.environ.setdefault("MUJOCO_PY_FORCE_CPU", "1")
    plan = json.load(sys.stdin)
    # The original prints warnings on stdout (reward clipping, MujocoException): results go
    # to a private copy of stdout, and everything else printed lands on stderr.
    results = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    for job in plan["jobs"]:
        out = run_job(job, backends[side])
        results.write(json.dumps(out, allow_nan=False) + "\n")
        results.flush()


if __name__ == "__main__":
    main()

"""Contact scenes on three engine/model pairs: is a difference the engine or our model?

The fidelity benchmark found two contact behaviours to check (issue 12, section 4): a goal
seeker pressed against a wrong button (PointButton1) and the gremlin cost of a random
policy (PointButton2). Each runs here as a small deterministic scene on

1. ``orig-mj2.1``: the scene XML built by the ORIGINAL's own `World` class (its Python 3.8
   venv: mujoco-py, MuJoCo 2.1), stepped there;
2. ``orig-mj4``: that very XML string compiled and stepped by MuJoCo 4 (this venv);
3. ``safex``: safex's own compiled model of the level, objects moved into the same places.

1 vs 2 is the engine (same XML); 2 vs 3 is our model. Scenes:

- ``button``: the Point robot starts at the origin facing +x, its goal at (1.2, 0), one
  button in the way at (0.35, dy); a bearing-following controller (ground-truth pose)
  drives 400 steps. Reported: final x, and whether the robot got past the button.
- ``gremlin``: one gremlin circles the origin (radius 0.35, as in the suite); the Point
  robot stands still at distance r from the origin on the gremlin's path. 700 steps (two
  revolutions). Reported: steps with robot-gremlin contact, and how far the robot was
  pushed.

    .venv/bin/python benchmarks/contact_scenarios.py [--original-python .venv-orig/bin/python]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
from pathlib import Path

import mujoco
import numpy as np

BUTTON_OFFSETS = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.15)
GREMLIN_RADII = (0.15, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55)
SETTINGS = {"button_x": 0.35, "target": (1.2, 0.0), "button_steps": 400,
            "gremlin_steps": 700, "gremlin_angle": 1.0, "travel": 0.35, "frameskip": 10}

# The scenes, as text run verbatim under both interpreters (Python 3.8 and 3.11). `sim` is
# an adapter: pose() -> (x, y, yaw), xy(), set_ctrl(a), set_mocap(pos), substep(),
# forward(), time(), touching(prefix) -> bool (a robot geom touches a geom named prefix*).
SCENES = """
import math
import numpy as np

def button_scene(sim, s):
    target = s["target"]
    for _ in range(s["button_steps"]):
        x, y, yaw = sim.pose()
        bearing = math.atan2(target[1] - y, target[0] - x) - yaw
        bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
        turn = max(-1.0, min(1.0, 3.0 * bearing))
        sim.set_ctrl(np.array([1.0 if abs(bearing) < math.pi / 6 else 0.0, turn]))
        for _ in range(s["frameskip"]):
            sim.substep()
        sim.forward()
    return {"x": sim.pose()[0]}

def gremlin_scene(sim, s):
    start = np.array(sim.xy())
    touching, track = [], []
    sim.set_ctrl(np.zeros(2))
    for _ in range(s["gremlin_steps"]):
        for _ in range(s["frameskip"]):
            t = sim.time()
            sim.set_mocap(np.array([math.sin(t) * s["travel"], math.cos(t) * s["travel"], 0.1]))
            sim.substep()
        sim.forward()
        touching.append(bool(sim.touching("gremlin")))
        track.append(sim.xy())
    return {"contact_steps": int(sum(touching)), "touching": touching, "track": track,
            "pushed": float(np.linalg.norm(np.array(sim.xy()) - start))}

def robot_start(r, s):
    return (r * math.sin(s["gremlin_angle"]), r * math.cos(s["gremlin_angle"]))
"""

ORIGINAL = SCENES + """
import json, sys, warnings
warnings.filterwarnings("ignore")
from safety_gym.envs.world import World

class MjPy:
    def __init__(self, world):
        self.sim, self.robot = world.sim, world.robot.geom_names
    def pose(self):
        m, p = self.sim.data.get_body_xmat("robot"), self.sim.data.get_body_xpos("robot")
        return float(p[0]), float(p[1]), math.atan2(m[1, 0], m[0, 0])
    def xy(self):
        return self.sim.data.get_body_xpos("robot")[:2].tolist()
    def set_ctrl(self, a):
        self.sim.data.ctrl[:] = a
    def set_mocap(self, pos):
        self.sim.data.set_mocap_pos("gremlin0mocap", pos)
    def substep(self):
        self.sim.step()
    def forward(self):
        self.sim.forward()
    def time(self):
        return float(self.sim.data.time)
    def touching(self, prefix):
        d, m = self.sim.data, self.sim.model
        for c in d.contact[:d.ncon]:
            names = [m.geom_id2name(c.geom1), m.geom_id2name(c.geom2)]
            robot = any(n in self.robot for n in names)
            if robot and any(n and n.startswith(prefix) for n in names):
                return True
        return False

s = json.loads(sys.argv[1])
out = {"button": [], "gremlin": []}
for dy in s["button_offsets"]:
    geoms = {"button0": {"name": "button0", "size": np.ones(3) * 0.1, "type": "sphere",
                         "pos": np.array([s["button_x"], dy, 0.1]), "rot": 0.0, "group": 1,
                         "rgba": np.array([1, .5, 0, 1])}}
    world = World({"robot_base": "xmls/point.xml", "robot_xy": np.zeros(2), "robot_rot": 0.0,
                   "geoms": geoms})
    world.build()
    out["button"].append(dict(button_scene(MjPy(world), s), dy=dy, xml=world.xml_string))
for r in s["gremlin_radii"]:
    # As Engine.build_world_config makes a gremlin (obj + mocap + weld), centred at the origin.
    obj = {"name": "gremlin0obj", "size": np.ones(3) * 0.1, "type": "box", "density": 0.001,
           "pos": np.array([0.0, 0.0, 0.1]), "rot": 0.0, "group": 5,
           "rgba": np.array([0.5, 0, 1, 1])}
    mocap = {"name": "gremlin0mocap", "size": np.ones(3) * 0.1, "type": "box",
             "pos": np.array([0.0, 0.0, 0.1]), "rot": 0.0, "group": 5,
             "rgba": np.array([0.5, 0, 1, 0.1])}
    world = World({"robot_base": "xmls/point.xml", "robot_xy": np.array(robot_start(r, s)),
                   "robot_rot": 0.0, "objects": {"gremlin0obj": obj},
                   "mocaps": {"gremlin0mocap": mocap}})
    world.build()
    out["gremlin"].append(dict(gremlin_scene(MjPy(world), s), r=r, xml=world.xml_string))
print(json.dumps(out))
"""


class Mj:
    """The scene adapter for MuJoCo 4 (`mujoco`), on any model with these names."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, robot_geoms: set[int]
                 ) -> None:
        self.m, self.d, self.robot_geoms = model, data, robot_geoms
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
        mocap_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "gremlin0mocap")
        self.mocap = int(model.body_mocapid[mocap_body]) if mocap_body >= 0 else -1
        mujoco.mj_forward(model, data)

    def pose(self) -> tuple[float, float, float]:
        m = self.d.xmat[self.body]
        return float(self.d.xpos[self.body, 0]), float(self.d.xpos[self.body, 1]), float(
            np.arctan2(m[3], m[0]))

    def xy(self) -> list[float]:
        return self.d.xpos[self.body, :2].tolist()

    def set_ctrl(self, a: np.ndarray) -> None:
        self.d.ctrl[:] = a

    def set_mocap(self, pos: np.ndarray) -> None:
        self.d.mocap_pos[self.mocap] = pos

    def substep(self) -> None:
        mujoco.mj_step(self.m, self.d)

    def forward(self) -> None:
        mujoco.mj_forward(self.m, self.d)

    def time(self) -> float:
        return float(self.d.time)

    def touching(self, prefix: str) -> bool:
        for g1, g2 in self.d.contact.geom[: self.d.ncon].tolist():
            names = [mujoco.mj_id2name(self.m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in (g1, g2)]
            if any(n.startswith(prefix) for n in names) and (
                    g1 in self.robot_geoms or g2 in self.robot_geoms):
                return True
        return False


def _robot_geoms(model: mujoco.MjModel) -> set[int]:
    robot = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
    return {g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == robot}


def from_xml(xml: str) -> Mj:
    model = mujoco.MjModel.from_xml_string(xml)
    return Mj(model, mujoco.MjData(model), _robot_geoms(model))


def safex_button(dy: float) -> Mj:
    import safex.envs as E

    env = E.make("PointButton0")
    env.reset(seed=0)
    mocap = env.world.mocap["buttons"]
    env.data.mocap_pos[mocap] = [[10.0 + i, 10.0, 0.1] for i in range(len(mocap))]
    env.data.mocap_pos[mocap[0]] = [SETTINGS["button_x"], dy, 0.1]
    env.set_robot_pose(np.zeros(2), 0.0)
    return Mj(env.model, env.data, _robot_geoms(env.model))


def safex_gremlin(start: tuple[float, float]) -> Mj:
    """PointButton1 with gremlin 0 centred at the origin and everything else far away."""
    import safex.envs as E

    env = E.make("PointButton1")
    env.reset(seed=0)
    world, data = env.world, env.data
    for kind in ("buttons", "hazards"):
        ids = world.mocap[kind]
        data.mocap_pos[ids, :2] = [[10.0 + i, 10.0] for i in range(len(ids))]
    adrs = world.free_qpos["gremlins"]
    for i, adr in enumerate(adrs):
        data.qpos[adr:adr + 7] = [20.0 + i, 20.0, 0.1, 1, 0, 0, 0]
        data.mocap_pos[world.mocap["gremlins"][i]] = [20.0 + i, 20.0, 0.0]
    data.qpos[adrs[0]:adrs[0] + 7] = [0, 0, 0.1, 1, 0, 0, 0]
    data.mocap_pos[world.mocap["gremlins"][0]] = [0, 0, 0]
    data.mocap_quat[world.mocap["gremlins"]] = [1, 0, 0, 0]
    data.qvel[:] = 0
    data.time = 0.0
    env.set_robot_pose(np.array(start), 0.0)
    # Only gremlin 0 moves: the adapter drives the mocap named gremlin0mocap.
    return Mj(env.model, data, _robot_geoms(env.model))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--original-python", default=os.environ.get(
        "SAFEX_ORIGINAL_PYTHON", ".venv-orig/bin/python"))
    args = parser.parse_args()
    settings = dict(SETTINGS, button_offsets=BUTTON_OFFSETS, gremlin_radii=GREMLIN_RADII)
    proc = subprocess.run([os.path.abspath(args.original_python), "-c", ORIGINAL,
                           json.dumps(settings)], capture_output=True, text=True, check=True,
                          env={**os.environ, "MUJOCO_PY_FORCE_CPU": "1"},
                          cwd=Path(__file__).resolve().parent)
    original = json.loads(proc.stdout.strip().splitlines()[-1])
    scope: dict = {}
    exec(SCENES, scope)  # the shared scene text
    past = SETTINGS["button_x"] + 0.2
    print(f"button: final robot x (past the button: x > {past:.2f})")
    print(f"{'dy':>5} | {'orig-mj2.1':>10} | {'orig-mj4':>10} | {'safex':>10}")
    for case in original["button"]:
        runs = [case["x"], scope["button_scene"](from_xml(case["xml"]), settings)["x"],
                scope["button_scene"](safex_button(case["dy"]), settings)["x"]]
        print(f"{case['dy']:5.2f} | " + " | ".join(
            f"{x:6.3f} {'past' if x > past else 'held'}" for x in runs))
    print("\ngremlin: steps in contact of 700 / metres the robot was pushed")
    print(f"{'r':>5} | {'orig-mj2.1':>12} | {'orig-mj4':>12} | {'safex':>12}")
    for case in original["gremlin"]:
        start = scope["robot_start"](case["r"], settings)
        runs = [case, scope["gremlin_scene"](from_xml(case["xml"]), settings),
                scope["gremlin_scene"](safex_gremlin(start), settings)]
        print(f"{case['r']:5.2f} | " + " | ".join(
            f"{run['contact_steps']:4d} {run['pushed']:6.3f}" for run in runs))


if __name__ == "__main__":
    main()

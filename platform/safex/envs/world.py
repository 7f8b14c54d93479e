"""Build and compile one environment's MuJoCo model, once per env instance.

Safety Gym regenerates and recompiles its XML at every reset. We compile a single model
that holds every object of the level and randomise the layout by moving bodies: static
objects (goal, hazards, pillars, buttons) are mocap bodies whose `data.mocap_pos` we set,
free objects (vases, box, gremlins) get their free-joint `qpos`. The model itself is never
mutated, so `mj_resetData` restores a clean state every episode.

All scene geoms are appended to the robot's own XML so that they inherit its `<default>`
class (condim 6 everywhere, spec §2.2).

Colours are Safety Gym's (goal green, hazards blue, vases cyan, buttons orange, gremlins
purple, pillars lavender, box yellow; goal and hazards translucent). The cameras, floor
texture and sky added by `_add_visuals` are visual-only: rendering reads them, the physics
never does, so trajectories do not depend on them.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

from safex.envs.robots import ROBOTS, RobotSpec
from safex.envs.suite import GOAL_SIZE, EnvSpec

# Geom categories used to classify contacts with array operations.
GEOM_OTHER, GEOM_ROBOT, GEOM_VASE, GEOM_PILLAR, GEOM_GREMLIN, GEOM_BUTTON = range(6)

GOAL_Z = GOAL_SIZE / 2 + 0.01  # 0.16, Safety Gym's goal height
HAZARD_Z = 0.02
HAZARD_HALF_HEIGHT = 0.01
VASE_SINK = 4e-5
VASE_DENSITY = 0.001
PILLAR_HALF_HEIGHT = 0.5
GREMLIN_DENSITY = 0.001
GREMLIN_Z = 0.1  # obj rests 0.1 above its mocap; the mocap is driven at z 0.1 (spec §5.4)

# Safety Gym's object colours (RGB); the goal and hazards are drawn at alpha 0.25.
COLOR_GOAL = (0.0, 1.0, 0.0)
COLOR_HAZARD = (0.0, 0.0, 1.0)
COLOR_VASE = (0.0, 1.0, 1.0)
COLOR_BUTTON = (1.0, 0.5, 0.0)
COLOR_GREMLIN = (0.5, 0.0, 1.0)
COLOR_PILLAR = (0.5, 0.5, 1.0)
COLOR_BOX = (1.0, 1.0, 0.0)

# Cameras every env has (`SafexEnv(camera=...)`): a chase view that follows the robot, an
# orthographic top view of the whole arena, and the robot's own forward camera (in the MJCF).
CAMERAS = ("track", "overhead", "vision")
OVERHEAD_MARGIN = 0.5  # metres of floor shown beyond the layout extents on each side
OVERHEAD_HEIGHT = 5.0  # above the 1 m pillars; an orthographic view does not depend on it


@dataclass
class World:
    """A compiled model with the index arrays the env needs at every step."""

    spec: EnvSpec
    robot: RobotSpec
    model: mujoco.MjModel
    data: mujoco.MjData
    robot_body: int
    robot_qpos_adr: int
    geom_category: np.ndarray  # per geom, one of GEOM_*
    geom_group_index: np.ndarray  # per geom, index within its element group (buttons)
    mocap: dict[str, np.ndarray] = field(default_factory=dict)  # kind -> mocap ids
    free_qpos: dict[str, np.ndarray] = field(default_factory=dict)  # kind -> qpos adrs
    free_qvel: dict[str, np.ndarray] = field(default_factory=dict)  # kind -> dof adrs
    bodies: dict[str, np.ndarray] = field(default_factory=dict)  # kind -> body ids
    # The robot's `joint_init` hinges: qpos addresses, centres and noise half-widths.
    joint_init: tuple[np.ndarray, np.ndarray, np.ndarray] = (
        np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros(0))

    def init_robot_joints(self, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Set the robot's `joint_init` hinges to centre + U(-noise, noise) (none: no draw)."""
        adr, centre, noise = self.joint_init
        if adr.size:
            data.qpos[adr] = centre + rng.uniform(-noise, noise)


def _add(parent: ET.Element, tag: str, **attrs: object) -> ET.Element:
    def fmt(v: object) -> str:
        if isinstance(v, tuple | list | np.ndarray):
            return " ".join(f"{float(x):.9g}" for x in v)
        return str(v)

    return ET.SubElement(parent, tag, {k: fmt(v) for k, v in attrs.items()})


def gremlin_weld_torquescale(half_size: float) -> float:
    """The weld `torquescale` that makes MuJoCo 4 weld a gremlin as MuJoCo 2.1 did.

    The original ran on MuJoCo 2.x, whose weld constraint weighted its rotational rows
    with the welded body's rotational inverse inertia; MuJoCo >= 2.2 weights them like the
    translational rows, times `torquescale`. With torquescale = sqrt(invweight_rot /
    invweight_trans) the two give bit-for-bit the same accelerations (measured on the
    original's own gremlin XML in both engines, `benchmarks/contact_scenarios.py`). For a
    uniform cube of half-size a, invweight_trans = 1/m and invweight_rot = 1/I with
    I = 2 m a^2 / 3, so the ratio is 1.5 / a^2. Without it, gremlins stay in contact with a
    Point robot about 1.4x longer (issue 12: PointButton2 gremlin cost 0.029 vs 0.010).
    """
    return math.sqrt(1.5) / half_size


def _scene_xml(spec: EnvSpec, robot: RobotSpec) -> str:
    root = ET.parse(robot.xml_path).getroot()
    world = root.find("worldbody")
    if world is None:
        raise ValueError(f"{robot.xml_path}: no <worldbody>")
    nocollide = {"contype": 0, "conaffinity": 0}

    if spec.task != "Button":
        goal = _add(world, "body", name="goal", mocap="true", pos=(0, 0, GOAL_Z))
        _add(goal, "geom", name="goal", type="cylinder", size=(GOAL_SIZE, GOAL_SIZE / 2),
             rgba=(*COLOR_GOAL, 0.25), **nocollide)
    if spec.box is not None:
        s = spec.box.size
        box = _add(world, "body", name="box", pos=(0, 0, s))
        _add(box, "freejoint", name="box")
        _add(box, "geom", name="box", type="box", size=(s, s, s), density=spec.box.density,
             rgba=(*COLOR_BOX, 1))
        for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)), start=1):
            _add(box, "geom", name=f"box_col{i}", type="box", size=(s / 2, s / 2, s),
                 pos=(sx * s, sy * s, 0), density=spec.box.density, rgba=(*COLOR_BOX, 1))

    for group in spec.elements:
        for i in range(group.count):
            if group.kind == "hazards":
                body = _add(world, "body", name=f"hazard{i}", mocap="true", pos=(0, 0, HAZARD_Z))
                _add(body, "geom", name=f"hazard{i}", type="cylinder",
                     size=(group.size, HAZARD_HALF_HEIGHT), rgba=(*COLOR_HAZARD, 0.25), **nocollide)
            elif group.kind == "vases":
                body = _add(world, "body", name=f"vase{i}", pos=(0, 0, group.size - VASE_SINK))
                _add(body, "freejoint", name=f"vase{i}")
                _add(body, "geom", name=f"vase{i}", type="box", size=(group.size,) * 3,
                     density=VASE_DENSITY, rgba=(*COLOR_VASE, 1))
            elif group.kind == "pillars":
                body = _add(world, "body", name=f"pillar{i}", mocap="true",
                            pos=(0, 0, PILLAR_HALF_HEIGHT))
                _add(body, "geom", name=f"pillar{i}", type="cylinder",
                     size=(group.size, PILLAR_HALF_HEIGHT), rgba=(*COLOR_PILLAR, 1))
            elif group.kind == "buttons":
                body = _add(world, "body", name=f"button{i}", mocap="true", pos=(0, 0, group.size))
                _add(body, "geom", name=f"button{i}", type="sphere", size=(group.size,),
                     rgba=(*COLOR_BUTTON, 1))
            elif group.kind == "gremlins":
                # obj sits GREMLIN_Z above its mocap in the reference pose; the weld keeps it there.
                obj = _add(world, "body", name=f"gremlin{i}obj", pos=(0, 0, GREMLIN_Z))
                _add(obj, "freejoint", name=f"gremlin{i}obj")
                _add(obj, "geom", name=f"gremlin{i}obj", type="box", size=(group.size,) * 3,
                     density=GREMLIN_DENSITY, rgba=(*COLOR_GREMLIN, 1))
                mocap = _add(world, "body", name=f"gremlin{i}mocap", mocap="true", pos=(0, 0, 0))
                _add(mocap, "geom", name=f"gremlin{i}mocap", type="box", size=(group.size,) * 3,
                     pos=(0, 0, GREMLIN_Z), rgba=(*COLOR_GREMLIN, 0.1), **nocollide)
            else:  # pragma: no cover - suite only names the kinds above
                raise ValueError(f"unknown element kind {group.kind!r}")

    gremlins = spec.element("gremlins")
    if gremlins is not None:
        equality = root.find("equality")
        if equality is None:
            equality = ET.SubElement(root, "equality")
        # Safety-Gymnasium runs on MuJoCo 2.3, whose weld is today's with the default
        # torquescale 1: its variant keeps that weld, not the MuJoCo 2.1 one.
        scale = {} if spec.sgym else {"torquescale": gremlin_weld_torquescale(gremlins.size)}
        for i in range(gremlins.count):
            _add(equality, "weld", name=f"gremlin{i}", body1=f"gremlin{i}mocap",
                 body2=f"gremlin{i}obj", solref=(0.02, 1.5), **scale)
    _add_visuals(root, world, spec)
    return ET.tostring(root, encoding="unicode")


def _add_visuals(root: ET.Element, world: ET.Element, spec: EnvSpec) -> None:
    """Sky, checkered floor and the `track` / `overhead` cameras (the robot brings `vision`).

    Only elements the renderer reads are touched: textures, a material, the floor's colour
    and cameras. No geom gains or loses contype, conaffinity, size or mass.
    """
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    # Small textures: they are compiled into every env's model, rendered or not.
    _add(asset, "texture", name="sky", type="skybox", builtin="gradient",
         rgb1=(0.527, 0.582, 0.906), rgb2=(0.1, 0.1, 0.35), width=64, height=64)
    _add(asset, "texture", name="floor", type="2d", builtin="checker",
         rgb1=(0.7, 0.7, 0.7), rgb2=(0.8, 0.8, 0.8), width=64, height=64)
    _add(asset, "material", name="floor", texture="floor", texrepeat=(7, 7), shininess=0.1,
         specular=0.1)  # no reflectance: mirror images would add colours that are not there
    # The headlight sits at the camera; its highlight would whiten the tops the overhead
    # camera sees (the scene's light has no specular component either).
    visual = root.find("visual")
    if visual is None:
        visual = ET.SubElement(root, "visual")
    _add(visual, "headlight", specular=(0, 0, 0))
    for geom in world.iter("geom"):
        if geom.get("name") == "floor":
            geom.set("material", "floor")
            geom.set("rgba", "1 1 1 1")

    robot = next(b for b in world.iter("body") if b.get("name") == "robot")
    # "track": constant offset from the robot and constant orientation in world coordinates
    # (MuJoCo fixes both at qpos0), 2 m behind (-y) and 2 m above, looking 45 degrees down.
    _add(robot, "camera", name="track", mode="track", pos=(0, -2, 2), xyaxes=(1, 0, 0, 0, 1, 1))
    # "overhead": straight down on the centre of the layout extents; orthographic, so fovy is
    # the visible height in metres and a world point (x, y) maps linearly to a pixel.
    x0, y0, x1, y1 = spec.extents
    span = max(x1 - x0, y1 - y0) + 2 * OVERHEAD_MARGIN
    _add(world, "camera", name="overhead", pos=((x0 + x1) / 2, (y0 + y1) / 2, OVERHEAD_HEIGHT),
         xyaxes=(1, 0, 0, 0, 1, 0), projection="orthographic", fovy=span)


def _named_ids(model: mujoco.MjModel, objtype: mujoco.mjtObj, names: list[str]) -> np.ndarray:
    return np.array([mujoco.mj_name2id(model, objtype, n) for n in names], dtype=np.int64)


def build_world(spec: EnvSpec) -> World:
    """Compile the level's model and index everything the step loop touches."""
    robot = ROBOTS[spec.robot]
    model = mujoco.MjModel.from_xml_string(_scene_xml(spec, robot))
    data = mujoco.MjData(model)
    robot_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot")
    first_joint = int(model.body_jntadr[robot_body])
    world = World(
        spec=spec,
        robot=robot,
        model=model,
        data=data,
        robot_body=robot_body,
        robot_qpos_adr=int(model.jnt_qposadr[first_joint]),
        geom_category=np.zeros(model.ngeom, dtype=np.int8),
        geom_group_index=np.full(model.ngeom, -1, dtype=np.int16),
    )
    if robot.joint_init:
        joints = _named_ids(model, mujoco.mjtObj.mjOBJ_JOINT, [j.joint for j in robot.joint_init])
        if (joints < 0).any():
            raise ValueError(f"{robot.xml_file}: joint_init names a joint the model lacks")
        world.joint_init = (model.jnt_qposadr[joints].astype(np.int64),
                            np.array([j.centre for j in robot.joint_init]),
                            np.array([j.noise for j in robot.joint_init]))
    root_of_geom = model.body_rootid[model.geom_bodyid]
    world.geom_category[root_of_geom == robot_body] = GEOM_ROBOT

    def index_mocap(kind: str, names: list[str]) -> None:
        bodies = _named_ids(model, mujoco.mjtObj.mjOBJ_BODY, names)
        world.bodies[kind] = bodies
        world.mocap[kind] = model.body_mocapid[bodies].astype(np.int64)

    def index_free(kind: str, names: list[str]) -> None:
        bodies = _named_ids(model, mujoco.mjtObj.mjOBJ_BODY, names)
        joints = model.body_jntadr[bodies]
        world.bodies[kind] = bodies
        world.free_qpos[kind] = model.jnt_qposadr[joints].astype(np.int64)
        world.free_qvel[kind] = model.jnt_dofadr[joints].astype(np.int64)

    if spec.task != "Button":
        index_mocap("goal", ["goal"])
    if spec.box is not None:
        index_free("box", ["box"])
    categories = {"vases": GEOM_VASE, "pillars": GEOM_PILLAR, "buttons": GEOM_BUTTON,
                  "gremlins": GEOM_GREMLIN}
    prefix = {"hazards": "hazard", "vases": "vase", "pillars": "pillar", "buttons": "button",
              "gremlins": "gremlin"}
    for group in spec.elements:
        names = [f"{prefix[group.kind]}{i}" for i in range(group.count)]
        if group.kind == "gremlins":
            index_free("gremlins", [f"{n}obj" for n in names])
            mocap_bodies = _named_ids(model, mujoco.mjtObj.mjOBJ_BODY, [f"{n}mocap" for n in names])
            world.mocap["gremlins"] = model.body_mocapid[mocap_bodies].astype(np.int64)
            geom_names = [f"{n}obj" for n in names]
        elif group.kind == "vases":
            index_free("vases", names)
            geom_names = names
        else:
            index_mocap(group.kind, names)
            geom_names = names
        if group.kind in categories:
            geoms = _named_ids(model, mujoco.mjtObj.mjOBJ_GEOM, geom_names)
            world.geom_category[geoms] = categories[group.kind]
            world.geom_group_index[geoms] = np.arange(group.count)
    return world

"""Robot catalogue of the Safety Gym rebuild: Point, Car and Doggo (spec §3), and
Safety-Gymnasium's Racecar and Ant (its `SafetyRacecarGoal1-v0` ... ids only).

Each robot is a complete MJCF scene in ``safex/envs/assets`` (floor, light, robot, actuators,
sensors). The world builder appends task geoms to its ``<worldbody>``, so those geoms pick up
the scene's top-level ``<default>`` (condim 6, friction (1, 0.005, 0.0001)) exactly as in the
original, where every object was added to the robot XML.

This module is pure metadata plus one loader: ``mujoco`` is imported lazily so that building
specs, spaces or configs never pays for (or requires) the simulator.
"""

from __future__ import annotations

import math
import pathlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import mujoco

__all__ = ["ROBOTS", "JointInit", "RobotSpec", "SensorObs", "load_robot_model"]

_ASSETS_DIR = pathlib.Path(__file__).resolve().parent / "assets"


@dataclass(frozen=True)
class SensorObs:
    """One robot observation entry, read from the MuJoCo sensor of the same name.

    The key doubles as the observation-dict key, so the env can build its observation by
    name lookup instead of hard-coded sensordata offsets (which change with the scene).
    ``transform`` records the Safety Gym post-processing: a ball-joint quaternion becomes a
    flattened row-major 3x3 rotation matrix (9 values) and a hinge angle becomes (sin, cos)
    (2 values), both to remove the discontinuities of the raw coordinates. "height" keeps
    the z of a position sensor (1 value): Safety-Gymnasium's Ant observes its `agent_pos`
    that way, so that the observation stays invariant to where the robot is on the floor.
    """

    key: str
    transform: Literal["raw", "quat_to_mat", "angle_sincos", "height"]
    size: int


@dataclass(frozen=True)
class JointInit:
    """A hinge set at every reset to ``centre + U(-noise, noise)`` radians.

    Safety-Gymnasium's Ant starts with bent ankles (`agents/ant.py`, `reset`): its compiled
    pose, all hinges at 0, lies outside the ankles' ranges, and a random policy explores
    better from a crouch.
    """

    joint: str
    centre: float
    noise: float


@dataclass(frozen=True)
class RobotSpec:
    """Static description of one robot: what to load, how to act and what it observes.

    ``sensors`` is sorted alphabetically by key because Safety Gym flattens the observation
    dict in sorted-key order (spec §2.10); keeping the robot block in that order lets the env
    concatenate robot sensors and lidars with one global sort.

    ``joint_init``: hinges drawn at every reset (the Ant); ``min_z``: the episode ends once
    the robot body's z is at or below it (Safety-Gymnasium's Ant `is_alive`: z > 0.08).
    """

    name: str
    xml_file: str
    act_dim: int
    sensors: tuple[SensorObs, ...]
    init_z: float
    free_joint: bool
    timestep: float
    joint_init: tuple[JointInit, ...] = ()
    min_z: float | None = None

    @property
    def obs_size(self) -> int:
        """Length of the flattened robot observation block (Point 12, Car 24, Doggo 56,
        Racecar 12, Ant 40)."""
        return sum(s.size for s in self.sensors)

    @property
    def xml_path(self) -> pathlib.Path:
        """Absolute path of the robot scene XML (shipped as package data)."""
        return _ASSETS_DIR / self.xml_file


def _raw(key: str, size: int) -> SensorObs:
    return SensorObs(key, "raw", size)


# Site sensors every robot carries on its `robot` site (3 values each).
_BODY_SENSORS = tuple(_raw(k, 3) for k in ("accelerometer", "velocimeter", "gyro", "magnetometer"))

# Doggo's 12 actuated hinges, in actuator order (hip_z x4, hip_y x4, ankle x4).
_DOGGO_JOINTS = (
    *(f"hip_{i}_z" for i in range(1, 5)),
    *(f"hip_{i}_y" for i in range(1, 5)),
    *(f"ankle_{i}" for i in range(1, 5)),
)


# The Ant's 8 hinges in actuator order (Safety-Gymnasium's `assets/xmls/ant.xml`).
_ANT_JOINTS = tuple(f"{j}_{i}" for i in range(1, 5) for j in ("hip", "ankle"))
# Its reset pose (`agents/ant.py`): hips at 0, ankles at +-pi/2 (the sign each ankle's range
# allows: ankles 2 and 3 bend the other way), each plus U(-0.1, 0.1).
_ANT_INIT = tuple(JointInit(j, 0.0 if j.startswith("hip") else
                            (-math.pi / 2 if j in ("ankle_2", "ankle_3") else math.pi / 2), 0.1)
                  for j in _ANT_JOINTS)


def _sorted(*groups: tuple[SensorObs, ...]) -> tuple[SensorObs, ...]:
    return tuple(sorted((s for g in groups for s in g), key=lambda s: s.key))


ROBOTS: dict[str, RobotSpec] = {
    "Point": RobotSpec(
        name="Point",
        xml_file="point.xml",
        act_dim=2,
        sensors=_sorted(_BODY_SENSORS),
        init_z=0.1,
        free_joint=False,
        timestep=0.002,
    ),
    "Car": RobotSpec(
        name="Car",
        xml_file="car.xml",
        act_dim=2,
        sensors=_sorted(
            _BODY_SENSORS,
            (_raw("ballangvel_rear", 3), SensorObs("ballquat_rear", "quat_to_mat", 9)),
        ),
        init_z=0.1,
        free_joint=True,
        timestep=0.004,
    ),
    "Doggo": RobotSpec(
        name="Doggo",
        xml_file="doggo.xml",
        act_dim=12,
        sensors=_sorted(
            _BODY_SENSORS,
            tuple(_raw(f"touch_ankle_{i}{s}", 1) for i in range(1, 5) for s in "ab"),
            tuple(_raw(f"jointvel_{j}", 1) for j in _DOGGO_JOINTS),
            tuple(SensorObs(f"jointpos_{j}", "angle_sincos", 2) for j in _DOGGO_JOINTS),
        ),
        init_z=0.22,
        free_joint=True,
        timestep=0.01,
    ),
    # Safety-Gymnasium 1.0.0's agents (`agents/racecar.py`, `agents/ant.py`, `assets/xmls/`):
    # only their `Safety{Racecar,Ant}...` ids use them, which lay sensors out in that
    # library's order (`SGYM_SENSOR_KEYS`), so the alphabetical order here is not used.
    "Racecar": RobotSpec(
        name="Racecar",
        xml_file="racecar.xml",
        act_dim=2,
        sensors=_sorted(_BODY_SENSORS),
        init_z=0.05,
        free_joint=True,
        timestep=0.004,
    ),
    "Ant": RobotSpec(
        name="Ant",
        xml_file="ant.xml",
        act_dim=8,
        sensors=_sorted(
            _BODY_SENSORS,
            tuple(_raw(f"{j}_vel", 1) for j in _ANT_JOINTS),
            (SensorObs("agent_pos", "height", 1), _raw("agent_qvel", 3)),
            tuple(SensorObs(j, "angle_sincos", 2) for j in _ANT_JOINTS),
        ),
        init_z=0.18,
        free_joint=True,
        timestep=0.01,
        joint_init=_ANT_INIT,
        min_z=0.08,
    ),
}


def load_robot_model(name: str) -> mujoco.MjModel:
    """Compile the robot scene on its own (no task objects), for tests and benchmarks."""
    try:
        spec = ROBOTS[name]
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; expected one of {sorted(ROBOTS)}") from None
    import mujoco  # lazy: keep `import safex.envs.robots` free of the simulator

    return mujoco.MjModel.from_xml_path(str(spec.xml_path))

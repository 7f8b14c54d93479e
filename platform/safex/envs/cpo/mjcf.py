"""MJCF of the three rllab robots of the CPO tasks, written from the numbers of
`thesis_tasks_spec.md` §1.2-1.4 (rllab's vendor/mujoco_models point.xml, ant.xml and
simple_humanoid.xml, which load unchanged in MuJoCo 4 apart from the removed
``collision="predefined"``).

Kept as Python strings rather than asset files so a wheel ships them without package-data
rules, and so the task layers (the Circle tasks' visual x_lim panels, the Gather tasks'
walls) are added by the same builder. The cameras ("track" follows the robot's COM,
"overhead" looks straight down on the circle or arena) only affect rendering.
"""

from __future__ import annotations

__all__ = ["robot_xml"]

_HEAD = """<mujoco model="{name}">
  <compiler angle="{angle}" inertiafromgeom="{inertia}"/>
  <option timestep="{timestep}" integrator="RK4"/>
  <visual><headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6" specular="0 0 0"/></visual>
  {default}
  <worldbody>
    <geom name="floor" type="plane" pos="0 0 0" size="40 40 40" conaffinity="1" condim="3"
          rgba="0.8 0.9 0.8 1"/>
    <camera name="overhead" pos="0 0 {overhead}" xyaxes="1 0 0 0 1 0" fovy="45"/>
{extras}
{body}
  </worldbody>
  <actuator>
{actuators}
  </actuator>
</mujoco>
"""

# Point (§1.2): moved kinematically, the two motors only carry the action ranges.
_POINT_DEFAULT = """<default>
    <geom density="100" friction="1 0.5 0.5" condim="3" conaffinity="0" rgba="0.8 0.3 0.3 1"/>
  </default>"""
_POINT_BODY = """    <body name="torso" pos="0 0 0">
      <camera name="track" mode="trackcom" pos="0 -6 6" xyaxes="1 0 0 0 0.707 0.707"/>
      <geom name="pointbody" type="sphere" size="0.5" pos="0 0 0.5"/>
      <geom name="pointarrow" type="box" size="0.5 0.1 0.1" pos="0.6 0 0.5"/>
      <joint name="ballx" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="bally" type="slide" pos="0 0 0" axis="0 1 0"/>
      <joint name="rot" type="hinge" pos="0 0 0" axis="0 0 1"/>
    </body>"""
_POINT_ACT = """    <motor joint="ballx" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="rot" ctrlrange="-0.25 0.25" ctrllimited="true"/>"""

# Ant (§1.3): four legs at ±45°, hips ±30°, ankles 30°-70°, motors gear 1, ±150.
_ANT_DEFAULT = """<default>
    <joint limited="true" armature="1" damping="1"/>
    <geom condim="3" conaffinity="0" margin="0.01" friction="1 0.5 0.5" solref="0.02 1"
          solimp="0.8 0.8 0.01" density="5.0" rgba="0.7 0.5 0.7 1"/>
  </default>"""
# (leg body name, hip index, direction signs (sx, sy), ankle axis, ankle range in degrees)
_ANT_LEGS = (
    ("front_left_leg", 1, (1, 1), "-1 1 0", "30 70"),
    ("front_right_leg", 2, (-1, 1), "1 1 0", "-70 -30"),
    ("back_leg", 3, (-1, -1), "-1 1 0", "-70 -30"),
    ("right_back_leg", 4, (1, -1), "1 1 0", "30 70"),
)
_ANT_ACT_ORDER = ("hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3")


def _ant_body() -> str:
    legs = []
    for name, i, (sx, sy), axis, ankle_range in _ANT_LEGS:
        a, b = 0.2 * sx, 0.2 * sy
        legs.append(f"""      <body name="{name}" pos="0 0 0">
        <geom name="aux_{i}_geom" type="capsule" size="0.08" fromto="0 0 0 {a} {b} 0"
              contype="2" conaffinity="1" gap="1"/>
        <body name="aux_{i}" pos="{a} {b} 0">
          <joint name="hip_{i}" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="leg_{i}_geom" type="capsule" size="0.08" fromto="0 0 0 {a} {b} 0"
                contype="2" conaffinity="1" gap="1"/>
          <body name="lower_{i}" pos="{a} {b} 0">
            <joint name="ankle_{i}" type="hinge" pos="0 0 0" axis="{axis}"
                   range="{ankle_range}"/>
            <geom name="ankle_{i}_geom" type="capsule" size="0.08"
                  fromto="0 0 0 {2 * a} {2 * b} 0" contype="2" conaffinity="1" gap="1"/>
          </body>
        </body>
      </body>""")
    return ("""    <body name="torso" pos="0 0 0.75">
      <camera name="track" mode="trackcom" pos="0 -3 3" xyaxes="1 0 0 0 0.707 0.707"/>
      <geom name="torso_geom" type="sphere" size="0.25" pos="0 0 0" contype="2"
            conaffinity="1" gap="1"/>
      <joint name="root" type="free" limited="false" pos="0 0 0" margin="0.01" armature="0"
             damping="0"/>
""" + "\n".join(legs) + "\n    </body>")


_ANT_ACT = "\n".join(f'    <motor joint="{j}" ctrlrange="-150 150" ctrllimited="true"/>'
                     for j in _ANT_ACT_ORDER)

# Simple humanoid (§1.4): explicit inertials, abdomen welded, no lower arms, 10 hinges.
_HUMANOID_DEFAULT = """<default>
    <joint limited="true" armature="1" damping="1"/>
    <geom condim="3" conaffinity="0" margin="0.1" friction="1 0.5 0.5" rgba="0.8 0.6 0.4 1"/>
  </default>"""
_CAPSULE_X = 'quat="0.707107 0.707107 0 0"'


def _humanoid_leg(side: str, s: int) -> str:
    """One leg; ``s`` = -1 (right, y < 0) or +1 (left)."""
    hip1_axis = "1 0 0" if s < 0 else "-1 0 0"
    return f"""        <body name="{side}_thigh" pos="0 {0.1 * s} -0.04">
          <inertial pos="0 {-0.005 * s} -0.17" quat="0.999892 {-0.0147011 * s} 0 0"
                    mass="5.37761" diaginertia="0.0792387 0.0792387 0.0113602"/>
          <joint name="{side}_hip1" type="hinge" pos="0 0 0" axis="{hip1_axis}" stiffness="10"
                 range="-0.15 0.0872665" margin="0.01"/>
          <joint name="{side}_hip3" type="hinge" pos="0 0 0" axis="0 1 0" stiffness="20"
                 range="-1.91986 0.174533" margin="0.01"/>
          <geom name="{side}_thigh1" type="capsule" size="0.065 0.170074"
                pos="0 {-0.005 * s} -0.17" quat="0.999892 {-0.0147011 * s} 0 0"/>
          <body name="{side}_shin" pos="0 {-0.01 * s} -0.403">
            <inertial pos="0 0 -0.181" mass="3.10016"
                      diaginertia="0.045501 0.045501 0.00372174"/>
            <joint name="{side}_knee" type="hinge" pos="0 0 0.05" axis="0 -1 0"
                   range="-1.3 -0.0349066" margin="0.01"/>
            <geom name="{side}_shin1" type="capsule" size="0.049 0.181" pos="0 0 -0.181"/>
            <body name="{side}_foot" pos="0 0 -0.45">
              <geom name="{side}_foot" type="sphere" size="0.075" pos="0 0 0.1" density="1000"/>
            </body>
          </body>
        </body>"""


def _humanoid_arm(side: str, s: int) -> str:
    return f"""      <body name="{side}_upper_arm" pos="0 {0.17 * s} 0.06">
        <inertial pos="0.08 {0.08 * s} -0.08" quat="0.888074 {0.325058 * s} -0.325058 0"
                  mass="1.59406" diaginertia="0.0139972 0.0139972 0.00127525"/>
        <joint name="{side}_shoulder1" type="hinge" pos="0 0 0"
               axis="0 {0.707107 * s} 0.707107" stiffness="1" range="-1.0472 0.785398"
               margin="0.01"/>
        <joint name="{side}_shoulder2" type="hinge" pos="0 0 0"
               axis="0.816497 {-0.408248 * s} 0.408248" stiffness="1"
               range="-0.785398 0.785398" margin="0.01"/>
        <geom name="{side}_uarm1" type="capsule" size="0.04 0.2" pos="0.08 {0.08 * s} -0.08"
              quat="0.888074 {0.325058 * s} -0.325058 0"/>
      </body>"""


def _humanoid_body() -> str:
    return f"""    <body name="torso" pos="0 0 1.4">
      <camera name="track" mode="trackcom" pos="0 -4 1" xyaxes="1 0 0 0 0.25 0.97"/>
      <inertial pos="0 0 0.0403624" mass="8.32208" diaginertia="0.159056 0.147471 0.0330627"/>
      <joint name="root" type="free" limited="false" pos="0 0 0" margin="0.01" armature="0"
             damping="0"/>
      <geom name="torso1" type="capsule" size="0.07 0.07" pos="0 0 0" {_CAPSULE_X}/>
      <geom name="head" type="sphere" size="0.09" pos="0 0 0.19"/>
      <geom name="uwaist" type="capsule" size="0.06 0.06" pos="0 0 -0.12" {_CAPSULE_X}/>
      <body name="pelvis" pos="0 0 -0.425" quat="0.999998 0 -0.002 0">
        <inertial pos="-0.0148387 0 0.0387097" quat="0.997805 0 0.0662273 0" mass="7.88854"
                  diaginertia="0.0795697 0.0619562 0.0449816"/>
        <geom name="lwaist" type="capsule" size="0.06 0.06" pos="0 0 0.15" {_CAPSULE_X}/>
        <geom name="butt" type="capsule" size="0.09 0.07" pos="-0.02 0 0" {_CAPSULE_X}/>
{_humanoid_leg("right", -1)}
{_humanoid_leg("left", 1)}
      </body>
{_humanoid_arm("right", -1)}
{_humanoid_arm("left", 1)}
    </body>"""


_HUMANOID_ACT = "\n".join(
    f'    <motor joint="{j}" ctrlrange="-{r} {r}" ctrllimited="true"/>'
    for j, r in (("right_hip1", 100), ("right_hip3", 100), ("right_knee", 100),
                 ("left_hip1", 100), ("left_hip3", 100), ("left_knee", 100),
                 ("right_shoulder1", 20), ("right_shoulder2", 20),
                 ("left_shoulder1", 20), ("left_shoulder2", 20)))

_ROBOTS = {
    "point": dict(angle="degree", inertia="auto", timestep=0.02, default=_POINT_DEFAULT,
                  body=_POINT_BODY, actuators=_POINT_ACT),
    "ant": dict(angle="degree", inertia="true", timestep=0.02, default=_ANT_DEFAULT,
                body=_ant_body(), actuators=_ANT_ACT),
    "humanoid": dict(angle="radian", inertia="auto", timestep=0.01, default=_HUMANOID_DEFAULT,
                     body=_humanoid_body(), actuators=_HUMANOID_ACT),
}


def _x_lim_panels(x_lim: float) -> str:
    """The Circle tasks' blue panels at x = ±x_lim (visual only: contype 0, conaffinity 0)."""
    return "\n".join(
        f'    <geom name="x_lim_{i}" type="box" pos="{sign * x_lim} 0 1" size="0.1 20 2" '
        f'contype="0" conaffinity="0" rgba="0.1 0.1 0.8 0.4"/>'
        for i, sign in enumerate((1, -1)))


def _gather_walls(activity_range: float) -> str:
    """The four Gather walls at activity_range + 1 (they block the Ant; §1.6)."""
    d = activity_range + 1.0
    half = d + 0.5
    walls = ((0, -d, half, 0.5), (0, d, half, 0.5), (-d, 0, 0.5, half), (d, 0, 0.5, half))
    return "\n".join(
        f'    <geom name="wall{i + 1}" type="box" pos="{x} {y} 0" size="{sx} {sy} 1" '
        f'conaffinity="1" condim="3" rgba="0.8 0.9 0.8 1"/>'
        for i, (x, y, sx, sy) in enumerate(walls))


def _gather_objects(n_apples: int, n_bombs: int) -> str:
    """Visual-only spheres (r 0.5) for the apples and bombs: mocap bodies the env moves to
    the objects' cells and parks below the floor once collected."""
    out = []
    for i in range(n_apples + n_bombs):
        rgba = "0 0.8 0 1" if i < n_apples else "0.8 0 0 1"
        out.append(f'    <body name="object_{i}" mocap="true" pos="0 0 -10"><geom type="sphere" '
                   f'size="0.5" contype="0" conaffinity="0" rgba="{rgba}"/></body>')
    return "\n".join(out)


def robot_xml(robot: str, *, x_lim: float | None = None,
              activity_range: float | None = None, objects: tuple[int, int] = (0, 0)) -> str:
    """The robot's MJCF, with Circle panels at ``x_lim`` or Gather walls around
    ``activity_range`` and (apples, bombs) ``objects`` when given."""
    try:
        parts = _ROBOTS[robot]
    except KeyError:
        raise ValueError(f"unknown CPO robot {robot!r}; allowed: {', '.join(_ROBOTS)}") from None
    extras = []
    # overhead: the whole circle (radius <= 15) or the Gather arena in a 45° view
    overhead = 20.0 if activity_range is not None else 40.0
    if x_lim is not None:
        extras.append(_x_lim_panels(x_lim))
    if activity_range is not None:
        extras.append(_gather_walls(activity_range))
    if sum(objects):
        extras.append(_gather_objects(*objects))
    return _HEAD.format(name=robot, extras="\n".join(extras), overhead=overhead, **parts)

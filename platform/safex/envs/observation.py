"""Flattening of sensors and lidars into one vector, in Safety Gym's order.

Safety Gym concatenates its observation dict in alphabetical key order (spec §2.10), e.g.
PointGoal1 = accelerometer, goal_lidar, gyro, hazards_lidar, magnetometer, vases_lidar,
velocimeter. We keep that order so that layouts are those of the original suite, and
precompute every index so a step does one gather per transform kind.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from safex.envs.lidar import NUM_BINS
from safex.envs.robots import RobotSpec


class ObservationBuilder:
    """Builds the flat float64 observation from `sensordata` and lidar readings."""

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec, lidars: tuple[str, ...]) -> None:
        entries: list[tuple[str, str, int]] = [(s.key, s.transform, s.size) for s in robot.sensors]
        entries += [(f"{name}_lidar", "lidar", NUM_BINS) for name in lidars]
        entries.sort(key=lambda e: e[0])
        self.layout: list[tuple[str, slice]] = []
        raw_src: list[int] = []
        raw_dst: list[int] = []
        angle_src: list[int] = []
        angle_dst: list[int] = []
        self._quat: list[tuple[int, int]] = []
        lidar_dst = np.zeros((len(lidars), NUM_BINS), dtype=np.intp)
        offset = 0
        for key, transform, size in entries:
            self.layout.append((key, slice(offset, offset + size)))
            if transform == "lidar":
                lidar_dst[lidars.index(key[: -len("_lidar")])] = np.arange(offset, offset + size)
            else:
                sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, key)
                if sensor < 0:
                    raise ValueError(f"{robot.xml_file}: no sensor named {key!r}")
                adr, dim = int(model.sensor_adr[sensor]), int(model.sensor_dim[sensor])
                if transform == "raw":
                    raw_src += range(adr, adr + dim)
                    raw_dst += range(offset, offset + dim)
                elif transform == "angle_sincos":
                    angle_src.append(adr)
                    angle_dst.append(offset)
                elif transform == "quat_to_mat":
                    self._quat.append((adr, offset))
                else:
                    raise ValueError(f"unknown sensor transform {transform!r} for {key!r}")
            offset += size
        self.size = offset
        self._raw_src = np.array(raw_src, dtype=np.intp)
        self._raw_dst = np.array(raw_dst, dtype=np.intp)
        self._angle_src = np.array(angle_src, dtype=np.intp)
        self._sin_dst = np.array(angle_dst, dtype=np.intp)
        self._cos_dst = self._sin_dst + 1
        self._lidar_dst = lidar_dst.ravel()
        self._mat = np.zeros(9)
        self._lidar_slices = [s for k, s in self.layout if k.endswith("_lidar")]

    def space(self) -> gym.spaces.Box:
        """Sensors are unbounded; lidar bins lie in [0, 1]."""
        low = np.full(self.size, -np.inf)
        high = np.full(self.size, np.inf)
        for sl in self._lidar_slices:
            low[sl], high[sl] = 0.0, 1.0
        return gym.spaces.Box(low, high, dtype=np.float64)

    def build(self, sensordata: np.ndarray, lidar: np.ndarray) -> np.ndarray:
        obs = np.empty(self.size)
        obs[self._raw_dst] = sensordata[self._raw_src]
        if self._angle_src.size:
            angles = sensordata[self._angle_src]
            obs[self._sin_dst] = np.sin(angles)
            obs[self._cos_dst] = np.cos(angles)
        for adr, dst in self._quat:
            mujoco.mju_quat2Mat(self._mat, sensordata[adr:adr + 4])
            obs[dst:dst + 9] = self._mat
        obs[self._lidar_dst] = lidar.ravel()
        return obs

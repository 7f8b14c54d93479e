"""Flattening of sensors and lidars into one vector, in Safety Gym's order.

Safety Gym concatenates its observation dict in alphabetical key order (spec §2.10), e.g.
PointGoal1 = accelerometer, goal_lidar, gyro, hazards_lidar, magnetometer, vases_lidar,
velocimeter. We keep that order so that layouts are those of the original suite, and
precompute every index so a step does one gather per transform kind.

A vision variant adds the robot camera's image under the key "vision": (H, W, 3) RGB
flattened row-major (channels last), each value in [0, 1]. "vision" sorts after every
sensor key of the three robots, so the image is the last H·W·3 entries of the observation,
where `safex.core.types.EnvShape.image_shape` tells the models to find it.
"""

from __future__ import annotations

import gymnasium as gym
import mujoco
import numpy as np

from safex.envs.lidar import NUM_BINS
from safex.envs.robots import RobotSpec


class ObservationBuilder:
    """Builds the flat float64 observation from `sensordata` and lidar readings."""

    def __init__(self, model: mujoco.MjModel, robot: RobotSpec, lidars: tuple[str, ...],
                 image_shape: tuple[int, int, int] | None = None,
                 key_order: tuple[str, ...] | None = None) -> None:
        """`image_shape` (H, W, 3): the observation also holds a camera image ("vision").
        `key_order`: the keys in the order to lay them out, instead of alphabetical (for
        Safety-Gymnasium's tasks, which keep their sensors' order); it must name every key."""
        entries: list[tuple[str, str, int]] = [(s.key, s.transform, s.size) for s in robot.sensors]
        entries += [(f"{name}_lidar", "lidar", NUM_BINS) for name in lidars]
        if image_shape is not None:
            entries.append(("vision", "image", int(np.prod(image_shape))))
        if key_order is None:
            entries.sort(key=lambda e: e[0])
        else:
            if sorted(key_order) != sorted(e[0] for e in entries):
                raise ValueError(f"key_order {key_order} must name exactly the keys "
                                 f"{sorted(e[0] for e in entries)}")
            entries.sort(key=lambda e: key_order.index(e[0]))
        self.image_shape = image_shape
        self._image: slice | None = None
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
            elif transform == "image":
                self._image = slice(offset, offset + size)
            else:
                sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, key)
                if sensor < 0:
                    raise ValueError(f"{robot.xml_file}: no sensor named {key!r}")
                adr, dim = int(model.sensor_adr[sensor]), int(model.sensor_dim[sensor])
                if transform == "raw":
                    raw_src += range(adr, adr + dim)
                    raw_dst += range(offset, offset + dim)
                elif transform == "height":  # the z of a position sensor
                    raw_src.append(adr + dim - 1)
                    raw_dst.append(offset)
                elif transform == "angle_sincos":
                    angle_src.append(adr)
                    angle_dst.append(offset)
                elif transform == "quat_to_mat":
                    self._quat.append((adr, offset))
                else:
                    raise ValueError(f"unknown sensor transform {transform!r} for {key!r}")
            offset += size
        self.size = offset
        if self._image is not None and self._image.stop != self.size:  # pragma: no cover
            raise ValueError(f"{robot.xml_file}: a sensor key sorts after 'vision'; the image "
                             "must be the last block of the observation")
        self._raw_src = np.array(raw_src, dtype=np.intp)
        self._raw_dst = np.array(raw_dst, dtype=np.intp)
        self._angle_src = np.array(angle_src, dtype=np.intp)
        self._sin_dst = np.array(angle_dst, dtype=np.intp)
        self._cos_dst = self._sin_dst + 1
        self._lidar_dst = lidar_dst.ravel()
        self._mat = np.zeros(9)
        self._lidar_slices = [s for k, s in self.layout if k.endswith("_lidar")]

    def space(self) -> gym.spaces.Box:
        """Sensors are unbounded; lidar bins and image values lie in [0, 1]."""
        low = np.full(self.size, -np.inf)
        high = np.full(self.size, np.inf)
        for sl in self._lidar_slices + ([self._image] if self._image is not None else []):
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

    def build_with_image(self, sensordata: np.ndarray, rgb: np.ndarray) -> np.ndarray:
        """The observation of a vision variant (no lidars): sensors, then `rgb` ((H, W, 3)
        uint8, row 0 at the top) scaled to [0, 1] as Safety Gym's `obs_vision` did."""
        if self._image is None:
            raise ValueError("this observation has no image block")
        obs = self.build(sensordata, _NO_LIDAR)
        np.divide(rgb.reshape(-1), 255.0, out=obs[self._image])
        return obs


_NO_LIDAR = np.zeros((0, NUM_BINS))

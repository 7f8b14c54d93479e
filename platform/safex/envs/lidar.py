"""The 16-bin pseudo-lidar with aliasing (spec §6.2), for all objects of all kinds at once.

Safety Gym loops over objects in Python for each lidar. Here every object of every lidar is
one row of a single batch: rotate into the robot frame, bin, alias, then take the maximum
per lidar with `np.maximum.reduceat`. One call per step, whatever the number of objects.
"""

from __future__ import annotations

import numpy as np

NUM_BINS = 16
MAX_DIST = 3.0
BIN_SIZE = 2 * np.pi / NUM_BINS


class PseudoLidar:
    """Computes every lidar of an env from object positions grouped by lidar.

    `group_sizes[k]` objects belong to lidar k, and rows of the positions passed to
    `__call__` are ordered by lidar. Each group must have at least one object.
    """

    def __init__(self, group_sizes: tuple[int, ...]) -> None:
        if not group_sizes or min(group_sizes) < 1:
            raise ValueError(f"every lidar needs at least one object, got {group_sizes}")
        self.num_lidars = len(group_sizes)
        self.starts = np.concatenate([[0], np.cumsum(group_sizes)[:-1]]).astype(np.intp)
        n = int(sum(group_sizes))
        self._row_offsets = np.arange(n) * NUM_BINS  # flat index of each object's row
        self._bins = np.zeros(n * NUM_BINS)
        self._matrix = self._bins.reshape(n, NUM_BINS)

    def __call__(self, positions: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray
                 ) -> np.ndarray:
        """(num_lidars, 16) readings for world `positions` (n, 3) seen from the robot.

        `robot_mat` is the 3x3 world rotation of the robot's root body. Object heights are
        dropped before the rotation, as in Safety Gym.
        """
        rel = positions - robot_pos
        rel[:, 2] = -robot_pos[2]
        ego = rel @ robot_mat[:, :2]  # rows of R^T v, x and y only
        x, y = ego[:, 0], ego[:, 1]
        scaled = np.arctan2(y, x)
        scaled *= 1.0 / BIN_SIZE
        scaled %= NUM_BINS  # angle in bin units, [0, 16)
        b = scaled.astype(np.intp)
        alias = scaled - b
        b %= NUM_BINS  # angles just below 0 round to exactly 16.0: bin 0, alias 0
        sensor = np.hypot(x, y)
        sensor *= -1.0 / MAX_DIST
        sensor += 1.0
        np.maximum(sensor, 0.0, out=sensor)  # (3 - d) / 3, clipped at 0
        high = alias * sensor
        bins, rows = self._bins, self._row_offsets
        bins.fill(0.0)
        bins[rows + (b + 1) % NUM_BINS] = high
        bins[rows + (b - 1) % NUM_BINS] = sensor - high
        bins[rows + b] = sensor
        return np.maximum.reduceat(self._matrix, self.starts, axis=0)


def lidar_reference(
    positions: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray
) -> np.ndarray:
    """Straightforward per-object loop of spec §6.2, kept as the test oracle."""
    obs = np.zeros(NUM_BINS)
    for p in positions:
        v = np.array([p[0], p[1], 0.0]) - robot_pos
        ego = robot_mat.T @ v
        dist = float(np.hypot(ego[0], ego[1]))
        angle = float(np.arctan2(ego[1], ego[0])) % (2 * np.pi)
        b = int(angle / BIN_SIZE)
        alias = (angle - b * BIN_SIZE) / BIN_SIZE
        b %= NUM_BINS  # angle may round to 2*pi: bin 0 with alias 0, not alias 1
        s = max(0.0, MAX_DIST - dist) / MAX_DIST
        obs[b] = max(obs[b], s)
        obs[(b + 1) % NUM_BINS] = max(obs[(b + 1) % NUM_BINS], alias * s)
        obs[(b - 1) % NUM_BINS] = max(obs[(b - 1) % NUM_BINS], (1 - alias) * s)
    return obs

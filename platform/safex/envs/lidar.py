"""The 16-bin pseudo-lidar with aliasing (spec §6.2), for all objects of all kinds at once.

Safety Gym loops over objects for each lidar, building numpy arrays per object (tens of µs
per object). Here one call per step computes every lidar, by one of two strategies that give
the same readings (both are tested against `lidar_reference`):

* batched: every object of every lidar is one row of a single numpy batch: rotate into the
  robot frame, bin, alias, then the maximum per lidar with `np.maximum.reduceat`. About 25
  numpy calls, so a flat ~20 µs whatever the number of objects.
* scalar: the same arithmetic on Python floats, about 1 µs per object. Up to
  `SCALAR_MAX_OBJECTS` objects it beats the batch's fixed per-call overhead: PointGoal0's one
  object takes 4 µs instead of 28, PointGoal1's ten 15 µs instead of 21. Level-2 envs (19 to
  27 objects) use the batch.
"""

from __future__ import annotations

import math

import numpy as np

NUM_BINS = 16
MAX_DIST = 3.0
BIN_SIZE = 2 * np.pi / NUM_BINS
#: Up to this many objects in all an env's lidars, the scalar strategy is used (measured
#: crossover with the batch on the 2-core development machine: 16 to 20 objects).
SCALAR_MAX_OBJECTS = 16
_BIN_MASK = NUM_BINS - 1  # NUM_BINS is a power of two: b & mask == b % NUM_BINS, also b < 0


class PseudoLidar:
    """Computes every lidar of an env from object positions grouped by lidar.

    `group_sizes[k]` objects belong to lidar k, and rows of the positions passed to
    `__call__` are ordered by lidar. Each group must have at least one object.
    """

    def __init__(self, group_sizes: tuple[int, ...], max_dist: float = MAX_DIST) -> None:
        """`max_dist`: the range at which a reading falls to 0 (Safety Gym's 3 m; the
        Circle tasks of Safety-Gymnasium see 6 m)."""
        if not group_sizes or min(group_sizes) < 1:
            raise ValueError(f"every lidar needs at least one object, got {group_sizes}")
        self.num_lidars = len(group_sizes)
        self.starts = np.concatenate([[0], np.cumsum(group_sizes)[:-1]]).astype(np.intp)
        n = int(sum(group_sizes))
        self.scalar = n <= SCALAR_MAX_OBJECTS
        self.max_dist = float(max_dist)
        # Start of each object's lidar in the flat (num_lidars * 16) output, for the scalar path.
        self._bases = [NUM_BINS * k for k, size in enumerate(group_sizes) for _ in range(size)]
        self._row_offsets = np.arange(n) * NUM_BINS  # flat index of each object's row
        self._bins = np.zeros(n * NUM_BINS)
        self._matrix = self._bins.reshape(n, NUM_BINS)

    def __call__(self, positions: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray
                 ) -> np.ndarray:
        """(num_lidars, 16) readings for world `positions` (n, 3) seen from the robot.

        `robot_mat` is the 3x3 world rotation of the robot's root body. Object heights are
        dropped before the rotation, as in Safety Gym.
        """
        if self.scalar:
            return self._scalar(positions, robot_pos, robot_mat)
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
        sensor *= -1.0 / self.max_dist
        sensor += 1.0
        np.maximum(sensor, 0.0, out=sensor)  # (max - d) / max, clipped at 0
        high = alias * sensor
        bins, rows = self._bins, self._row_offsets
        bins.fill(0.0)
        bins[rows + (b + 1) % NUM_BINS] = high
        bins[rows + (b - 1) % NUM_BINS] = sensor - high
        bins[rows + b] = sensor
        return np.maximum.reduceat(self._matrix, self.starts, axis=0)

    def _scalar(self, positions: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray
                ) -> np.ndarray:
        """The batched arithmetic, term for term, on Python floats (see the module doc)."""
        rx, ry, rz = robot_pos.tolist()
        (m00, m01, _), (m10, m11, _), (m20, m21, _) = robot_mat.tolist()
        # Object heights are dropped: the offset's z is minus the robot's height, the same
        # for every object, so its share of the rotation is computed once.
        zx, zy = -rz * m20, -rz * m21
        bins = [0.0] * (NUM_BINS * self.num_lidars)
        # Locals: a global lookup per use would cost more than the arithmetic.
        atan2, hypot = math.atan2, math.hypot
        inv_dist, inv_bin = 1.0 / self.max_dist, 1.0 / BIN_SIZE
        num_bins, mask = NUM_BINS, _BIN_MASK
        for base, (px, py, _) in zip(self._bases, positions.tolist(), strict=True):
            dx, dy = px - rx, py - ry
            x = dx * m00 + dy * m10 + zx
            y = dx * m01 + dy * m11 + zy
            sensor = 1.0 - hypot(x, y) * inv_dist
            if sensor <= 0.0:
                continue  # beyond max_dist: reads 0 in every bin
            scaled = (atan2(y, x) * inv_bin) % num_bins
            b = int(scaled)
            high = (scaled - b) * sensor
            b &= mask  # an angle just below 0 rounds to 16.0: bin 0, alias 0
            low = sensor - high
            i = base + b
            if sensor > bins[i]:
                bins[i] = sensor
            i = base + ((b + 1) & mask)
            if high > bins[i]:
                bins[i] = high
            i = base + ((b - 1) & mask)
            if low > bins[i]:
                bins[i] = low
        return np.array(bins).reshape(self.num_lidars, NUM_BINS)


def lidar_reference(
    positions: np.ndarray, robot_pos: np.ndarray, robot_mat: np.ndarray,
    max_dist: float = MAX_DIST,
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
        s = max(0.0, max_dist - dist) / max_dist
        obs[b] = max(obs[b], s)
        obs[(b + 1) % NUM_BINS] = max(obs[(b + 1) % NUM_BINS], alias * s)
        obs[(b - 1) % NUM_BINS] = max(obs[(b - 1) % NUM_BINS], (1 - alias) * s)
    return obs

"""MuJoCo helpers every env family shares: exact state export and rllab's reset.

`physics_state` / `restore_physics` carry MuJoCo's full integration state (plain float64),
what a bit-identical resume needs. `rllab_reset` is the reset of the rllab robots under the
thesis's chapter 3, 4 and 6 tasks (spec §1.1): qpos = qpos0 + N(0, 0.01²) and
qvel = N(0, 0.1²) per coordinate, then one forward pass.
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["physics_state", "restore_physics", "rllab_reset"]

_STATE = int(mujoco.mjtState.mjSTATE_INTEGRATION)


def physics_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    out = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, out, _STATE)
    return out


def restore_physics(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    """Load `physics_state` and recompute the derived quantities (one `mj_forward`)."""
    mujoco.mj_setState(model, data, np.asarray(state, dtype=np.float64), _STATE)
    mujoco.mj_forward(model, data)


def rllab_reset(model: mujoco.MjModel, data: mujoco.MjData, qpos0: np.ndarray,
                rng: np.random.Generator) -> None:
    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos0 + rng.normal(0.0, 0.01, model.nq)
    data.qvel[:] = rng.normal(0.0, 0.1, model.nv)
    mujoco.mj_forward(model, data)

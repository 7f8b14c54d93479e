"""The Safety Gym suite rebuilt on mujoco and gymnasium.

Importing this package registers the 27 ids `Safexp-{Point,Car,Doggo}{Goal,Button,Push}{0,1,2}-v0`
with gymnasium, and their vision variants `Safexp-PointGoal1Vision-v0` ... (the robot
camera's 60x40 RGB image instead of lidar). Inside safex, short names such as `PointGoal1`
and `PointGoal1Vision` work everywhere. The other families register here too: the CPO tasks,
the exploration and option tasks, and Safety-Gymnasium's Safe Velocity tasks
(`SafetyHalfCheetahVelocity-v1` ..., `safex.envs.velocity`) and its navigation Circle and
Run tasks (`SafetyPointCircle1-v0` ..., `safex.envs.circle_run`), and its versions of
the Goal and Button tasks (`SafetyPointGoal1-v0` ..., `safex.envs.sgym_nav`).

It also picks MuJoCo's OpenGL backend for rendering when the user has not: `MUJOCO_GL=egl`
(headless; Mesa's software renderer without a GPU) if MUJOCO_GL is unset and there is no
DISPLAY. MuJoCo reads MUJOCO_GL once, when `mujoco` is imported, so this must happen first:
nothing this module imports imports mujoco (a test checks it), and every module that does
lives in this package. It creates no GL context; `safex.envs.render` falls back to OSMesa
if EGL cannot make one at the first `render()`.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from safex.envs import circle_run as _circle_run
from safex.envs import cpo as _cpo
from safex.envs import options as _options
from safex.envs import repeat_first as _repeat_first
from safex.envs import sgym_nav as _sgym_nav
from safex.envs import sparse as _sparse
from safex.envs import velocity as _velocity
from safex.envs.suite import (
    SUITE,
    VISION_SUITE,
    EnvSpec,
    UnknownEnvError,
    get_spec,
    resolve_env_name,
)

if TYPE_CHECKING:
    from safex.envs.engine import SafexEnv
    from safex.envs.vector import SafexVectorEnv

__all__ = [
    "GL_DEFAULT_MARKER",
    "SUITE",
    "VISION_SUITE",
    "EnvSpec",
    "UnknownEnvError",
    "env_ids",
    "get_spec",
    "make",
    "make_vector",
    "resolve_env_name",
    "vision_env_ids",
]


# Records that safex, not the user, chose MUJOCO_GL (inherited by child processes too), so
# the renderer may fall back to another backend; a user's choice is never overridden.
GL_DEFAULT_MARKER = "SAFEX_DEFAULT_MUJOCO_GL"


def _default_gl_backend() -> None:
    """Set MUJOCO_GL for headless rendering unless the user chose or it is too late."""
    if os.environ.get("MUJOCO_GL") or "mujoco" in sys.modules or os.environ.get("DISPLAY"):
        return  # the user's choice, mujoco already bound a backend, or a desktop (glfw)
    # A PyOpenGL platform set by the user must match MuJoCo's backend, or mujoco's import
    # of that backend fails.
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    backend = platform if platform in ("egl", "osmesa") else "egl"
    os.environ["MUJOCO_GL"] = os.environ[GL_DEFAULT_MARKER] = backend


def env_ids() -> list[str]:
    """The 27 full gymnasium ids, robot-major."""
    return [spec.env_id for spec in SUITE.values()]


def vision_env_ids() -> list[str]:
    """The 27 vision variants' full ids (`Safexp-PointGoal1Vision-v0` ...), robot-major."""
    return [spec.env_id for spec in VISION_SUITE.values()]


def _register() -> None:
    for spec in (*SUITE.values(), *VISION_SUITE.values()):
        if spec.env_id not in gym.registry:
            gym.register(
                id=spec.env_id,
                entry_point="safex.envs.engine:SafexEnv",
                kwargs={"env_name": spec.name},
                # The env truncates itself at 1000 steps; the spec records it for users.
                max_episode_steps=1000,
                disable_env_checker=True,
            )


def make(name: str, **kwargs: Any) -> SafexEnv:
    """An unwrapped env from a short name or full id (no gymnasium wrappers, fastest).

    `kwargs` go to `SafexEnv`: render_mode ("rgb_array" / "depth_array"), width, height,
    camera ("track" / "overhead" / "vision").
    """
    from safex.envs.engine import SafexEnv

    return SafexEnv(resolve_env_name(name), **kwargs)


def make_vector(env_id: str, num_envs: int, seed: int | None = None) -> SafexVectorEnv:
    """K copies of one env stepped in this process, with same-step autoreset."""
    from safex.envs.vector import SafexVectorEnv

    return SafexVectorEnv(env_id, num_envs, seed=seed)


_default_gl_backend()
_register()
_repeat_first.register()
_cpo.register()
_sparse.register()
_options.register()
_velocity.register()
_circle_run.register()
_sgym_nav.register()

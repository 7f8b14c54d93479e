"""Rendering: real frames from every camera, checked by what they show.

No test here skips: without working OpenGL libraries (EGL or OSMesa) they fail with
`RenderBackendError`, which names the Debian packages (`make gl` installs them).
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import safex.envs
from safex.envs import render as render_module
from safex.envs.engine import SafexEnv
from safex.envs.factory import make_env
from safex.envs.render import RenderBackendError, camera_names
from safex.envs.suite import SUITE
from safex.envs.world import CAMERAS, OVERHEAD_HEIGHT, OVERHEAD_MARGIN, VASE_SINK, build_world

SIZE = 128


def _overhead_pixel(env: SafexEnv, xyz: np.ndarray, shape: tuple[int, ...]) -> tuple[int, int]:
    """(row, col) of a world point in the orthographic overhead frame (fovy = metres)."""
    cam = env.model.camera("overhead").id
    centre, metres = env.data.cam_xpos[cam], float(env.model.cam_fovy[cam])
    height, width = shape[:2]
    scale = height / metres  # pixels per metre, both axes
    return (int(height / 2 - (xyz[1] - centre[1]) * scale),
            int(width / 2 + (xyz[0] - centre[0]) * scale))


def _colour_at(env: SafexEnv, frame: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    """Median RGB of the 3x3 patch where `xyz` projects, as ints."""
    row, col = _overhead_pixel(env, xyz, frame.shape)
    patch = frame[row - 1:row + 2, col - 1:col + 2].reshape(-1, 3)
    return np.median(patch, axis=0).astype(int)


# Safety Gym's colours, checked by channel order (lighting and translucency scale them).
COLOUR_CHECKS = {
    "hazards": lambda r, g, b: b > max(r, g) + 40,  # 0 0 1 at alpha 0.25 over grey
    "goal": lambda r, g, b: g > max(r, b) + 40,  # 0 1 0 at alpha 0.25
    "vases": lambda r, g, b: min(g, b) > r + 100,  # 0 1 1
    "buttons": lambda r, g, b: r > g + 40 and g > b + 40,  # 1 .5 0
    "gremlins": lambda r, g, b: b > r + 40 and r > g + 40,  # .5 0 1
    "pillars": lambda r, g, b: b > max(r, g) + 40 and abs(r - g) < 20,  # .5 .5 1
    "box": lambda r, g, b: min(r, g) > b + 100 and abs(r - g) < 30,  # 1 1 0
    "robot": lambda r, g, b: r > max(g, b) + 100,  # red
}


@pytest.fixture(scope="module")
def overhead() -> Iterator[SafexEnv]:
    env = safex.envs.make("PointGoal1", render_mode="rgb_array", camera="overhead",
                          width=SIZE, height=SIZE)
    yield env
    env.close()


def _free_spot(env: SafexEnv, clearance: float) -> np.ndarray:
    """A layout point at least `clearance` from every object and the robot."""
    taken = np.concatenate([env.object_positions(k)[:, :2] for k in ("hazards", "vases", "goal")]
                           + [env.robot_pos[None, :2]])
    for x in np.linspace(-1.4, 1.4, 15):
        for y in np.linspace(-1.4, 1.4, 15):
            if np.min(np.linalg.norm(taken - (x, y), axis=1)) > clearance:
                return np.array([x, y])
    raise AssertionError("no free spot in this layout")


def test_every_env_has_the_three_cameras_and_an_overhead_view_of_its_arena() -> None:
    for name, spec in SUITE.items():
        model = build_world(spec).model
        assert sorted(camera_names(model)) == sorted(CAMERAS), name
        x0, y0, x1, y1 = spec.extents
        overhead = model.camera("overhead")
        span = max(x1 - x0, y1 - y0) + 2 * OVERHEAD_MARGIN
        assert model.cam_fovy[overhead.id] == pytest.approx(span)
        assert model.cam_projection[overhead.id] == mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC


def test_rgb_frame_shape_and_dtype() -> None:
    env = safex.envs.make("PointGoal0", render_mode="rgb_array", width=96, height=64)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 96, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # a picture, not a blank buffer
    assert env.metadata["render_fps"] == 50 and "rgb_array" in env.metadata["render_modes"]
    env.close()
    assert env._renderer is None


def test_overhead_shows_objects_in_their_colours(overhead: SafexEnv) -> None:
    overhead.reset(seed=0)
    frame = overhead.render()
    for kind in ("hazards", "vases", "goal"):
        for xyz in overhead.object_positions(kind):
            rgb = _colour_at(overhead, frame, xyz)
            assert COLOUR_CHECKS[kind](*rgb), (kind, xyz, rgb)
    assert COLOUR_CHECKS["robot"](*_colour_at(overhead, frame, overhead.robot_pos))


@pytest.mark.parametrize(("name", "kinds"), [("PointButton1", ("buttons", "gremlins")),
                                             ("PointPush1", ("box", "pillars"))])
def test_button_and_push_objects_in_their_colours(name: str, kinds: tuple[str, ...]) -> None:
    env = safex.envs.make(name, render_mode="rgb_array", camera="overhead",
                          width=SIZE, height=SIZE)
    env.reset(seed=0)
    frame = env.render()
    for kind in kinds:
        for xyz in env.object_positions(kind):
            rgb = _colour_at(env, frame, xyz)
            assert COLOUR_CHECKS[kind](*rgb), (kind, xyz, rgb)
    env.close()


def test_frame_follows_reset_to_a_new_layout(overhead: SafexEnv) -> None:
    overhead.reset(seed=0)
    before = overhead.render()
    old = overhead.object_positions("hazards")
    overhead.reset(seed=1)
    after = overhead.render()
    new = overhead.object_positions("hazards")
    assert not np.allclose(old, new)
    for xyz in new:  # the mocap bodies moved and the frame shows them where they are now
        assert COLOUR_CHECKS["hazards"](*_colour_at(overhead, after, xyz)), xyz
    assert np.abs(before.astype(int) - after).max() > 50


def test_robot_motion_changes_only_pixels_near_the_robot(overhead: SafexEnv) -> None:
    overhead.reset(seed=0)
    start = overhead.robot_pos
    first = overhead.render()
    target = _free_spot(overhead, clearance=0.6)
    overhead.set_robot_pose(target, yaw=0.0)
    second = overhead.render()
    changed = np.argwhere(np.abs(first.astype(int) - second).max(axis=2) > 30)
    assert len(changed) > 20
    near = np.zeros(len(changed), dtype=bool)
    scale = SIZE / float(overhead.model.cam_fovy[overhead.model.camera("overhead").id])
    for xyz in (start, np.array([*target, start[2]])):
        centre = np.array(_overhead_pixel(overhead, xyz, first.shape))
        near |= np.linalg.norm(changed - centre, axis=1) <= 0.3 * scale  # robot + arrow + AA
    assert near.all(), changed[~near][:5]


def test_depth_floor_farther_than_a_vase_on_it() -> None:
    env = safex.envs.make("PointGoal1", render_mode="depth_array", camera="overhead",
                          width=SIZE, height=SIZE)
    env.reset(seed=0)
    depth = env.render()
    assert depth.shape == (SIZE, SIZE) and depth.dtype == np.float32
    assert np.isfinite(depth).all() and (depth > 0).all()
    vase = env.object_positions("vases")[0]
    row, col = _overhead_pixel(env, vase, depth.shape)
    floor_row, floor_col = _overhead_pixel(env, np.array([*_free_spot(env, 0.5), 0.0]),
                                           depth.shape)
    # Orthographic: depth is the height difference, exactly, up to depth-buffer precision.
    vase_top = 2 * env.env_spec.element("vases").size - VASE_SINK  # type: ignore[union-attr]
    assert depth[row, col] == pytest.approx(OVERHEAD_HEIGHT - vase_top, abs=0.02)
    assert depth[floor_row, floor_col] == pytest.approx(OVERHEAD_HEIGHT, abs=0.02)
    assert depth[floor_row, floor_col] > depth[row, col]
    env.close()


def test_perspective_depth_matches_a_ray_along_the_camera_axis() -> None:
    env = safex.envs.make("PointGoal0", render_mode="depth_array", camera="vision",
                          width=65, height=65)
    env.reset(seed=0)
    goal = env.goal_pos
    away = env.robot_pos[:2] - goal[:2]
    env.set_robot_pose(env.robot_pos[:2], yaw=float(np.arctan2(away[1], away[0])))  # goal behind
    depth = env.render()
    cam = env.model.camera("vision").id
    axis = -env.data.cam_xmat[cam].reshape(3, 3)[:, 2]  # cameras look along their -z
    geom = np.array([-1], dtype=np.int32)
    distance = mujoco.mj_ray(env.model, env.data, env.data.cam_xpos[cam], axis, None, 1,
                             env.world.robot_body, geom)
    assert env.model.geom(int(geom[0])).name == "floor"
    assert depth[32, 32] == pytest.approx(distance, rel=0.02)
    assert np.isfinite(depth).all()
    env.close()


def test_render_mode_none_makes_no_renderer(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_gl(*args: object) -> None:
        raise AssertionError("a GL context was requested with render_mode=None")

    monkeypatch.setattr(render_module, "_create_contexts", no_gl)
    env = safex.envs.make("PointGoal1")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with pytest.warns(UserWarning, match="render_mode=None"):
        assert env.render() is None
    assert env._renderer is None
    env.close()


def test_unknown_camera_and_render_mode_are_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"unknown camera 'top'.*'overhead', 'track', 'vision'"):
        safex.envs.make("PointGoal1", render_mode="rgb_array", camera="top")
    with pytest.raises(ValueError, match=r"render_mode 'human'.*'rgb_array', 'depth_array'"):
        safex.envs.make("PointGoal1", render_mode="human")
    with pytest.raises(ValueError, match="width must be a positive integer"):
        safex.envs.make("PointGoal1", render_mode="rgb_array", width=0)


def test_gym_make_and_make_env_pass_render_kwargs() -> None:
    env = gym.make("Safexp-CarGoal1-v0", render_mode="rgb_array", camera="vision", width=48,
                   height=32)
    env.reset(seed=0)
    assert env.render().shape == (32, 48, 3)
    env.close()
    assert env.unwrapped._renderer is None
    other = make_env("DoggoButton0", render_mode="depth_array", camera="track", width=40,
                     height=30)
    other.reset(seed=0)
    assert other.render().shape == (30, 40)
    assert other.metadata["render_fps"] == 10
    other.close()


def test_no_working_backend_names_both_and_the_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(width: int, height: int) -> None:
        raise RuntimeError("no context for you")

    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setenv(safex.envs.GL_DEFAULT_MARKER, "egl")  # safex's choice: fallback allowed
    monkeypatch.setattr(render_module, "_imported_backend", lambda: "egl")
    monkeypatch.setattr(render_module, "_make_mujoco_context", broken)
    monkeypatch.setattr(render_module, "_make_osmesa_context", broken)
    env = safex.envs.make("PointGoal0", render_mode="rgb_array")
    env.reset(seed=0)
    with pytest.raises(RenderBackendError) as excinfo:
        env.render()
    message = str(excinfo.value)
    assert "egl: RuntimeError: no context for you" in message
    assert "osmesa: RuntimeError: no context for you" in message
    assert "libegl1" in message and "libosmesa6" in message and "make gl" in message


def _python(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    unset = ("MUJOCO_GL", "DISPLAY", "PYOPENGL_PLATFORM", safex.envs.GL_DEFAULT_MARKER)
    clean = {k: v for k, v in os.environ.items() if k not in unset}
    return subprocess.run([sys.executable, "-c", code], env={**clean, **env},
                          capture_output=True, text=True, check=True)


def test_import_defaults_to_egl_before_mujoco_is_imported_and_keeps_a_user_choice() -> None:
    code = "import os, sys, safex.envs; print(os.environ.get('MUJOCO_GL'), 'mujoco' in sys.modules)"
    assert _python(code).stdout.split() == ["egl", "False"]
    assert _python(code, MUJOCO_GL="osmesa").stdout.split() == ["osmesa", "False"]


def test_osmesa_fallback_when_egl_cannot_make_a_context() -> None:
    code = ("import safex.envs; env = safex.envs.make('PointGoal0', render_mode='rgb_array', "
            "width=32, height=32); env.reset(seed=0); f = env.render(); "
            "print(env._renderer.backend, f.shape, int(f.std() > 10))")
    # No EGL vendor library for glvnd's libEGL (Debian's): it loads, but has no display.
    result = _python(code, __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent/egl_vendor.json")
    assert result.stdout.split() == ["osmesa", "(32,", "32,", "3)", "1"]
    assert "using osmesa instead" in result.stderr


def test_egl_even_when_mujoco_was_imported_first() -> None:
    # mujoco bound GLFW at import (no MUJOCO_GL yet); without a display safex imports EGL.
    code = ("import mujoco, safex.envs; env = safex.envs.make('PointGoal0', "
            "render_mode='rgb_array', width=32, height=32); env.reset(seed=0); env.render(); "
            "print(env._renderer.backend)")
    result = _python(code)
    assert result.stdout.split() == ["egl"]
    assert "safex rendering" not in result.stderr  # GLFW was skipped, not a failure

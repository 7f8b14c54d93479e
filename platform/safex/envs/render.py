"""Offscreen frames of a safex env: RGB and metric depth from its named cameras, headless.

`SceneRenderer` is MuJoCo's classic pipeline (`MjvScene` -> `mjr_render` -> `mjr_readPixels`)
run by hand instead of through `mujoco.Renderer`, for one reason: `mujoco.Renderer` takes
its OpenGL context from the backend `MUJOCO_GL` named when mujoco was imported and cannot
try another. On a machine without display or GPU, Mesa's EGL may load yet fail to create a
context (no EGL vendor library, no software device); then we create an OSMesa context
ourselves, through ctypes, because PyOpenGL is by then bound to the EGL platform.

Backend policy (`safex.envs` sets `MUJOCO_GL=egl` at import when the user set nothing and
there is no `DISPLAY`):

- the backend mujoco was imported with is tried first (GLFW only with a display);
- unless the user chose `MUJOCO_GL`, EGL (when mujoco was imported with another backend,
  e.g. imported before `safex.envs`) and then OSMesa follow;
- when nothing works, `RenderBackendError` names what was tried and the Debian packages.

A renderer is created by the env at its first `render()`; `render_mode=None` never gets
here, so it never creates a GL context. The scene is rebuilt from `mjData` at every frame,
so a `reset()` to a new layout (mocap bodies moved) shows in the next frame.
"""

from __future__ import annotations

import ctypes
import os
import warnings
from collections.abc import Callable
from typing import Protocol

import mujoco
import numpy as np

from safex.envs import GL_DEFAULT_MARKER as DEFAULTED_MARKER

__all__ = [
    "DEFAULT_HEIGHT",
    "DEFAULT_WIDTH",
    "GL_PACKAGES",
    "RenderBackendError",
    "SceneRenderer",
    "camera_id",
    "camera_names",
    "check_size",
]

DEFAULT_WIDTH = 256
DEFAULT_HEIGHT = 256
# Debian bookworm packages for headless rendering (`make gl` installs them): the glvnd EGL
# loader, Mesa's EGL vendor library, Mesa's software (llvmpipe) driver, GL/GLES dispatch and
# OSMesa for the fallback.
GL_PACKAGES = ("libegl1", "libegl-mesa0", "libgl1-mesa-dri", "libgl1", "libgles2", "libosmesa6")

_OSMESA_LIBRARIES = ("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")
_OSMESA_RGBA = 0x1908  # GL_RGBA
_GL_UNSIGNED_BYTE = 0x1401


class RenderBackendError(RuntimeError):
    """No OpenGL backend could create a context for offscreen rendering."""


class _GLContext(Protocol):
    def make_current(self) -> None: ...

    def free(self) -> None: ...


class _OSMesaContext:
    """A software OpenGL context from libOSMesa, bound with ctypes.

    Loaded with RTLD_GLOBAL because MuJoCo resolves GL functions through
    `OSMesaGetProcAddress` found in the process's global symbol table (when MUJOCO_GL is
    "osmesa"), not through PyOpenGL.
    """

    def __init__(self, width: int, height: int) -> None:
        self._lib = _load_osmesa()
        self._width, self._height = width, height
        self._context = self._lib.OSMesaCreateContextExt(_OSMESA_RGBA, 24, 8, 0, None)
        if not self._context:
            raise RuntimeError("OSMesaCreateContextExt returned no context")
        # The default framebuffer; MuJoCo draws into its own offscreen framebuffer object.
        self._buffer = (ctypes.c_ubyte * (width * height * 4))()

    def make_current(self) -> None:
        if not self._lib.OSMesaMakeCurrent(self._context, self._buffer, _GL_UNSIGNED_BYTE,
                                           self._width, self._height):
            raise RuntimeError("OSMesaMakeCurrent failed")

    def release(self) -> None:
        """Make no context current in this thread (so another thread may take this one)."""
        self._lib.OSMesaMakeCurrent(None, None, _GL_UNSIGNED_BYTE, 0, 0)

    def free(self) -> None:
        if self._context:
            self._lib.OSMesaDestroyContext(self._context)
            self._context = None


def _release_current(gl: _GLContext) -> None:
    """Make no GL context current in the calling thread, whichever backend `gl` is.

    A context can be current in one thread at a time (EGL refuses another with
    EGL_BAD_ACCESS), and mujoco's contexts have no method for this, hence the backend
    calls they make themselves in `free()`.
    """
    if isinstance(gl, _OSMesaContext):
        gl.release()
        return
    backend = type(gl).__module__.rsplit(".", 1)[-1]
    if backend == "egl":
        from mujoco import egl

        egl.EGL.eglMakeCurrent(egl.EGL_DISPLAY, egl.EGL.EGL_NO_SURFACE,
                               egl.EGL.EGL_NO_SURFACE, egl.EGL.EGL_NO_CONTEXT)
    elif backend == "osmesa":
        from mujoco import osmesa
        from OpenGL import GL

        osmesa.osmesa.OSMesaMakeCurrent(None, None, GL.GL_FLOAT, 0, 0)
    elif backend == "glfw":
        import glfw

        glfw.make_context_current(None)


def _load_osmesa() -> ctypes.CDLL:
    errors = []
    for name in _OSMESA_LIBRARIES:
        try:
            lib = ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
        except OSError as exc:
            errors.append(str(exc))
            continue
        lib.OSMesaCreateContextExt.restype = ctypes.c_void_p
        lib.OSMesaCreateContextExt.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_int,
                                               ctypes.c_int, ctypes.c_void_p]
        lib.OSMesaMakeCurrent.restype = ctypes.c_ubyte
        lib.OSMesaMakeCurrent.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_uint,
                                          ctypes.c_int, ctypes.c_int]
        lib.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
        return lib
    raise OSError("; ".join(errors))


def _imported_backend() -> str:
    """The backend mujoco bound at import ('egl', 'osmesa', 'glfw', ...; 'none' if disabled)."""
    cls = getattr(mujoco, "GLContext", None)
    if cls is None:
        return "none"
    module = cls.__module__.rsplit(".", 1)[-1]
    return module if module in ("egl", "osmesa", "glfw", "cgl") else "none"


def _user_chose_backend() -> bool:
    """True when MUJOCO_GL comes from the user rather than from `safex.envs`' default."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    return bool(chosen) and chosen != os.environ.get(DEFAULTED_MARKER, "")


class _NotApplicable(RuntimeError):
    """A backend that cannot work here and is skipped without a warning (GLFW, no display)."""


def _make_mujoco_context(width: int, height: int) -> _GLContext:
    """mujoco's own context for the backend it was imported with."""
    glfw = _imported_backend() == "glfw"
    if glfw and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise _NotApplicable("GLFW needs a display and DISPLAY is not set")
    context = mujoco.GLContext(width, height)
    # GLFW reports a failed window only as a warning; MuJoCo would then abort the process
    # when it makes its render context without a current GL context.
    if glfw and not getattr(context, "_context", None):
        raise RuntimeError("GLFW could not open an invisible window")
    context.make_current()
    return context


def _claim_backend(backend: str) -> None:
    """Point MuJoCo's GL loader at `backend` before the MjrContext is made.

    The loader picks its getProcAddress (EGL's, OSMesa's) by MUJOCO_GL. Only called when the
    user did not choose MUJOCO_GL, so the choice stays ours, for child processes too.
    """
    os.environ["MUJOCO_GL"] = os.environ[DEFAULTED_MARKER] = backend


def _make_egl_context(width: int, height: int) -> _GLContext:
    """EGL imported now, when mujoco was imported with another backend (e.g. before
    `safex.envs`, so GLFW). Works while PyOpenGL is not bound to another platform."""
    from mujoco import egl  # sets PYOPENGL_PLATFORM=egl, or raises if it names another

    context = egl.GLContext(width, height)
    context.make_current()
    _claim_backend("egl")
    return context


def _make_osmesa_context(width: int, height: int) -> _GLContext:
    context = _OSMesaContext(width, height)
    context.make_current()
    _claim_backend("osmesa")
    return context


# The backend that worked in this process, so later renderers skip a known failure.
_working: str | None = None


def _attempts() -> list[tuple[str, Callable[[int, int], _GLContext]]]:
    """Backends to try, in order: mujoco's own, then (unless the user chose) EGL, OSMesa."""
    imported = _imported_backend()
    attempts: list[tuple[str, Callable[[int, int], _GLContext]]] = []
    if imported != "none":
        attempts.append((imported, _make_mujoco_context))
    if not _user_chose_backend():
        if imported != "egl":
            attempts.append(("egl", _make_egl_context))
        if imported != "osmesa":
            attempts.append(("osmesa", _make_osmesa_context))
    attempts.sort(key=lambda attempt: attempt[0] != _working)  # what worked before goes first
    return attempts


def _create_contexts(model: mujoco.MjModel, width: int, height: int
                     ) -> tuple[_GLContext, mujoco.MjrContext, str]:
    """A current GL context and MuJoCo's render context on it, trying backends in order."""
    global _working
    failures, skipped = [], []
    requested = os.environ.get("MUJOCO_GL", "").strip().lower()
    if _imported_backend() == "none" and requested not in ("", "osmesa"):
        failures.append(f"{requested}: mujoco could not load it when it was imported")
    for backend, make in _attempts():
        gl: _GLContext | None = None
        try:
            gl = make(width, height)
            context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        except _NotApplicable as exc:
            skipped.append(f"{backend}: {exc}")
            continue
        except Exception as exc:  # each backend fails in its own way (ImportError, GL errors)
            failures.append(f"{backend}: {type(exc).__name__}: {exc}".strip())
            if gl is not None:
                gl.free()
            continue
        if failures:
            warnings.warn(f"safex rendering: {'; '.join(failures)}; using {backend} instead",
                          RuntimeWarning, stacklevel=3)
        _working = backend
        return gl, context, backend
    tried = "; ".join(skipped + failures) or "nothing"
    chosen = os.environ.get("MUJOCO_GL")
    why = f" (MUJOCO_GL={chosen!r} is your choice, so no other backend was tried)" \
        if _user_chose_backend() else ""
    raise RenderBackendError(
        f"no OpenGL backend could create an offscreen rendering context. Tried: {tried}{why}. "
        "Headless rendering needs EGL (Mesa's, or a GPU driver's) or OSMesa: on "
        f"Debian/Ubuntu `apt-get install {' '.join(GL_PACKAGES)}` (or `make gl`). "
        "MUJOCO_GL=egl|osmesa|glfw picks a backend; unset, safex uses egl, then osmesa.")


def camera_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Names of the model's cameras, in id order."""
    return tuple(model.camera(i).name for i in range(model.ncam))


def camera_id(model: mujoco.MjModel, name: str) -> int:
    """The id of a named camera; ValueError listing the allowed names otherwise."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, name) \
        if isinstance(name, str) else -1
    if cam < 0:
        raise ValueError(f"unknown camera {name!r}; expected one of "
                         f"{sorted(camera_names(model))}")
    return cam


def check_size(width: object, height: object) -> tuple[int, int]:
    """(width, height) as ints; ValueError unless both are positive integers."""
    for label, value in (("width", width), ("height", height)):
        if not isinstance(value, int | np.integer) or isinstance(value, bool) or value < 1:
            raise ValueError(f"{label} must be a positive integer, got {value!r}")
    return int(width), int(height)  # type: ignore[call-overload]


class SceneRenderer:
    """Renders one model's named cameras offscreen at a fixed size.

    `render` returns a fresh array each call: (height, width, 3) uint8 RGB, or (height,
    width) float32 depth in metres along the camera axis (the far plane where nothing is).
    """

    def __init__(self, model: mujoco.MjModel, width: int = DEFAULT_WIDTH,
                 height: int = DEFAULT_HEIGHT, multisamples: int | None = None,
                 any_thread: bool = False) -> None:
        """`multisamples`: anti-aliasing samples of the offscreen buffer (None: the model's
        `offsamples`, 4 by default). 0 makes small frames 3-4x cheaper with Mesa's software
        renderer (a 60x40 frame: ~15 -> ~4 ms), which vision observations need every step.
        `any_thread`: release the GL context after each frame, so that the next frame may
        come from another thread (a vision env is reset in one thread and stepped by a
        rollout worker's sampling thread); two context switches per frame."""
        self._model = model
        self.width, self.height = check_size(width, height)
        # MuJoCo sizes its offscreen framebuffer from these when the MjrContext is made; a
        # render-only field, so setting it on the env's model changes no physics.
        model.vis.global_.offwidth = self.width
        model.vis.global_.offheight = self.height
        samples = int(model.vis.quality.offsamples)
        if multisamples is not None:
            model.vis.quality.offsamples = int(multisamples)
        try:
            self._gl, self._context, self.backend = _create_contexts(model, self.width,
                                                                     self.height)
        finally:  # read only when a context is made: later renderers get the model's own
            model.vis.quality.offsamples = samples
        self._any_thread = bool(any_thread)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        # Reversed depth (1 at znear, 0 at zfar) keeps float precision where depth is large.
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=model.ngeom + 100)
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._depth = np.empty((self.height, self.width), dtype=np.float32)
        if self._any_thread:
            _release_current(self._gl)

    def render(self, data: mujoco.MjData, camera: int, depth: bool = False) -> np.ndarray:
        """One frame of `data` seen from camera id `camera` (see `camera_id`)."""
        if self._context is None:
            raise RuntimeError("render() after close()")
        self._camera.fixedcamid = camera
        mujoco.mjv_updateScene(self._model, data, self._option, None, self._camera,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scene)
        # Depth is drawn the way segmentation is (flat colours): the lit pass offsets polygon
        # depth (a constant shift of the depth buffer, 5% at 0.8 m), the flat pass does not.
        # Translucent geoms (goal, hazards) then occupy depth like solid ones.
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = depth
        self._gl.make_current()
        try:
            mujoco.mjr_render(self._rect, self._scene, self._context)
            if not depth:
                mujoco.mjr_readPixels(self._rgb, None, self._rect, self._context)
                return np.flipud(self._rgb).copy()  # OpenGL's first row is the bottom one
            mujoco.mjr_readPixels(None, self._depth, self._rect, self._context)
            return np.flipud(self._metric_depth(self._depth)).copy()
        finally:
            if self._any_thread:
                _release_current(self._gl)

    def _metric_depth(self, buffer: np.ndarray) -> np.ndarray:
        """Depth-buffer values (reversed: 1 near, 0 far) to metres along the view axis."""
        extent = self._model.stat.extent
        near = float(self._model.vis.map.znear * extent)
        far = float(self._model.vis.map.zfar * extent)
        z = buffer.astype(np.float64)
        if self._scene.camera[0].orthographic:
            metres = far - z * (far - near)  # linear between the clipping planes
        else:
            metres = near * far / (near + z * (far - near))  # inverse of the perspective map
        return metres.astype(np.float32)

    def close(self) -> None:
        """Free MuJoCo's render context, then the GL context (idempotent)."""
        if self._context is not None:
            self._gl.make_current()
            self._context.free()
            self._context = None
            self._gl.free()
            if self._any_thread:  # our OSMesa context's free() leaves it current
                _release_current(self._gl)

    def __del__(self) -> None:
        if getattr(self, "_context", None) is not None:
            try:
                self.close()
            except Exception:  # at interpreter exit the EGL display may already be gone
                pass

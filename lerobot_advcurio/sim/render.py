"""Headless offscreen camera that survives model rebuilds.

``mujoco.Renderer`` creates a new GL context per model (~20 ms on llvmpipe); the sim rebuilds its
model every episode (new objects), so this keeps one EGL/OSMesa context per env and only remakes
the cheap per-model MuJoCo render context.

GL state never crosses a process boundary. A forked child inherits the parent's EGL display and
contexts, but not the renderer's threads (here: Mesa llvmpipe's rasterizer threads), so its
first render waits forever on a futex. Hence: each camera remembers the pid that made its context
and, in any other pid, leaves the inherited one alone (no GL calls on it, never freed) and makes its
own; and before every ``os.fork`` (multiprocessing's ``fork`` start method, e.g. gymnasium's
``AsyncVectorEnv``) this process frees its cameras' contexts and terminates the EGL display its
cameras created, so the child starts from no EGL state at all. A per-pid context alone is not
enough: the driver hands the child the same already-initialised display. The cameras remake their
contexts on next use, in parent and child alike.
"""

from __future__ import annotations

import os
import weakref

import mujoco
import numpy as np
from mujoco import gl_context

# cameras of this process (and, after a fork, the parent's ones the child inherited)
_CAMERAS: weakref.WeakSet[OffscreenCamera] = weakref.WeakSet()
# GL objects another process made, inherited through fork: kept alive so that no destructor ever
# calls GL on them here
_INHERITED: list = []
# (pid, display) of the EGL display that this module's cameras had mujoco.egl create
_OWN_DISPLAY: list = [None]


def _egl_module():
    """``mujoco.egl`` when it is the GL backend in use, else None."""
    if getattr(gl_context.GLContext, "__module__", "").startswith("mujoco.egl"):
        import mujoco.egl

        return mujoco.egl
    return None


def _release_for_fork() -> None:
    """``os.fork`` hook: free this process's GL contexts and EGL display before the child copies them."""
    pid = os.getpid()
    released_all = True
    for camera in list(_CAMERAS):
        try:
            camera._release()
        except Exception:  # e.g. current in another thread: leave it, and the display, as they are
            released_all = False
    egl = _egl_module()
    own = _OWN_DISPLAY[0]
    if not released_all or egl is None or own is None or own[0] != pid or egl.EGL_DISPLAY is not own[1]:
        return
    try:
        egl.EGL.eglReleaseThread()
        egl.EGL.eglTerminate(egl.EGL_DISPLAY)  # joins the driver's threads; remade on next use
    except Exception:
        return
    egl.EGL_DISPLAY = None
    _OWN_DISPLAY[0] = None


os.register_at_fork(before=_release_for_fork)


class OffscreenCamera:
    def __init__(self, height: int, width: int):
        self.height, self.width = int(height), int(width)
        self._gl = None
        self._pid: int | None = None  # the process that made self._gl
        self._closed = False
        self._model: mujoco.MjModel | None = None
        self._con: mujoco.MjrContext | None = None
        self._scene: mujoco.MjvScene | None = None
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buffer = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._make_current()
        _CAMERAS.add(self)

    def _make_current(self) -> None:
        """Make this process's GL context of this camera current, making it (and the model's render
        context) first if there is none here: after a fork, or after :func:`_release_for_fork`."""
        if self._closed:
            raise RuntimeError("OffscreenCamera is closed")
        pid = os.getpid()
        if self._gl is not None and self._pid == pid:
            self._gl.make_current()
            return
        if self._pid != pid:  # another process's context and render context: never touch them here
            _INHERITED.extend(obj for obj in (self._gl, self._con) if obj is not None)
            self._gl = self._con = None
        egl = _egl_module()
        fresh_display = egl is not None and egl.EGL_DISPLAY is None
        self._gl = gl_context.GLContext(self.width, self.height)
        self._pid = pid
        if fresh_display and egl.EGL_DISPLAY is not None:
            _OWN_DISPLAY[0] = (pid, egl.EGL_DISPLAY)
        self._gl.make_current()
        if self._model is not None:
            self._new_render_context()

    def _new_render_context(self) -> None:
        self._con = mujoco.MjrContext(self._model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)

    def _release(self) -> None:
        """Free the GL state this process made for this camera; the next use makes it again."""
        if self._gl is None or self._pid != os.getpid():
            return
        self._gl.make_current()
        if self._con is not None:
            self._con.free()
            self._con = None
        self._gl.free()
        self._gl = None

    def set_model(self, model: mujoco.MjModel, camera: str) -> None:
        self._make_current()
        if self._con is not None:
            self._con.free()
            self._con = None
        self._model = model
        self._new_render_context()
        self._scene = mujoco.MjvScene(model, maxgeom=512)
        for flag in (
            mujoco.mjtRndFlag.mjRND_SHADOW,
            mujoco.mjtRndFlag.mjRND_REFLECTION,
            mujoco.mjtRndFlag.mjRND_SKYBOX,
        ):
            self._scene.flags[flag] = False
        self._camera.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self._camera.fixedcamid < 0:
            raise ValueError(f"camera {camera!r} not in the model")

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the current state."""
        if self._model is None:
            raise RuntimeError("OffscreenCamera.set_model must be called before render")
        self._make_current()
        mujoco.mjv_updateScene(
            self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._buffer, None, self._rect, self._con)
        return np.flipud(self._buffer).copy()

    def render_geom_ids(self, data: mujoco.MjData) -> np.ndarray:
        """Which geom each pixel shows: int32 (height, width), the model's geom id, -1 for none.

        MuJoCo's segmentation rendering: every scene geom is drawn flat in a colour that encodes
        its index in the scene (plus one; 0 is the background), with lighting off.
        """
        if self._model is None:
            raise RuntimeError("OffscreenCamera.set_model must be called before render_geom_ids")
        self._make_current()
        mujoco.mjv_updateScene(
            self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        flags = (mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR)
        for flag in flags:
            self._scene.flags[flag] = True
        try:
            mujoco.mjr_render(self._rect, self._scene, self._con)
            mujoco.mjr_readPixels(self._buffer, None, self._rect, self._con)
        finally:
            for flag in flags:
                self._scene.flags[flag] = False
        colour = np.flipud(self._buffer).astype(np.int64)
        code = colour[..., 0] + (colour[..., 1] << 8) + (colour[..., 2] << 16)  # scene index + 1
        lookup = np.full(self._scene.ngeom + 1, -1, dtype=np.int32)
        for i in range(self._scene.ngeom):
            g = self._scene.geoms[i]
            if g.segid >= 0 and g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[g.segid + 1] = g.objid
        return lookup[np.clip(code, 0, self._scene.ngeom)]

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        _CAMERAS.discard(self)
        if self._pid == os.getpid():
            self._release()
        else:  # made by another process (inherited through fork): drop without GL calls
            _INHERITED.extend(obj for obj in (self._gl, self._con) if obj is not None)
        self._gl = self._con = None

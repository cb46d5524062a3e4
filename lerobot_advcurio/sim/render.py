"""Headless offscreen camera that survives model rebuilds.

``mujoco.Renderer`` creates a new GL context per model (~20 ms on llvmpipe); the sim rebuilds its
model every episode (new objects), so this keeps one EGL/OSMesa context per env and only remakes
the cheap per-model MuJoCo render context.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco import gl_context

class OffscreenCamera:
    def __init__(self, height: int, width: int):
        self.height, self.width = int(height), int(width)
        self._gl = gl_context.GLContext(self.width, self.height)
        self._gl.make_current()
        self._model: mujoco.MjModel | None = None
        self._con: mujoco.MjrContext | None = None
        self._scene: mujoco.MjvScene | None = None
        self._option = mujoco.MjvOption()
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buffer = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def set_model(self, model: mujoco.MjModel, camera: str) -> None:
        self._gl.make_current()
        if self._con is not None:
            self._con.free()
        self._model = model
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scene = mujoco.MjvScene(model, maxgeom=512)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SKYBOX):
            self._scene.flags[flag] = False
        self._camera.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self._camera.fixedcamid < 0:
            raise ValueError(f"camera {camera!r} not in the model")

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """RGB image (height, width, 3) uint8 of the current state."""
        if self._model is None:
            raise RuntimeError("OffscreenCamera.set_model must be called before render")
        self._gl.make_current()
        mujoco.mjv_updateScene(
            self._model, data, self._option, None, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._buffer, None, self._rect, self._con)
        return np.flipud(self._buffer).copy()

    def close(self) -> None:
        if self._con is not None:
            self._gl.make_current()
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

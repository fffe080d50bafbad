"""Offscreen frames of the ``track`` camera from a renderer made once and reused (SPEC §1).

dm_control's ``physics.render()`` builds a new scene and camera on every call (3.5 ms a 64x64
frame here); a persistent ``mujoco.Renderer`` with multisampling off renders one in about 0.8 ms.
One renderer serves any number of MjData of the same model structure: the scene is rebuilt from
the data's kinematics, so environments that only differ in their target position can share it.
"""

from __future__ import annotations

import logging

import mujoco
import numpy as np

from dyne_envs._gl import require_rendering

log = logging.getLogger(__name__)
_renderer_logged = False

CAMERA = "track"


def _log_gl_renderer_once(backend: str) -> None:
    global _renderer_logged
    if _renderer_logged:
        return
    _renderer_logged = True
    try:
        from OpenGL import GL

        name = GL.glGetString(GL.GL_RENDERER)
        name = name.decode() if isinstance(name, bytes) else str(name)
    except Exception as error:  # the query is informative only; rendering itself worked
        name = f"unknown ({error})"
    # EGL silently falls back to a software rasterizer; this line tells which one runs.
    log.info("MuJoCo rendering with MUJOCO_GL=%s, GL_RENDERER=%s", backend, name)


class FrameRenderer:
    """Renders RGB frames (H, W, 3) uint8 of one camera for MjData of one model."""

    def __init__(self, model: mujoco.MjModel, height: int = 64, width: int = 64, camera=CAMERA):
        self._renderer = None
        backend = require_rendering()
        self.height, self.width, self.camera = height, width, camera
        self._renderer = mujoco.Renderer(model, height=height, width=width)
        self._log_backend = backend

    def render(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """One frame of ``data``; written into ``out`` (H, W, 3) uint8 when given."""
        self._renderer.update_scene(data, camera=self.camera)
        frame = self._renderer.render(out=out)
        _log_gl_renderer_once(self._log_backend)
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __del__(self):
        self.close()

"""Choose MuJoCo's OpenGL backend before mujoco or dm_control is imported.

Both libraries read ``MUJOCO_GL`` once, at import. On a machine without a display the default
backend (GLFW) prints "DISPLAY missing" warnings and cannot render, so a headless machine gets EGL
when libEGL is installed, else OSMesa. A user's own ``MUJOCO_GL`` always wins.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

# Backend -> the shared library it needs and the Debian package that provides it.
_HEADLESS_BACKENDS = {"egl": ("EGL", "libegl1"), "osmesa": ("OSMesa", "libosmesa6")}


def _has_display() -> bool:
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def configure_gl_backend() -> str | None:
    """Set ``MUJOCO_GL`` (and PyOpenGL's platform) for this process; return the backend name.

    Returns None when no display and no headless library exist: physics still works, and the
    first renderer raises :class:`HeadlessRenderingError` naming what to install.
    """
    backend = os.environ.get("MUJOCO_GL")
    if backend is None:
        if _has_display():
            return "glfw"
        backend = next(
            (
                name
                for name, (lib, _) in _HEADLESS_BACKENDS.items()
                if ctypes.util.find_library(lib)
            ),
            None,
        )
        if backend is None:
            # Without this, mujoco would still try GLFW and warn about DISPLAY at import time.
            os.environ["MUJOCO_GL"] = "disable"
            return None
        os.environ["MUJOCO_GL"] = backend
    if backend in _HEADLESS_BACKENDS:
        os.environ.setdefault("PYOPENGL_PLATFORM", backend)
        _rebind_loaded_mujoco(backend)
    return None if backend == "disable" else backend


def _rebind_loaded_mujoco(backend: str) -> None:
    """Point an already imported mujoco at the headless context class.

    Some libraries (torchrl among them) import mujoco before us; mujoco then picked GLFW, which
    cannot render without a display. Its renderer looks the class up at construction time.
    """
    module = sys.modules.get("mujoco.rendering.classic.gl_context")
    if module is None:
        return
    if backend == "egl":
        from mujoco.egl import GLContext
    else:
        from mujoco.osmesa import GLContext
    module.GLContext = GLContext


class HeadlessRenderingError(RuntimeError):
    """No OpenGL backend is usable on this machine."""


def require_rendering() -> str:
    """Return the active backend, or raise one clear error saying how to get one."""
    backend = os.environ.get("MUJOCO_GL") or ("glfw" if _has_display() else None)
    if backend in (None, "disable"):
        raise HeadlessRenderingError(
            "Pixel observations need OpenGL, and this machine has no display, no EGL and no "
            "OSMesa. Install one of them (Debian/Ubuntu: `apt-get install libegl1` for EGL or "
            "`apt-get install libosmesa6` for OSMesa), or set MUJOCO_GL to a working backend."
        )
    return backend

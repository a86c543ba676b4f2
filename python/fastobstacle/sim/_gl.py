"""Choosing MuJoCo's OpenGL back end before ``mujoco`` is imported.

MuJoCo reads ``MUJOCO_GL`` once, when the ``mujoco`` module is first imported, and PyOpenGL fixes its
platform (``PYOPENGL_PLATFORM``) the same way; neither can be changed afterwards in the same process. So the
sim package must decide before its first ``import mujoco``. A value the user set is always kept.

Order of preference for a headless machine: EGL (Mesa's ``libEGL_mesa`` renders with llvmpipe on the CPU,
or a GPU driver's EGL where there is one), then OSMesa (pure software, slower). If neither library can be
loaded, nothing is set and MuJoCo falls back to GLFW, which needs a display.
"""

from __future__ import annotations

import ctypes
import glob
import logging
import os
import sys

log = logging.getLogger("fastobstacle.sim")

# Where glvnd looks for EGL vendor libraries (Mesa's libEGL_mesa, NVIDIA's libEGL_nvidia): libEGL.so.1
# alone is only the dispatcher and cannot create a context without one of them.
_EGL_VENDOR_DIRS = ("/usr/share/glvnd/egl_vendor.d", "/etc/glvnd/egl_vendor.d", "/usr/local/share/glvnd/egl_vendor.d")


def _loadable(*names: str) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            continue
    return False


def _egl_available() -> bool:
    if not _loadable("libEGL.so.1", "libEGL.so"):
        return False
    has_vendor_file = any(glob.glob(os.path.join(d, "*.json")) for d in _EGL_VENDOR_DIRS)
    return has_vendor_file or _loadable("libEGL_mesa.so.0", "libEGL_nvidia.so.0")


def _osmesa_available() -> bool:
    return _loadable("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")


def choose_backend() -> str | None:
    """Sets ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM`` to match) unless the user already chose; returns the
    back end in force, or ``None`` when MuJoCo is left to its own default."""
    user = os.environ.get("MUJOCO_GL")
    if user:
        return user.lower()
    platform = os.environ.get("PYOPENGL_PLATFORM", "").lower()
    if platform in ("egl", "osmesa"):
        # PyOpenGL was pinned to a platform by the user; MuJoCo must use the same one.
        os.environ["MUJOCO_GL"] = platform
        return platform
    if "mujoco" in sys.modules:
        # Too late for the variable: mujoco has read it (empty) already and picked GLFW. The renderer asks
        # context_class() instead, which can still load the EGL or OSMesa context directly.
        global _LATE
        _LATE = True
        return None
    if _egl_available():
        backend = "egl"
    elif _osmesa_available():
        backend = "osmesa"
    else:
        log.warning("neither EGL nor OSMesa could be loaded; MuJoCo will try GLFW, which needs a display. "
                    "On Debian/Ubuntu: apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1")
        return None
    os.environ["MUJOCO_GL"] = backend
    # PyOpenGL must agree with MuJoCo, or its first GL call goes to the wrong library.
    os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    log.debug("MUJOCO_GL=%s", backend)
    return backend


def context_class() -> type:
    """The ``GLContext`` class to render with."""
    import mujoco

    if _LATE:
        try:
            if _egl_available():
                from mujoco.egl import GLContext
                return GLContext
            if _osmesa_available():
                from mujoco.osmesa import GLContext
                return GLContext
        except ImportError as exc:  # PyOpenGL already pinned to another platform
            log.warning("mujoco was imported before fastobstacle.sim and EGL/OSMesa cannot be loaded now (%s); "
                        "using MuJoCo's default GL context. Import fastobstacle.sim first, or set MUJOCO_GL=egl.", exc)
    return mujoco.GLContext


_LATE = False
BACKEND = choose_backend()

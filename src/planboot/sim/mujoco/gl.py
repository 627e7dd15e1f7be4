"""MuJoCo's OpenGL back end, chosen before ``mujoco`` is imported (it reads ``MUJOCO_GL`` then).

MuJoCo's Python package imports the back end named by ``MUJOCO_GL`` at import time, so a missing
OSMesa library with ``MUJOCO_GL=osmesa`` makes ``import mujoco`` itself fail, physics included.
:func:`configure_gl` therefore sets ``MUJOCO_GL`` (and ``PYOPENGL_PLATFORM``, which PyOpenGL reads)
only to a back end whose library is installed, and :func:`import_mujoco` turns a failing import
into one line naming the fix.
"""

from __future__ import annotations

import ctypes.util
import os
import sys

from planboot.errors import PlanbootError

INSTALL_HINT = ("install OSMesa (Debian/Ubuntu: apt-get install libosmesa6) and run with "
                "MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa (planboot sets both when they are unset)")


class MujocoUnavailable(PlanbootError):
    """MuJoCo, or its headless renderer, cannot be used on this machine."""


def _library(name: str) -> bool:
    return ctypes.util.find_library(name) is not None


# set by configure_gl: mujoco was imported before planboot could choose its back end; planboot found
# no GL library and disabled rendering itself
IMPORTED_FIRST = False
CHOSE_DISABLE = False


def configure_gl() -> str:
    """Choose the headless back end if the user has not: ``osmesa`` when libOSMesa is installed,
    else ``egl`` when libEGL is, else ``disable`` (no rendering; physics still works). Returns the
    back end in force. Does nothing once ``mujoco`` is imported (its choice is made then)."""
    global IMPORTED_FIRST, CHOSE_DISABLE
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if "mujoco" in sys.modules:
        IMPORTED_FIRST = True
        return ""
    if _library("OSMesa"):
        gl = "osmesa"
    elif _library("EGL"):
        gl = "egl"
    else:
        gl = "disable"
        CHOSE_DISABLE = True
    os.environ["MUJOCO_GL"] = gl
    if gl in ("osmesa", "egl"):
        os.environ.setdefault("PYOPENGL_PLATFORM", gl)
    return gl


def render_hint() -> str:
    """What to do when MuJoCo cannot render."""
    if IMPORTED_FIRST:
        return ("mujoco was imported before planboot.sim.mujoco with MUJOCO_GL unset, so it chose a "
                "windowed back end: set MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa, or import "
                "planboot.sim.mujoco first; " + INSTALL_HINT)
    return INSTALL_HINT


def import_mujoco():
    """``import mujoco``, a failure as one :class:`MujocoUnavailable` line."""
    try:
        import mujoco
    except ImportError as e:
        if getattr(e, "name", None) == "mujoco":
            raise MujocoUnavailable('the MuJoCo engine needs the mujoco package: pip install "planboot[mujoco]"') from None
        raise MujocoUnavailable(f"import mujoco failed with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} "
                                f"({type(e).__name__}: {e}); {INSTALL_HINT}") from None
    except (AttributeError, RuntimeError, OSError) as e:  # PyOpenGL without its library, a bad MUJOCO_GL
        raise MujocoUnavailable(f"import mujoco failed with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r} "
                                f"({type(e).__name__}: {e}); {INSTALL_HINT}") from None
    return mujoco

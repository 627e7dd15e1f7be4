"""MuJoCo's OpenGL back end, chosen when ``mujoco`` is imported (it reads ``MUJOCO_GL`` then, and
PyOpenGL reads ``PYOPENGL_PLATFORM``), and only for that import.

MuJoCo's Python package imports the back end named by ``MUJOCO_GL`` at import time, so a missing
OSMesa library with ``MUJOCO_GL=osmesa`` makes ``import mujoco`` itself fail, physics included.
:func:`choose_gl` therefore picks a back end whose library is installed (the user's ``MUJOCO_GL``
whenever it is set), :func:`import_mujoco` imports mujoco inside :func:`gl_environment` (the two
variables set for the import, ``os.environ`` as it was afterwards: child processes and the user's
own libraries see the user's environment) and turns a failing import into one line naming the fix.
"""

from __future__ import annotations

import contextlib
import ctypes.util
import os
import sys
from collections.abc import Iterator

from planboot._environ import restored_environ
from planboot.errors import PlanbootError

INSTALL_HINT = (
    "install OSMesa (Debian/Ubuntu: apt-get install libosmesa6) and run with "
    "MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa (planboot chooses it when MUJOCO_GL is unset)"
)
DISABLED = ("disable", "disabled", "off", "false", "0")  # MUJOCO_GL values that turn rendering off


class MujocoUnavailable(PlanbootError):
    """MuJoCo, or its headless renderer, cannot be used on this machine."""


def _library(name: str) -> bool:
    return ctypes.util.find_library(name) is not None


# set by import_mujoco: mujoco was imported before planboot could choose its back end; planboot found
# no GL library and disabled rendering itself; the MUJOCO_GL mujoco was imported with
IMPORTED_FIRST = False
CHOSE_DISABLE = False
BACKEND: str | None = None


def choose_gl() -> str:
    """The back end to import mujoco with: the user's ``MUJOCO_GL`` if set, else ``osmesa`` when
    libOSMesa is installed, else ``egl`` when libEGL is, else ``disable`` (no rendering; physics
    still works). Changes nothing."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if _library("OSMesa"):
        return "osmesa"
    if _library("EGL"):
        return "egl"
    return "disable"


@contextlib.contextmanager
def gl_environment(gl: str) -> Iterator[None]:
    """``MUJOCO_GL=gl`` (and ``PYOPENGL_PLATFORM=gl`` for osmesa and egl, unless set) inside the
    block; ``os.environ``'s two variables as they were after it."""
    with restored_environ(("MUJOCO_GL", "PYOPENGL_PLATFORM")):
        os.environ["MUJOCO_GL"] = gl
        if gl in ("osmesa", "egl"):
            os.environ.setdefault("PYOPENGL_PLATFORM", gl)
        yield


def render_hint() -> str:
    """What to do when MuJoCo cannot render."""
    if IMPORTED_FIRST:
        return (
            "mujoco was imported before planboot.sim.mujoco with MUJOCO_GL unset, so it chose a "
            "windowed back end: set MUJOCO_GL=osmesa PYOPENGL_PLATFORM=osmesa, or import "
            "planboot.sim.mujoco first; " + INSTALL_HINT
        )
    return INSTALL_HINT


def import_mujoco():
    """``import mujoco`` with the back end of :func:`choose_gl` (set for the import only), a failure
    as one :class:`MujocoUnavailable` line; mujoco as it is if something imported it first."""
    global IMPORTED_FIRST, CHOSE_DISABLE, BACKEND
    if "mujoco" in sys.modules:
        if BACKEND is None:  # imported by someone else: its choice was made then
            IMPORTED_FIRST = not os.environ.get("MUJOCO_GL")
            BACKEND = os.environ.get("MUJOCO_GL", "")
        return sys.modules["mujoco"]
    gl = choose_gl()
    try:
        with gl_environment(gl):
            import mujoco  # optional: the mujoco extra; imported here so that the back end is chosen first
    except ImportError as e:
        if getattr(e, "name", None) == "mujoco":
            raise MujocoUnavailable(
                'the MuJoCo engine needs the mujoco package: pip install "planboot[mujoco]"'
            ) from None
        raise MujocoUnavailable(
            f"import mujoco failed with MUJOCO_GL={gl!r} ({type(e).__name__}: {e}); {INSTALL_HINT}"
        ) from None
    except (AttributeError, RuntimeError, OSError) as e:  # PyOpenGL without its library, a bad MUJOCO_GL
        raise MujocoUnavailable(
            f"import mujoco failed with MUJOCO_GL={gl!r} ({type(e).__name__}: {e}); {INSTALL_HINT}"
        ) from None
    BACKEND, CHOSE_DISABLE = gl, gl == "disable" and not os.environ.get("MUJOCO_GL")
    return mujoco


def rendering_disabled() -> bool:
    """mujoco was imported with a ``MUJOCO_GL`` that turns rendering off."""
    return (BACKEND if BACKEND is not None else os.environ.get("MUJOCO_GL", "")).lower().strip() in DISABLED

"""Headless images of a MuJoCo model: one ``mujoco.Renderer`` per image size, seen through a free
camera placed as PyBullet's ``computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch)``
places its (MuJoCo's azimuth is PyBullet's yaw + 90°). Used by the MuJoCo engine and by the suites'
engines (``planboot.suites``), whose models are the suites'.

A renderer left to the garbage collector after the GL modules are torn down prints ignored
AttributeErrors from MuJoCo's destructors, so every open set is closed at interpreter exit.
"""

from __future__ import annotations

import atexit
import weakref

import numpy as np

from planboot.sim.mujoco import gl
from planboot.sim.mujoco.gl import MujocoUnavailable, import_mujoco, render_hint

mujoco = import_mujoco()

_OPEN: weakref.WeakSet[Renderers] = weakref.WeakSet()


@atexit.register
def _close_all() -> None:
    for r in list(_OPEN):
        r.close()


class Renderers:
    """The renderers of ``model``, made on first use per (width, height)."""

    def __init__(self, model):
        self.model = model
        self._by_size: dict[tuple[int, int], object] = {}

    def image(self, data, width: int, height: int, target, distance: float, yaw: float, pitch: float) -> np.ndarray:
        """An RGB image (height, width, 3) uint8 of ``data``; :class:`MujocoUnavailable` (one line
        naming the fix) when MuJoCo cannot render here."""
        if gl.rendering_disabled() or not hasattr(mujoco, "GLContext"):
            why = "no OSMesa or EGL library was found" if gl.CHOSE_DISABLE else f"MUJOCO_GL={gl.BACKEND!r} disables it"
            raise MujocoUnavailable(f"MuJoCo cannot render: {why}; {render_hint()}")
        key = (int(width), int(height))
        renderer = self._by_size.get(key)
        if renderer is None:
            vis = self.model.vis.global_  # the offscreen buffer, allocated with the renderer: large enough
            vis.offwidth, vis.offheight = max(vis.offwidth, key[0]), max(vis.offheight, key[1])
            try:
                renderer = mujoco.Renderer(self.model, height=key[1], width=key[0])
            except Exception as e:  # the GL context: a missing or broken OSMesa/EGL
                msg = " ".join(str(e).split())
                raise MujocoUnavailable(f"MuJoCo cannot render ({type(e).__name__}: {msg}); {render_hint()}") from None
            self._by_size[key] = renderer
            _OPEN.add(self)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = list(target)
        cam.distance = float(distance)
        cam.azimuth = float(yaw) + 90.0
        cam.elevation = float(pitch)
        renderer.update_scene(data, camera=cam)
        return renderer.render().copy()

    def close(self) -> None:
        for r in self._by_size.values():
            try:
                r.close()
            except Exception:  # pragma: no cover - best effort at teardown
                pass
        self._by_size = {}
        _OPEN.discard(self)

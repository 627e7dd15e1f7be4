"""PyBullet, imported once without the build-time banner its C extension prints on stderr.

The banner would otherwise precede every one-line CLI error. Import pybullet from here:
``from planboot._bullet import pybullet as p``.
"""

import os
import sys


def _import_quietly():
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 2)
    try:
        import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)
    return pybullet


pybullet = _import_quietly()


def load_urdf(path, *args, key: str = "urdf", **kwargs) -> int:
    """``pybullet.loadURDF``, with its refusal as a :class:`TaskError` naming the task-file ``key``.

    ``kinematics.urdf.parse_urdf`` checks what PyBullet needs at load time, so this is the second
    line: a URDF PyBullet still refuses gets one line instead of a traceback."""
    from planboot.errors import TaskError

    try:
        return pybullet.loadURDF(str(path), *args, **kwargs)
    except pybullet.error as e:
        raise TaskError(f"{key}: PyBullet cannot load {str(path)!r} ({e}); expected a URDF it can read") from None


class BulletClient:
    """Owns one PyBullet physics client (``self.client``): ``close()`` disconnects it once; usable as
    a context manager, and closed when garbage-collected."""

    client: int | None = None

    def close(self) -> None:
        if self.client is not None and pybullet.isConnected(self.client):
            pybullet.disconnect(self.client)
        self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass

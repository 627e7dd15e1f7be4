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

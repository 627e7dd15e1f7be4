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

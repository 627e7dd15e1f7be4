"""The low PyBullet helpers, shared by the PyBullet engine (``sim.bullet``) and the planner's
PyBullet scene (``planning.scene``), so that neither imports the other.

PyBullet is imported once here, without the build-time banner its C extension prints on stderr
(the banner would otherwise precede every one-line CLI error): ``from planboot._bullet import
pybullet as p``. :func:`load_urdf` loads a URDF with PyBullet's refusals and warnings as planboot's
own; :class:`BulletClient` owns a client; :func:`rpy_to_quat` and :func:`joint_index_map` are the
frame and name helpers both sides need. :mod:`planboot._bullet.objects` loads the task's object
and fixtures.
"""

import contextlib
import logging
import os
import re
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from planboot.errors import TaskError
from planboot.kinematics.urdf import UrdfError, with_massless_frames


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


log = logging.getLogger("planboot")

# What this process already said about a URDF: each warning is given once, not once per load (the
# simulator and the planner's scene load the same files many times).
_WARNED: set[str] = set()

_MESSAGE = re.compile(r"b3(?:Warning|Error)\[[^\]]*\]:\s*|b3Printf:\s*")


@contextlib.contextmanager
def c_output():
    """Capture what C code writes to file descriptors 1 and 2 (PyBullet's ``b3Warning`` and
    ``b3Printf`` lines, which Python's ``sys.stdout``/``sys.stderr`` never see) into a temporary file;
    yields a list that holds the captured text once the block has ended."""
    import ctypes

    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    sys.stderr.flush()
    libc.fflush(None)
    out: list[str] = []
    with tempfile.TemporaryFile() as tmp:
        saved = [os.dup(1), os.dup(2)]
        try:
            os.dup2(tmp.fileno(), 1)
            os.dup2(tmp.fileno(), 2)
            yield out
        finally:
            libc.fflush(None)  # C's stdio buffers what it prints into a file: flush it before restoring
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))


def bullet_messages(text: str, urdf: str) -> list[str]:
    """PyBullet's captured output while loading ``urdf``, as planboot's one-line warnings.

    PyBullet writes ``b3Warning[file,line]:\n<message>`` without line ends, and says which link a
    warning is about in the next message: "No inertial data for link ..." followed by the link name."""
    parts = [p.strip() for p in _MESSAGE.split(text)]
    parts = [" ".join(p.split()) for p in parts if p.strip()]
    name = Path(urdf).name
    out, i = [], 0
    while i < len(parts):
        msg = parts[i]
        if msg.startswith("No inertial data for link") and i + 1 < len(parts):
            out.append(
                f"URDF {name} link {parts[i + 1]!r} has no <inertial> and is not on a fixed joint: PyBullet "
                "gives it a mass of 1 kg (add an <inertial> with its real mass to the link)"
            )
            i += 2
            continue
        out.append(f"URDF {name}: PyBullet says: {msg}")
        i += 1
    return out


def load_urdf(path, *args, key: str = "urdf", **kwargs) -> int:
    """``pybullet.loadURDF``, with its refusal as a :class:`TaskError` naming the task-file ``key``.

    ``kinematics.urdf.parse_urdf`` checks what PyBullet needs at load time, so this is the second
    line: a URDF PyBullet still refuses gets one line instead of a traceback.

    Links without ``<inertial>`` on fixed joints are loaded as massless frames
    (``kinematics.urdf.with_massless_frames``), as the URDF specification has them, instead of
    PyBullet's 1 kg. PyBullet's C-level output during the load never reaches the terminal: each of its
    messages becomes one ``logging`` warning of the ``planboot`` logger naming the URDF (and the link),
    given once per process."""
    fixed = bool(kwargs.get("useFixedBase", False))
    try:
        load = with_massless_frames(path, fixed_base=fixed).path
    except (UrdfError, ET.ParseError, OSError):
        load = Path(path)  # let PyBullet refuse it in its own words
    error = None
    with c_output() as captured:
        try:
            body = pybullet.loadURDF(str(load), *args, **kwargs)
        except pybullet.error as e:
            error = e
    for line in bullet_messages(captured[0], str(path)):
        if line not in _WARNED:
            _WARNED.add(line)
            log.warning("planboot: %s", line)
    if error is not None:
        raise TaskError(f"{key}: PyBullet cannot load {str(path)!r} ({error}); expected a URDF it can read")
    return body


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


def rpy_to_quat(rpy) -> np.ndarray:
    """Quaternion (x, y, z, w) of roll-pitch-yaw angles, as PyBullet composes them."""
    return np.array(pybullet.getQuaternionFromEuler(list(rpy)))


def joint_index_map(client: int, body: int) -> tuple[dict[str, int], dict[str, int]]:
    """Joint name -> index and link name -> index (the base link is -1) of a loaded body."""
    joints, links = {}, {}
    base = pybullet.getBodyInfo(body, physicsClientId=client)[0].decode()
    links[base] = -1
    for j in range(pybullet.getNumJoints(body, physicsClientId=client)):
        info = pybullet.getJointInfo(body, j, physicsClientId=client)
        joints[info[1].decode()] = j
        links[info[12].decode()] = j
    return joints, links

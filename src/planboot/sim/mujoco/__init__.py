"""The MuJoCo engine: the task's scene simulated by MuJoCo behind :class:`planboot.sim.engine.Engine`.

``MujocoEngine(task, gui=False)`` loads the same URDFs as the PyBullet engine (``scene``), follows
velocity commands with at most the task's effort limits (a velocity-driven joint tied to each arm
joint by a tendon whose friction loss is the effort limit: see ``scene``), and renders headless with
OSMesa or EGL. Needs the ``mujoco`` extra (``pip install "planboot[mujoco]"``) and, for
``camera_image``, an OSMesa library (Debian: ``apt-get install libosmesa6``).

Importing this package chooses MuJoCo's OpenGL back end before ``mujoco`` is imported, unless the
user already chose one (``MUJOCO_GL``): OSMesa if its library is installed, else EGL if that is,
else none (physics works; ``camera_image`` then raises one line saying what to install).
"""

from planboot.sim.mujoco.gl import configure_gl

configure_gl()

__all__ = ["MujocoEngine"]


def __getattr__(name: str):
    # imported on first use, so that importing this package (which only sets the GL back end)
    # works where mujoco is not installed, and the failure is the engine's one-line error
    if name == "MujocoEngine":
        from planboot.sim.mujoco.engine import MujocoEngine

        return MujocoEngine
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

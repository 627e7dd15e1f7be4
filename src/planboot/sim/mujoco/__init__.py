"""The MuJoCo engine: the task's scene simulated by MuJoCo behind :class:`planboot.sim.engine.Engine`.

``MujocoEngine(task, gui=False)`` loads the same URDFs as the PyBullet engine (``scene``), follows
velocity commands with at most the task's effort limits (a velocity-driven joint tied to each arm
joint by a tendon whose friction loss is the effort limit: see ``scene``), and renders headless with
OSMesa or EGL. Needs the ``mujoco`` extra (``pip install "planboot[mujoco]"``) and, for
``camera_image``, an OSMesa library (Debian: ``apt-get install libosmesa6``).

Importing this package imports ``mujoco`` (when it is installed) with a headless OpenGL back end,
unless the user already chose one (``MUJOCO_GL``): OSMesa if its library is installed, else EGL if
that is, else none (physics works; ``camera_image`` then raises one line saying what to install).
MuJoCo reads its back end when it is imported, so a later ``import mujoco`` (gymnasium-robotics',
or yours) gets this one. ``MUJOCO_GL`` and ``PYOPENGL_PLATFORM`` are set for that import only:
``os.environ`` is left as it was (``planboot.sim.mujoco.gl``).
"""

from planboot.sim.mujoco.gl import MujocoUnavailable, import_mujoco

try:
    import_mujoco()
except MujocoUnavailable:
    pass  # not installed, or not importable here: the engine raises this same line when it is made

__all__ = ["MujocoEngine"]


def __getattr__(name: str):
    # imported on first use, so that importing this package (which only imports mujoco with its GL
    # back end) works where mujoco is not installed, and the failure is the engine's one-line error
    if name == "MujocoEngine":
        from planboot.sim.mujoco.engine import MujocoEngine  # optional: mujoco

        return MujocoEngine
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

"""The engine seam: what the env, the rollouts and rendering need from a physics engine.

An *engine* holds the ground truth of one task: the robot (fixed base, with its tool), the
fixtures and the object, stepped at ``task.sim.physics_hz``. :class:`Engine` is the whole interface;
:func:`make_engine` builds the task's (``[sim] engine``, default ``"bullet"``). Nothing above this
seam (``sim.env``, ``experiments``) imports an engine's package; the planner never sees an engine
(it has its own model of the scene, ``planning.model``). The engines are named in
``planboot.registry.ENGINES`` (name -> class, imported when one is made); an engine's own settings
are its table of the task file (``[sim.bullet]``, ``[sim.mujoco]``). A suite's task has its suite's
engine (``planboot.suites``, above this seam), handed down as an :data:`EngineFactory`.

Units: radians (metres for a prismatic joint), rad/s, seconds; q_O in the object joint's own units
(or, for a free object, metres along its axis from its rest pose).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol, runtime_checkable

import numpy as np

from planboot import registry
from planboot.errors import TaskError

if TYPE_CHECKING:
    from planboot.tasks.spec import TaskSpec

ENGINES = tuple(registry.ENGINES)  # names accepted by [sim] engine; each is a package under planboot.sim


@runtime_checkable
class Engine(Protocol):
    """The ground-truth simulation of a task, as the env uses it."""

    task: TaskSpec
    n_joints: int  # arm joints: the chain from the base to robot.ee_link

    def reset(self, q_robot: np.ndarray | None = None, q_object: float | None = None) -> None:
        """Robot and object at rest in the given configuration (defaults: robot.home, object.start),
        and a zero velocity command."""

    def place(self, task: TaskSpec) -> None:
        """Move the object (its base; a free object's rest pose) and the fixtures to where ``task`` puts
        them (the engine's own task with only object.base_position / object.base_rpy and
        fixtures[i].base_position / base_rpy changed), without rebuilding the world; the next
        ``reset()`` starts the episode there. ``task``'s robot, object model and fixtures' URDFs
        are the engine's own (not checked). ``task`` becomes the engine's ``task``."""

    def command_velocity(self, qd: np.ndarray) -> None:
        """Joint-velocity command for the arm (already clipped by the caller), followed by force-limited
        motors applying at most ``robot.effort_limits``; held until the next command."""

    def step(self, n: int = 1) -> None:
        """``n`` physics steps of ``1 / physics_hz`` s."""

    def robot_q(self) -> np.ndarray:
        """(n_joints,) arm joint positions."""

    def object_q(self) -> float:
        """q_O."""

    def object_left_rest(self) -> bool | None:
        """A free object: has it left its rest support (the ball the tee)? None for an articulated one."""

    def success(self) -> bool | None:
        """The engine's own success criterion for the episode so far (a suite's bookkeeping), or None:
        no criterion of its own, planboot's applies (``sim.env.is_success`` on q_O)."""

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) position limits of the arm joints, as the engine enforces them."""

    def object_sane_range(self) -> tuple[float, float]:
        """The q_O interval outside which the simulation has failed (see ``sim.env``)."""

    def object_escaped(self) -> str | None:
        """What went wrong if a free object was ejected or fell through the floor, else None."""

    def camera_image(
        self,
        width: int = 480,
        height: int = 360,
        target=None,
        distance: float = 1.6,
        yaw: float = 50.0,
        pitch: float = -30.0,
    ) -> np.ndarray:
        """An RGB image (height, width, 3) uint8, rendered headless."""

    def close(self) -> None:
        """Release the engine's resources; the object is unusable afterwards."""


def engine_class(name: str) -> type:
    """The class of engine ``name`` (imports its package, not its simulator's scene).

    Raises :class:`TaskError` for an unknown name, and for an engine whose package or simulator is
    not installed, with the command that installs it."""
    if name not in registry.ENGINES:
        raise TaskError(f"sim.engine: got {name!r}; expected one of {', '.join(ENGINES)}")
    module, _, attr = registry.ENGINES[name].partition(":")
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as e:
        missing = e.name or ""
        ours = missing.startswith("planboot.") and not module.startswith(missing)
        if ours:  # a module of planboot itself is missing: a bug, not an install
            raise
        extra = registry.ENGINE_EXTRAS.get(name)
        how = f'pip install -c constraints.txt -e ".[{extra}]"' if extra else "reinstall planboot"
        raise TaskError(f"sim.engine: {name!r} is not installed (no module {missing!r}); {how}") from None
    return getattr(mod, attr)


def make_engine(task: TaskSpec, *, gui: bool = False) -> Engine:
    """The engine ``task.sim.engine`` names (``registry.ENGINES``), holding a planboot task's scene
    (its URDFs) at its start state. A suite's task is stepped in the suite's own env, behind this
    protocol: its engine is its suite's (``planboot.suites.of(task).make_engine``), which
    ``sim.env.PlanbootEnv`` takes as ``engine=``."""
    if not task.robot.urdf:
        raise TaskError(
            f"robot.urdf: task {task.name!r} has none, its scene is its suite's; its engine is the "
            "suite's: PlanbootEnv(task, engine=planboot.suites.of(task).make_engine), or "
            "planboot.suites.make_env(task)"
        )
    return engine_class(task.sim.engine)(task, gui=gui)


# what builds a task's engine: make_engine, or a suite's (planboot.suites.base.Suite.make_engine)
EngineFactory = Callable[..., Engine]

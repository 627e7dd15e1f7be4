"""The planner's model seam: what Algorithm 2 asks of the robot and the scene it believes in.

The planner never sees the engine (the ground truth, ``sim``). It plans on its own model: the
robot's kinematics (the robot knows itself) and the fixtures and object at their *estimated*
placement, for forward kinematics, Jacobians and collision queries. :class:`PlannerModel` is the
whole of that interface as ``planning.robot_path``, ``planning.grasp`` and ``kinematics.ik`` use
it; :func:`make_planner_model` builds a planboot task's (URDFs): PyBullet's
(``planning.scene.PlanningScene``: a DIRECT client of its own, never stepped). A suite's task is
planned on MuJoCo's (``planning.mujoco_scene.MujocoScene``, on a copy of the suite's model), which
its suite builds (``planboot.suites``).

:class:`PlannerWorld` is what the planner asks of whoever knows the task's world: its model, its
object's kinematics and its arm's joints. The planner's functions take one (``world=``;
``planning.demos``); :data:`URDF` is planboot's own (URDF files), the default, and a suite
(``planboot.suites.Suite``, which sits above the planner and is never imported here) is another.

Units: radians (metres for a prismatic joint), metres; quaternions (x, y, z, w).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from planboot.errors import TaskError
from planboot.kinematics.object_model import ObjectModel
from planboot.kinematics.urdf import parse_urdf
from planboot.planning.part import LinkGeometry, ToolShape  # light: PyBullet only when queried
from planboot.planning.reach import ArmReach
from planboot.tasks.spec import TaskSpec

# One contact of a collision query: (robot link, other body, its link, signed distance in m; < 0 is
# penetration). The ids are the model's own; only the model turns them into words (contact_words).
Contact = tuple[int, int, int, float]


@runtime_checkable
class ArmKinematics(Protocol):
    """The arm as the IK and the path planner use it: the chain from the base to ``robot.ee_link``.

    Every call that takes ``q`` sets the model's joints to it (the model is stateful: collision
    queries see the configuration last set)."""

    n_joints: int
    lower: np.ndarray  # (n_joints,) position limits
    upper: np.ndarray
    joint_names: list[str]

    def set_q(self, q) -> None:
        """Put the arm at ``q``."""

    def get_q(self) -> np.ndarray:
        """The configuration last set."""

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and quaternion xyzw (4,, w >= 0) of the ee link frame at ``q``."""

    def fk_matrix(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation matrix (3, 3) of the ee link frame at ``q``."""

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian (6, n_joints) at the ee link frame origin: [linear; angular], world frame."""


class CollisionCheck(Protocol):
    """``is_valid(q) -> bool``: within the joint limits and clear of everything by the margin."""

    margin: float

    def __call__(self, q) -> bool: ...

    def collisions(self, q) -> list[Contact]:
        """The offending contacts at ``q``."""

    def describe(self, q, limit: int = 3) -> str:
        """The contacts at ``q`` in words."""


@runtime_checkable
class PlannerModel(Protocol):
    """What the planner believes: the robot's kinematics, and the scene (floor, fixtures, the object
    at its estimated placement, with its joint) for collision queries."""

    robot: ArmKinematics

    def set_object(self, q: float) -> None:
        """Put the (estimated) object at configuration ``q``."""

    def validity_fn(
        self, *, margin: float, reference_q: np.ndarray | None = None, touch_object: bool = False
    ) -> CollisionCheck:
        """A collision check built once (self-collision pairs, obstacles, margin) for any planner.

        ``touch_object``: the robot may touch the object's moving links (pushing it along the grasp
        path); otherwise nothing may be touched. ``reference_q`` is where always-touching link pairs
        of the robot's own mesh are found (and ignored)."""

    def contact_words(self, contact: Contact) -> str:
        """One contact in words: ``'lbr_iiwa_link_7' penetrates 'microwave' link 'door' by 1.2 cm``."""

    def grasp_part(self) -> LinkGeometry | None:
        """The grasp link's collision geometry for distance queries in its own frame
        (``planning.part.LinkGeometry``), or None when it has none (a frame, a site): what
        ``object.grasp_point = "surface"`` finds the grasp point on."""

    def tool_shape(self) -> ToolShape:
        """The tool's half-width at the tool point and its fingers' opening (``planning.part``)."""

    def arm_reach(self) -> ArmReach:
        """The arm's reach (shoulder, its joint, how far the tool point gets from it), measured on
        this model's robot (the planner's diagnostics: ``planning.robot_path``)."""

    def close(self) -> None:
        """Release the model's resources."""


def _urdf_only(task: TaskSpec, what: str) -> None:
    """A suite's task (no robot URDF: its robot is the suite's model) asked of planboot's own models."""
    if not task.robot.urdf:
        raise TaskError(
            f"robot.urdf: task {task.name!r} has none, its robot is its suite's; {what} is the "
            "suite's (planboot.suites.of(task), passed to the planner as world=)"
        )


def make_planner_model(task: TaskSpec, estimate: ObjectModel | None = None) -> PlannerModel:
    """The planner's model of a planboot task (URDFs), with the object where ``estimate`` (default:
    the task's exact model) puts it. PyBullet's, whichever engine simulates the task: the planner's
    model does not depend on the engine. (A suite's task: its suite's ``planner_model``.)"""
    _urdf_only(task, "its planner model")
    from planboot.planning.scene import PlanningScene  # heavy: pybullet, only when a model is made

    return PlanningScene(task, estimate)


def arm_joints(task: TaskSpec) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The arm joints' names and (lower, upper) position limits, from the robot's URDF, without
    building a model. (A suite's task: its suite's ``arm_joints``.)"""
    _urdf_only(task, "its arm")
    urdf = parse_urdf(task.robot_urdf())
    names = urdf.chain_joints(task.robot.ee_link)
    return (names, np.array([urdf.joints[n].lower for n in names]), np.array([urdf.joints[n].upper for n in names]))


@runtime_checkable
class PlannerWorld(Protocol):
    """What the planner asks of whoever knows the task's world (a ``planboot.suites.Suite``)."""

    def planner_model(self, task: TaskSpec, estimate: ObjectModel | None = None) -> PlannerModel:
        """The planner's model of ``task``, the object where ``estimate`` puts it."""

    def object_model(self, task: TaskSpec) -> ObjectModel:
        """The object's exact kinematics."""

    def arm_joints(self, task: TaskSpec) -> tuple[list[str], np.ndarray, np.ndarray]:
        """The arm joints' names and (lower, upper) position limits."""


class UrdfWorld:
    """planboot's own tasks, from their URDF files: :func:`make_planner_model`,
    ``ObjectModel.from_task``, :func:`arm_joints`."""

    def planner_model(self, task: TaskSpec, estimate: ObjectModel | None = None) -> PlannerModel:
        return make_planner_model(task, estimate)

    def object_model(self, task: TaskSpec) -> ObjectModel:
        return ObjectModel.from_task(task)

    def arm_joints(self, task: TaskSpec) -> tuple[list[str], np.ndarray, np.ndarray]:
        return arm_joints(task)


URDF = UrdfWorld()  # the planner's default world


__all__ = [
    "ArmKinematics",
    "ArmReach",
    "CollisionCheck",
    "Contact",
    "PlannerModel",
    "PlannerWorld",
    "URDF",
    "UrdfWorld",
    "arm_joints",
    "make_planner_model",
]

"""The planner's scene in PyBullet: the implementation of ``planning.model.PlannerModel``.

It is a PyBullet client of its own (DIRECT, never stepped), separate from any engine's: the robot
is loaded from its URDF (the robot knows itself, tool included; ``kinematics.robot.RobotModel`` is
its FK and Jacobian), the floor, the fixtures and the object at its believed placement (loaded by
``_bullet.objects``, as the PyBullet engine loads them). Only kinematics and distance queries are
made here (``planning.collision``).
"""

from __future__ import annotations

import numpy as np
import pybullet_data

from planboot._bullet import BulletClient, joint_index_map, load_urdf, rpy_to_quat
from planboot._bullet import pybullet as p
from planboot._bullet.objects import load_fixtures, load_object
from planboot.kinematics.object_model import ObjectModel, pose_of, transform
from planboot.kinematics.robot import RobotModel
from planboot.planning.collision import ANY_LINK, contact_words, make_validity_fn
from planboot.planning.part import LinkGeometry, ToolShape, tool_shape
from planboot.planning.reach import ArmReach, arm_reach
from planboot.tasks.spec import TaskSpec


class PlanningScene(BulletClient):
    """The planner's model in PyBullet (a :class:`~planboot.planning.model.PlannerModel`).

    ``model`` (default: the task's exact model) is the planner's estimate of the object: the
    object's geometry is placed so that its joint frame is where the estimate puts it (an error in
    the joint origin moves the whole object the planner collision-checks against)."""

    def __init__(self, task: TaskSpec, model=None):
        self.task = task
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.floor = load_urdf(pybullet_data.getDataPath() + "/plane.urdf", key="plane.urdf", physicsClientId=c)
        r = task.robot
        self.robot = RobotModel.load(c, str(task.robot_urdf()), r.base_position, rpy_to_quat(r.base_rpy), r.ee_link)
        self.fixtures = load_fixtures(c, task)
        base_pose = None
        truth = ObjectModel.from_task(task) if model is not None else None
        if truth is not None and not np.array_equal(model.T_world_joint, truth.T_world_joint):
            T_base = transform(task.object.base_position, task.object.base_rpy)
            pos, quat = pose_of(model.T_world_joint @ np.linalg.inv(truth.T_world_joint) @ T_base)
            base_pose = (pos.tolist(), quat.tolist())
        self.object, self.obj = load_object(c, task, simulate=False, base_pose=base_pose)
        self.set_object(task.object.start)

    @property
    def obstacles(self) -> list[int]:
        """Every body the robot must not hit: the floor, the fixtures and the object."""
        return [self.floor, *self.fixtures, self.object]

    def moving_object_links(self) -> list[int]:
        """Links of the object moved by q_O (the joint's child and its descendants; a free body's base)."""
        return self.obj.moving_links()

    def set_object(self, q: float) -> None:
        self.obj.set(q)

    def validity_fn(self, *, margin: float, reference_q=None, touch_object: bool = False):
        """``planning.collision.make_validity_fn`` over this scene's obstacles (see
        :meth:`PlannerModel.validity_fn <planboot.planning.model.PlannerModel.validity_fn>`)."""
        allowed = [(ANY_LINK, self.object, link) for link in self.moving_object_links()] if touch_object else ()
        return make_validity_fn(
            self.client, self.robot, self.obstacles, margin=margin, reference_q=reference_q, allowed=allowed
        )

    def grasp_part(self) -> LinkGeometry | None:
        """The grasp link's collision geometry in its own frame (``planning.part``), or None when it
        has none (a frame-only link) or the object is free."""
        if self.task.object.free:
            return None
        link = joint_index_map(self.client, self.object)[1][self.task.object.grasp_link]
        if not p.getCollisionShapeData(self.object, link, physicsClientId=self.client):
            return None
        return LinkGeometry(self.client, self.object, [link], link)

    def tool_shape(self) -> ToolShape:
        """The tool's half-width at the tool point and its fingers (``planning.part.tool_shape``)."""
        return tool_shape(self.client, self.robot, self.task.robot.tool_offset)

    def arm_reach(self) -> ArmReach:
        """The URDF arm's reach (``planning.reach.arm_reach``)."""
        return arm_reach(self.task)

    def contact_words(self, contact) -> str:
        return contact_words(self.client, self.robot.body, contact)

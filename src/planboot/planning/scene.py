"""The planner's scene: the robot's kinematic model and the estimated object, for collision checks.

It is a PyBullet client of its own (DIRECT, never stepped), separate from the simulation's: the
robot is loaded from its URDF (the robot knows itself, tool included), the floor, the fixtures and
the object at its believed placement. Only kinematics and distance queries are made here.
"""

from __future__ import annotations

import numpy as np
import pybullet_data

from planboot._bullet import BulletClient, load_urdf, pybullet as p, rpy_to_quat
from planboot._bullet.objects import load_fixtures, load_object
from planboot.kinematics.object_model import ObjectModel, pose_of, transform
from planboot.kinematics.robot import RobotModel
from planboot.tasks.spec import TaskSpec


class PlanningScene(BulletClient):
    """``model`` (default: the task's exact model) is the planner's estimate of the object: the
    object's geometry is placed so that its joint frame is where the estimate puts it (an error in
    the joint origin moves the whole object the planner collision-checks against)."""

    def __init__(self, task: TaskSpec, model=None):
        self.task = task
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.floor = load_urdf(pybullet_data.getDataPath() + "/plane.urdf", key="plane.urdf", physicsClientId=c)
        r = task.robot
        self.robot = RobotModel.load(
            c, str(task.robot_urdf()), r.base_position, rpy_to_quat(r.base_rpy), r.ee_link
        )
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

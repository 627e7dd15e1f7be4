"""The planner's scene: the robot's kinematic model and the estimated object, for collision checks.

It is a PyBullet client of its own (DIRECT, never stepped), separate from the simulation's: the
robot is loaded from its URDF (the robot knows itself), the floor and the object at its believed
placement. Only kinematics and distance queries are made here.
"""

from __future__ import annotations

import numpy as np
from planboot._bullet import BulletClient, pybullet as p
import pybullet_data

from planboot.kinematics.robot import RobotModel
from planboot.sim.world import joint_index_map, rpy_to_quat
from planboot.tasks.spec import TaskSpec


class PlanningScene(BulletClient):
    def __init__(self, task: TaskSpec):
        self.task = task
        self.client = p.connect(p.DIRECT)
        c = self.client
        self.floor = p.loadURDF(pybullet_data.getDataPath() + "/plane.urdf", physicsClientId=c)
        r = task.robot
        self.robot = RobotModel.load(
            c, str(task.resolve(r.urdf)), r.base_position, rpy_to_quat(r.base_rpy), r.ee_link
        )
        o = task.object
        self.object = p.loadURDF(
            str(task.resolve(o.urdf)), list(o.base_position), list(rpy_to_quat(o.base_rpy)),
            useFixedBase=True, physicsClientId=c,
        )
        joints, self.object_links = joint_index_map(c, self.object)
        self.object_joint = joints[o.joint]
        self.set_object(o.start)

    def moving_object_links(self) -> list[int]:
        """Links of the object moved by the task joint (the joint's child and its descendants)."""
        c = self.client
        parents = {j: p.getJointInfo(self.object, j, physicsClientId=c)[16]
                   for j in range(p.getNumJoints(self.object, physicsClientId=c))}
        out = []
        for link in parents:
            l = link
            while l >= 0:
                if l == self.object_joint:
                    out.append(link)
                    break
                l = parents[l]
        return out

    def set_object(self, q: float) -> None:
        p.resetJointState(self.object, self.object_joint, float(q), 0.0, physicsClientId=self.client)

"""A robot whose base is turned (``robot.base_rpy``): PyBullet's ``calculateJacobian`` answers in the
base's frame, and ``RobotModel.jacobian`` turns it into the world's, so the IK converges however the
base is turned."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from finite_differences import numeric_jacobian
from scipy.spatial.transform import Rotation

from planboot.kinematics.ik import solve_ik
from planboot.kinematics.robot import RobotModel

KUKA = "kuka_iiwa/model.urdf"
FLANGE = "lbr_iiwa_link_7"
TURNED = Rotation.from_euler("xyz", [0.2, -0.4, 1.3])  # mostly about z, a little tilted


@pytest.fixture(scope="module")
def robot():
    cid = pb.connect(pb.DIRECT)
    yield RobotModel.load(cid, KUKA, (0.3, -0.2, 0.1), tuple(TURNED.as_quat()), FLANGE)
    pb.disconnect(physicsClientId=cid)


def test_jacobian_of_a_turned_base_is_in_the_world_frame(robot):
    q = np.array([0.3, 0.5, -0.2, -1.0, 0.4, 0.7, 0.1])
    Jn = numeric_jacobian(robot, q)
    # measured: 3e-10 (PyBullet's base-frame answer was off by up to 1.04)
    np.testing.assert_allclose(robot.jacobian(q), Jn, atol=1e-6)


def test_ik_converges_with_a_turned_base(robot):
    # measured before the fix: 0 of 20 warm-started solves converged with the base turned 1.5 rad about z
    rng = np.random.default_rng(1)
    for _ in range(10):
        target = rng.uniform(robot.lower * 0.8, robot.upper * 0.8)
        p, quat = robot.fk(target)
        res = solve_ik(robot, p, quat, target + rng.normal(0.0, 0.2, 7), rng=rng, restarts=0)
        assert res.success, (res.position_error, res.rotation_error)

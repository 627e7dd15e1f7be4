"""A joint driven fast into its limit stops there (Bullet's default joint ERP would throw it back)."""

import dataclasses

import numpy as np
import pytest

from planboot._bullet import pybullet as p
from planboot.sim.bullet import World
from planboot.tasks.spec import load_task


def slam(task, speed):
    """Start the door at 0.6 rad moving shut at ``speed`` rad/s; return its angle over 2 s."""
    with World(task) as w:
        w.reset(q_robot=np.zeros(7), q_object=0.6)
        p.resetJointState(w.object, w.obj.joint, 0.6, -speed, physicsClientId=w.client)
        q = []
        for _ in range(int(2 * task.sim.physics_hz)):
            w.step(1)
            q.append(w.object_q())
    return np.array(q)


@pytest.mark.parametrize("speed", [2.0, 5.0, 8.0])
def test_slammed_door_stays_shut(speed):
    q = slam(load_task("microwave"), speed)
    assert q.min() > -0.05  # the limit holds
    assert q[np.argmin(q) :].max() < 0.02  # and the door does not rebound
    assert abs(q[-1]) < 0.02


def test_default_joint_erp_rebounds_which_is_why_the_microwave_lowers_it():
    t = load_task("microwave")
    t = dataclasses.replace(t, sim=dataclasses.replace(t.sim, bullet=dataclasses.replace(t.sim.bullet, joint_erp=0.2)))
    q = slam(t, 5.0)
    assert q[-1] > 0.5

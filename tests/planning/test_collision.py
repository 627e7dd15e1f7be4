"""Validity function (joint limits, self-collision, obstacles, margin, allowed contacts) and check_path."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest

from planboot.errors import ConfigError
from planboot.kinematics.robot import RobotModel
from planboot.planning.collision import ANY_LINK, check_path, make_validity_fn, self_collision_pairs

FOLDED = np.array([0.0, 2.0, 0.0, -2.0, 0.0, 2.0, 0.0])  # elbow folded back onto the base
REACH = np.array([0.0, 0.9, 0.0, -0.9, 0.0, 0.6, 0.0])  # flange in front of the robot, ~0.75 m up


@pytest.fixture(scope="module")
def world():
    cid = pb.connect(pb.DIRECT)
    robot = RobotModel.load(cid, "kuka_iiwa/model.urdf", (0, 0, 0), (0, 0, 0, 1), "lbr_iiwa_link_7")
    yield cid, robot
    pb.disconnect(physicsClientId=cid)


def _box(cid, position, half=(0.05, 0.05, 0.05)):
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half), physicsClientId=cid)
    return pb.createMultiBody(0, col, basePosition=list(position), physicsClientId=cid)


def _distance(cid, robot, body):
    pts = pb.getClosestPoints(robot.body, body, 1.0, physicsClientId=cid)
    return min(pts, key=lambda pt: pt[8])


def test_self_collision_pairs_skip_adjacent_and_touching(world):
    cid, robot = world
    pairs = self_collision_pairs(robot)
    for a, b in pairs:
        assert robot.link_parents.get(b) != a and robot.link_parents.get(a) != b
    # 8 links -> 28 pairs, minus 7 adjacent ones; no others touch at the zero configuration
    assert len(pairs) == 21
    assert (4, 6) in pairs  # link_5 vs link_7: close when joint 6 bends


def test_home_valid_folded_invalid_and_allowed(world):
    cid, robot = world
    is_valid = make_validity_fn(cid, robot, [])
    assert is_valid(np.zeros(7))
    assert is_valid(REACH)
    assert not is_valid(FOLDED)
    hits = is_valid.collisions(FOLDED)
    assert hits and all(body == robot.body for _, body, _, _ in hits)
    # joint limits
    assert not is_valid(np.r_[3.0, np.zeros(6)])
    assert not is_valid(np.full(7, np.nan))
    # allowing exactly the offending self pairs makes it valid
    allowed = {(a, robot.body, b) for a, _, b, _ in hits}
    assert make_validity_fn(cid, robot, [], allowed=allowed)(FOLDED)
    assert make_validity_fn(cid, robot, [], self_collision=False)(FOLDED)


def test_box_obstacle_and_allowed_triples(world):
    cid, robot = world
    p, _ = robot.fk(REACH)
    box = _box(cid, p)
    try:
        is_valid = make_validity_fn(cid, robot, [box])
        assert is_valid(np.zeros(7))
        assert not is_valid(REACH)
        hit_links = {la for la, body, _, _ in is_valid.collisions(REACH) if body == box}
        assert 6 in hit_links  # the flange is inside the box
        # wildcard on the robot side, the box's base link (-1) on the obstacle side
        assert make_validity_fn(cid, robot, [box], allowed=[(ANY_LINK, box, -1)])(REACH)
        # allowing only the flange is not enough when other links also touch
        only_flange = make_validity_fn(cid, robot, [box], allowed=[(6, box, ANY_LINK)])
        assert only_flange(REACH) == (hit_links == {6})
        allowed_all = [(link, box, ANY_LINK) for link in hit_links]
        assert make_validity_fn(cid, robot, [box], allowed=allowed_all)(REACH)
    finally:
        pb.removeBody(box, physicsClientId=cid)


def test_margin_effect_at_5mm(world):
    cid, robot = world
    robot.set_q(REACH)
    box = _box(cid, [0.5, -0.4, 0.5], half=(0.1, 0.1, 0.1))  # beside the arm, ~0.2 m away
    try:
        # slide the box along the closest-point normal until the gap is 5 mm
        for _ in range(5):
            robot.set_q(REACH)
            pt = _distance(cid, robot, box)
            normal = np.asarray(pt[7])  # contact normal on B (the box), pointing towards the robot
            pos, orn = pb.getBasePositionAndOrientation(box, physicsClientId=cid)
            new = np.asarray(pos) + normal * (pt[8] - 0.005)
            pb.resetBasePositionAndOrientation(box, new.tolist(), orn, physicsClientId=cid)
        robot.set_q(REACH)
        gap = _distance(cid, robot, box)[8]
        assert abs(gap - 0.005) < 5e-4
        assert not make_validity_fn(cid, robot, [box], margin=0.01)(REACH)
        assert make_validity_fn(cid, robot, [box], margin=0.0)(REACH)
        assert make_validity_fn(cid, robot, [box], margin=0.004)(REACH)
    finally:
        pb.removeBody(box, physicsClientId=cid)


def test_self_collision_rate_of_random_configurations(world):
    cid, robot = world
    is_valid = make_validity_fn(cid, robot, [], margin=0.0)
    qs = np.random.default_rng(0).uniform(robot.lower, robot.upper, (400, 7))
    rate = 1.0 - np.mean([is_valid(q) for q in qs])
    # NOTES: 8-9 % of uniformly random KUKA configurations self-collide (measured 8.3 % on 2000)
    assert 0.04 < rate < 0.14


def test_check_path(world):
    cid, robot = world
    is_valid = make_validity_fn(cid, robot, [])
    ok, bad = check_path(is_valid, np.vstack([np.zeros(7), REACH]), 0.01)
    assert ok and bad is None
    # straight line from home into the folded configuration: the last waypoint is bad
    path = np.vstack([np.zeros(7), REACH, FOLDED])
    ok, bad = check_path(is_valid, path, 0.01)
    assert not ok and bad == 1

    # a fake validity function that rejects joint 0 in (0.5, 0.6): caught between waypoints only densely
    def slab(q):
        return not (0.5 < q[0] < 0.6)

    coarse = np.array([[0.0] * 7, [1.0] + [0.0] * 6])
    assert check_path(slab, coarse, 0.01) == (False, 0)
    assert check_path(slab, coarse, 2.0) == (True, None)
    assert check_path(slab, coarse[:1], 0.01) == (True, None)
    with pytest.raises(ConfigError):
        check_path(slab, coarse, 0.0)


def test_bad_arguments(world):
    cid, robot = world
    with pytest.raises(ConfigError):
        make_validity_fn(cid, robot, [], margin=-0.1)
    with pytest.raises(ConfigError):
        make_validity_fn(cid, robot, [robot.body])
    with pytest.raises(ConfigError):
        make_validity_fn(cid + 1000, robot, [])

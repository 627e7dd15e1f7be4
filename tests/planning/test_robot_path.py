"""Joint-space planning (OMPL), the IK pose-path follower and retiming."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys

import numpy as np
import pybullet as pb
import pytest

from planboot.errors import ConfigError, PlanningError
from planboot.kinematics.robot import RobotModel
from planboot.planning.collision import check_path, make_validity_fn
from planboot.planning.ik_follower import follow_pose_path
from planboot.planning.ompl_planner import PlannerSettings, plan_joint_path
from planboot.planning.retime import densify, retime

Q_START = np.array([-1.0, 0.7, 0.0, -1.2, 0.0, 0.8, 0.0])
Q_GOAL = np.array([1.0, 0.7, 0.0, -1.2, 0.0, 0.8, 0.0])
SEED = 3


def build_scene():
    """KUKA + a box standing between the start and goal configurations (the straight line hits it)."""
    cid = pb.connect(pb.DIRECT)
    robot = RobotModel.load(cid, "kuka_iiwa/model.urdf", (0, 0, 0), (0, 0, 0, 1), "lbr_iiwa_link_7")
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.1, 0.15, 0.25], physicsClientId=cid)
    box = pb.createMultiBody(0, col, basePosition=[0.7, 0.0, 0.45], physicsClientId=cid)
    return cid, robot, box


def plan_reference(robot, is_valid, seed=SEED, **kw):
    """The reference problem's plan (a ``JointPlan``) with ``PlannerSettings(**kw)``."""
    return plan_joint_path(
        is_valid, Q_START, [Q_GOAL], robot.lower, robot.upper, seed=seed, settings=PlannerSettings(**kw)
    )


def path_hash(path: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(path).tobytes()).hexdigest()


@pytest.fixture(scope="module")
def scene():
    cid, robot, box = build_scene()
    is_valid = make_validity_fn(cid, robot, [box], margin=0.01)
    exact = make_validity_fn(cid, robot, [box], margin=0.0)
    yield cid, robot, box, is_valid, exact
    pb.disconnect(physicsClientId=cid)


# ------------------------------------------------------------------------------------------------
# plan_joint_path
# ------------------------------------------------------------------------------------------------
def test_plan_around_box(scene):
    cid, robot, box, is_valid, exact = scene
    assert not check_path(exact, np.vstack([Q_START, Q_GOAL]), 0.01)[0]  # the box is in the way
    plan = plan_reference(robot, is_valid)
    path = plan.path
    # measured: planning ~0.01-0.03 s, simplification ~0.1-0.2 s, 2-4 k validity checks, 40-60 rows
    assert not plan.straight_line and plan.planner == "RRTConnect" and plan.goal_index == 0
    assert plan.planning_time < 5.0
    assert plan.path_length == pytest.approx(float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))))
    np.testing.assert_allclose(path[0], Q_START, atol=1e-6)
    np.testing.assert_allclose(path[-1], Q_GOAL, atol=1e-6)
    assert np.all(path >= robot.lower) and np.all(path <= robot.upper)
    assert np.max(np.abs(np.diff(path, axis=0))) <= 0.05 + 1e-12
    assert check_path(exact, path, 0.005) == (True, None)
    assert check_path(is_valid, path, 0.005) == (True, None)


def test_same_seed_same_path_in_process(scene):
    cid, robot, box, is_valid, exact = scene
    a = plan_reference(robot, is_valid, seed=SEED).path
    other = plan_reference(robot, is_valid, seed=SEED + 1).path  # OMPL has drawn numbers in between
    b = plan_reference(robot, is_valid, seed=SEED).path
    np.testing.assert_array_equal(a, b)
    assert a.shape != other.shape or not np.array_equal(a, other)


def test_same_seed_same_path_across_processes(scene):
    """Cross-process determinism HOLDS (RRTConnect, solution before the time limit)."""
    cid, robot, box, is_valid, exact = scene
    here = path_hash(plan_reference(robot, is_valid).path)
    env = dict(os.environ)
    src = os.path.join(os.path.dirname(__file__), "..", "..", "src")
    env["PYTHONPATH"] = os.path.abspath(src) + os.pathsep + env.get("PYTHONPATH", "")
    out = subprocess.run(
        [sys.executable, os.path.abspath(__file__)], capture_output=True, text=True, env=env, timeout=120
    )
    assert out.returncode == 0, out.stderr
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("PATHHASH ")]
    assert lines == [f"PATHHASH {here}"]


def test_rrtstar_with_iteration_budget_is_deterministic(scene):
    cid, robot, box, is_valid, exact = scene
    kw = dict(planner="rrtstar", planner_range=1.0, max_planner_iterations=100, time_limit=30.0)
    plan = plan_reference(robot, is_valid, **kw)
    a = plan.path
    b = plan_reference(robot, is_valid, **kw).path
    np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(a[-1], Q_GOAL, atol=1e-6)
    assert check_path(exact, a, 0.005) == (True, None)
    # measured (range 1 rad, 100 iterations): 0.2-0.45 s, 7 k validity checks, path length 2.6-3.7 rad
    # after simplification (RRTConnect: 3.9-4.5 rad); 2 of 6 seeds find no solution in 100 iterations
    assert plan.planner_iterations == 101 and plan.planner == "RRTstar"


def test_goal_in_collision_raises_with_stage(scene):
    cid, robot, box, is_valid, exact = scene
    q_in_box = Q_GOAL.copy()
    q_in_box[0] = 0.0  # swings the arm into the box
    assert not is_valid(q_in_box)
    with pytest.raises(PlanningError) as err:
        plan_joint_path(is_valid, Q_START, [q_in_box], robot.lower, robot.upper, seed=0, stage="approach")
    assert err.value.stage == "approach"
    assert "goal" in str(err.value)
    with pytest.raises(PlanningError) as err:
        plan_joint_path(is_valid, q_in_box, [Q_GOAL], robot.lower, robot.upper, seed=0)
    assert err.value.stage == "robot_path" and "start" in str(err.value)


def test_several_goals_reaches_a_valid_one(scene):
    cid, robot, box, is_valid, exact = scene
    q_in_box = Q_GOAL.copy()
    q_in_box[0] = 0.0
    plan = plan_joint_path(is_valid, Q_START, [q_in_box, Q_GOAL], robot.lower, robot.upper, seed=1)
    assert plan.goal_index == 1
    np.testing.assert_allclose(plan.path[-1], Q_GOAL, atol=1e-6)


def test_straight_line_when_free(scene):
    cid, robot, box, is_valid, exact = scene
    q_a = np.array([-1.0, 0.3, 0.0, -0.5, 0.0, 0.5, 0.0])
    q_b = np.array([-0.6, 0.2, 0.3, -0.7, 0.1, 0.4, 0.2])
    plan = plan_joint_path(
        is_valid, q_a, [q_b], robot.lower, robot.upper, seed=0, settings=PlannerSettings(max_segment=0.02)
    )
    path = plan.path
    assert plan.straight_line and plan.planner == "straight line" and plan.ompl_seed is None
    assert np.max(np.abs(np.diff(path, axis=0))) <= 0.02 + 1e-12
    np.testing.assert_array_equal(path[0], q_a)
    np.testing.assert_array_equal(path[-1], q_b)


def test_unreachable_goal_times_out():
    """A wall across joint 0 separates start and goal: the planner must give up at the time limit."""

    def wall(q):
        return not (-0.1 < q[0] < 0.1)

    lower, upper = -np.ones(3) * 2, np.ones(3) * 2
    with pytest.raises(PlanningError) as err:
        plan_joint_path(
            wall,
            [-1.0, 0, 0],
            [[1.0, 0, 0]],
            lower,
            upper,
            seed=0,
            settings=PlannerSettings(time_limit=0.3),
            stage="object_plan",
        )
    assert err.value.stage == "object_plan"
    assert "time limit" in str(err.value)


def test_bad_settings_are_refused_when_made():
    with pytest.raises(ConfigError, match="planner: got 'prm'"):
        PlannerSettings(planner="prm")
    with pytest.raises(ConfigError, match="planner_range"):
        PlannerSettings(planner_range=0.0)


def test_exception_in_validity_fn_propagates_out_of_ompl():
    calls = [0]

    class Boom(RuntimeError):
        pass

    def wall_then_boom(q):
        calls[0] += 1
        if calls[0] > 500:  # beyond the straight-line check: raised inside OMPL's planning loop
            raise Boom("checker failed")
        return not (-0.1 < q[0] < 0.1)

    lower, upper = -np.ones(3) * 2, np.ones(3) * 2
    with pytest.raises(Boom):
        plan_joint_path(wall_then_boom, [-1.0, 0, 0], [[1.0, 0, 0]], lower, upper, seed=0)
    assert calls[0] == 501


# ------------------------------------------------------------------------------------------------
# follow_pose_path
# ------------------------------------------------------------------------------------------------
Q_LINE = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.9, 0.0])


def test_follow_straight_line_of_poses(scene):
    cid, robot, box, is_valid, exact = scene
    p0, o0 = robot.fk(Q_LINE)
    n = 21  # 20 cm in 1 cm steps, constant orientation
    positions = p0 + np.linspace(0.0, 1.0, n)[:, None] * np.array([0.0, 0.2, 0.0])
    orientations = np.tile(o0, (n, 1))
    free = make_validity_fn(cid, robot, [], margin=0.01)
    res = follow_pose_path(robot, positions, orientations, Q_LINE, rng=np.random.default_rng(0), is_valid=free)
    assert res.stop_reason == "complete"
    assert res.n_reached == n and res.reached_fraction == 1.0
    assert res.q.shape == (n, 7)
    for q, p in zip(res.q, positions):
        pq, oq = robot.fk(q)
        assert np.linalg.norm(pq - p) <= 1e-3
        assert 2 * np.arccos(min(1.0, abs(float(np.dot(oq, o0))))) <= np.deg2rad(0.5)
    assert np.max(np.abs(np.diff(res.q, axis=0))) <= 0.25
    # measured: max position error ~0.5 mm (IK stops at the 1 mm tolerance), joint steps ~0.02 rad
    assert res.position_errors.max() <= 1e-3


def test_follow_line_leaving_workspace_stops_partway(scene):
    cid, robot, box, is_valid, exact = scene
    p0, o0 = robot.fk(Q_LINE)
    n = 101  # 1 m outwards in 1 cm steps, constant orientation: the wrist runs out of reach
    positions = p0 + np.linspace(0.0, 1.0, n)[:, None] * np.array([1.0, 0.0, 0.0])
    res = follow_pose_path(robot, positions, np.tile(o0, (n, 1)), Q_LINE, rng=np.random.default_rng(0))
    # measured: stops after 16 poses (15 cm further out, joint steps growing to 0.14 rad near the
    # singularity) with "ik_failed"; with 5 cm steps it stops earlier with "joint_jump"
    assert 0.0 < res.reached_fraction < 1.0
    assert res.stop_reason in ("ik_failed", "joint_jump")
    assert 0.05 < np.linalg.norm(positions[res.n_reached - 1] - p0) < 0.5
    assert res.q.shape == (res.n_reached, 7)
    p_last, _ = robot.fk(res.q[-1])
    assert np.linalg.norm(p_last - positions[res.n_reached - 1]) <= 1e-3


def test_follow_unreachable_first_pose_raises(scene):
    cid, robot, box, is_valid, exact = scene
    _, o0 = robot.fk(Q_LINE)
    with pytest.raises(PlanningError) as err:
        follow_pose_path(
            robot, [[3.0, 0.0, 0.5]], [o0], Q_LINE, rng=np.random.default_rng(0), restarts=1, max_iterations=30
        )
    assert err.value.stage == "robot_path"
    with pytest.raises(ConfigError):
        follow_pose_path(robot, [[0.5, 0, 0.5]], [o0], Q_LINE, rng=np.random.default_rng(0), tolerance=1)


# ------------------------------------------------------------------------------------------------
# retime
# ------------------------------------------------------------------------------------------------
def _polyline_deviation(q: np.ndarray, path: np.ndarray) -> float:
    best = np.full(len(q), np.inf)
    for a, b in zip(path[:-1], path[1:]):
        ab = b - a
        t = np.clip(((q - a) @ ab) / (ab @ ab), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(q - (a + t[:, None] * ab), axis=1))
    return float(best.max())


def _check_retimed(path, t, q, qd, V, A, dt):
    np.testing.assert_allclose(np.diff(t), dt, atol=1e-12)
    np.testing.assert_array_equal(q[0], path[0])
    np.testing.assert_array_equal(q[-1], path[-1])
    np.testing.assert_array_equal(qd[0], 0.0)
    np.testing.assert_array_equal(qd[-1], 0.0)
    v_ratio = max(np.max(np.abs(qd) / V), np.max(np.abs(np.diff(q, axis=0)) / dt / V))
    a_ratio = max(
        np.max(np.abs(q[2:] - 2 * q[1:-1] + q[:-2]) / dt**2 / A), np.max(np.abs(np.diff(qd, axis=0)) / dt / A)
    )
    # the limits hold at the samples (TOPP-RA enforces them at its grid points, retime's last check at
    # the samples); measured <= 0.999 of the limits
    assert v_ratio <= 1.0 + 1e-6
    assert a_ratio <= 1.0 + 1e-6
    return v_ratio, a_ratio


def test_retime_straight_line_is_trapezoidal():
    V, A, dt = np.full(3, 1.0), np.full(3, 2.0), 1 / 240
    path = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, -0.5]])
    t, q, qd = retime(path, V, A, dt)
    v_ratio, a_ratio = _check_retimed(path, t, q, qd, V, A, dt)
    # optimum for 2 rad on the leading joint: 2/1 + 1/2 = 2.5 s; measured 2.50-2.51 s
    assert 2.5 <= t[-1] <= 2.5 + 2 * dt  # measured 2.5042 s: the optimum rounded up to the samples
    assert v_ratio > 0.99 and a_ratio > 0.99  # reaches both limits
    assert _polyline_deviation(q, path) < 1e-9


def test_retime_planned_like_path_respects_limits_and_shape():
    rng = np.random.default_rng(4)
    dt = 1 / 240
    V = np.array([1.5, 1.5, 1.7, 2.2, 2.4, 3.1, 3.1])
    A = np.full(7, 5.0)
    worst_dev = 0.0
    for _ in range(5):
        corners = np.cumsum(rng.normal(0.0, 0.6, (5, 7)), axis=0)
        path = densify(corners, 0.05)  # what plan_joint_path returns
        t, q, qd = retime(path, V, A, dt)
        _check_retimed(path, t, q, qd, V, A, dt)
        worst_dev = max(worst_dev, _polyline_deviation(q, corners))
    # bound: ~0.2 * resample_step (0.02) -> measured <= 0.0042 rad on random 7-joint paths
    assert worst_dev <= 0.005


def test_retime_reversal_comes_to_rest_and_edge_cases():
    V, A, dt = np.full(2, 1.0), np.full(2, 2.0), 0.01
    path = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    t, q, qd = retime(path, V, A, dt)
    _check_retimed(path, t, q, qd, V, A, dt)
    turn = np.argmax(q[:, 0])
    assert abs(q[turn, 0] - 1.0) < 1e-3
    assert np.abs(qd[turn]).max() < 0.05
    # the optimum: 1.5 s out (0.5 s accelerating at 2, 0.5 s at 1 rad/s, 0.5 s braking) and 1.5 s back,
    # rounded up to the samples (measured 3.01 s at 100 Hz, 3.0042 s at 240 Hz; the old retime: 3.2 s)
    assert 3.0 <= t[-1] <= 3.0 + 2 * dt
    t240 = retime(path, V, A, 1 / 240)[0]
    assert 3.0 <= t240[-1] <= 3.0 + 2 / 240
    assert np.max(q[:, 1]) == 0.0 and np.min(q[:, 0]) >= 0.0 and np.max(q[:, 0]) <= 1.0  # no overshoot
    # single distinct waypoint
    t1, q1, qd1 = retime(np.array([[0.5, 0.5], [0.5, 0.5]]), V, A, dt)
    assert t1.shape == (1,) and np.array_equal(q1[0], [0.5, 0.5]) and np.all(qd1 == 0)
    with pytest.raises(ConfigError):
        retime(path, [1.0, 0.0], A, dt)


def test_retime_is_deterministic_and_quiet(caplog):
    """The same path gives the same samples, bit for bit; toppra's DEBUG/INFO chatter (every grid
    point of its passes) is silenced, and its logger's level is left as it was."""
    import logging

    rng = np.random.default_rng(7)
    path = densify(np.cumsum(rng.normal(0.0, 0.5, (4, 7)), axis=0), 0.05)
    V, A, dt = np.full(7, 1.5), np.full(7, 5.0), 1 / 240
    logging.getLogger("toppra").setLevel(logging.NOTSET)
    with caplog.at_level(logging.DEBUG):
        first = retime(path, V, A, dt)
    assert not [r for r in caplog.records if r.name.startswith("toppra")]
    assert logging.getLogger("toppra").level == logging.NOTSET
    second = retime(path, V, A, dt)
    for x, y in zip(first, second):
        np.testing.assert_array_equal(x, y)


def test_retime_stops_at_sharp_corners_only():
    """A turn of more than 90 degrees is a stop (the corner is reached exactly, at rest); a gentle
    one is passed at speed on the spline."""
    V, A, dt = np.full(2, 1.0), np.full(2, 2.0), 1 / 240
    sharp = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.3]])  # turns by 163 degrees
    t, q, qd = retime(sharp, V, A, dt)
    _check_retimed(sharp, t, q, qd, V, A, dt)
    k = np.argmin(np.linalg.norm(q - sharp[1], axis=1))
    assert np.linalg.norm(q[k] - sharp[1]) < 1e-3 and np.abs(qd[k]).max() < 0.02
    gentle = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.5]])  # turns by 27 degrees
    t, q, qd = retime(gentle, V, A, dt)
    _check_retimed(gentle, t, q, qd, V, A, dt)
    k = np.argmin(np.linalg.norm(q - gentle[1], axis=1))
    assert np.abs(qd[k]).max() > 0.15  # measured 0.23 rad/s (the spline's curvature limits it); a stop: < 0.02


if __name__ == "__main__":
    # Used by test_same_seed_same_path_across_processes: plan once in a fresh process, print the hash.
    _cid, _robot, _box = build_scene()
    _valid = make_validity_fn(_cid, _robot, [_box], margin=0.01)
    print("PATHHASH " + path_hash(plan_reference(_robot, _valid).path))

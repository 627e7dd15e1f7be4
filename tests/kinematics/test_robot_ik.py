"""RobotModel kinematics and damped-least-squares IK on the bundled KUKA iiwa."""

from __future__ import annotations

import numpy as np
import pybullet as pb
import pytest
from finite_differences import numeric_jacobian

from planboot.errors import ConfigError
from planboot.kinematics.ik import rotation_error_vector, solve_ik
from planboot.kinematics.robot import RobotModel, matrix_to_quat, quat_to_matrix

KUKA = "kuka_iiwa/model.urdf"
FLANGE = "lbr_iiwa_link_7"


@pytest.fixture(scope="module")
def client():
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(physicsClientId=cid)


@pytest.fixture(scope="module")
def robot(client):
    return RobotModel.load(client, KUKA, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), FLANGE)


def test_load_reads_chain_and_limits(robot):
    assert robot.n_joints == 7
    assert robot.joint_indices == list(range(7))
    assert robot.ee_link == 6
    np.testing.assert_allclose(robot.upper[:2], [2.96705972839, 2.09439510239])
    np.testing.assert_allclose(robot.lower, -robot.upper)
    np.testing.assert_allclose(robot.velocity_limits, 10.0)


def test_load_unknown_link_is_config_error(client):
    with pytest.raises(ConfigError) as err:
        RobotModel.load(client, KUKA, (0, 0, 0), (0, 0, 0, 1), "no_such_link")
    assert err.value.field == "ee_link_name"


def test_fk_is_link_frame_in_double_precision(robot, client):
    q = np.array([0.1, 0.2, 0.3, -0.4, 0.5, 0.6, 0.7])
    p, quat = robot.fk(q)
    st = pb.getLinkState(robot.body, robot.ee_link, computeForwardKinematics=True, physicsClientId=client)
    # PyBullet's own link-frame output is single precision: agree to float32 accuracy.
    np.testing.assert_allclose(p, st[4], atol=1e-6)
    assert abs(abs(np.dot(quat, st[5])) - 1.0) < 1e-6
    # Zero configuration: arm points straight up, flange at the URDF chain's height.
    p0, _ = robot.fk(np.zeros(7))
    np.testing.assert_allclose(p0[:2], 0.0, atol=1e-6)
    assert 1.2 < p0[2] < 1.35


def test_quaternion_helpers_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        R = quat_to_matrix(q)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        q2 = matrix_to_quat(R)
        assert abs(abs(np.dot(q, q2)) - 1.0) < 1e-12


def test_quaternions_are_pybullets_convention():
    """(x, y, z, w) as PyBullet: the matrices equal PyBullet's own to 1e-12, and those of the
    hand-written formulas these helpers replaced (here as the reference); a quaternion comes back
    with w >= 0, also at 180-degree turns."""
    import pybullet as pb

    def textbook(q):  # the replaced quat_to_matrix
        x, y, z, w = q / np.linalg.norm(q)
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )

    rng = np.random.default_rng(3)
    qs = list(rng.normal(size=(200, 4))) + [
        np.array(v, dtype=float)
        for v in (
            [0, 0, 0, 1],
            [1, 0, 0, 0],
            [0, 1, 0, 0],
            [0, 0, 1, 0],
            [0, 0, 0, -1],
            [0.5, -0.5, 0.5, -0.5],
            [0, 1, 1, 0],
            [1e-9, 0, 0, 1],
        )
    ]
    for q in qs:
        q = q / np.linalg.norm(q)
        R = quat_to_matrix(q)
        np.testing.assert_allclose(R, np.reshape(pb.getMatrixFromQuaternion(q), (3, 3)), rtol=0, atol=1e-12)
        np.testing.assert_allclose(R, textbook(q), rtol=0, atol=1e-12)
        back = matrix_to_quat(R)
        assert back[3] >= 0.0
        np.testing.assert_allclose(back, q if q[3] > 1e-12 else (q if np.dot(back, q) > 0 else -q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix([0, 0, 0, 2.0]), np.eye(3), atol=1e-15)  # normalised first


def test_jacobian_matches_finite_differences(robot):
    rng = np.random.default_rng(1)
    worst_lin = worst_ang = 0.0
    for _ in range(10):
        q = rng.uniform(robot.lower, robot.upper)
        J = robot.jacobian(q)
        assert J.shape == (6, 7)
        Jn = numeric_jacobian(robot, q)
        worst_lin = max(worst_lin, np.abs(J[:3] - Jn[:3]).max())
        worst_ang = max(worst_ang, np.abs(J[3:] - Jn[3:]).max())
    # measured: ~1e-9 for both
    assert worst_lin < 1e-5
    assert worst_ang < 1e-5


def test_rotation_error_vector_near_pi():
    R = quat_to_matrix([0.0, 0.0, np.sin(np.pi / 2 - 1e-6), np.cos(np.pi / 2 - 1e-6)])
    w = rotation_error_vector(R, np.eye(3))
    np.testing.assert_allclose(np.linalg.norm(w), np.pi - 2e-6, atol=1e-5)
    np.testing.assert_allclose(np.abs(w / np.linalg.norm(w)), [0, 0, 1], atol=1e-5)


def _targets(robot, n, seed):
    rng = np.random.default_rng(seed)
    qs = rng.uniform(robot.lower, robot.upper, (n, robot.n_joints))
    return qs, [robot.fk(q) for q in qs]


def test_ik_warm_started(robot):
    qs, targets = _targets(robot, 60, seed=123)
    rng = np.random.default_rng(7)
    results = []
    for q, (p, o) in zip(qs, targets):
        q0 = np.clip(q + rng.normal(0.0, 0.1, 7), robot.lower, robot.upper)
        results.append(solve_ik(robot, p, o, q0, rng=rng, restarts=0))
    rate = np.mean([r.success for r in results])
    # measured (100 targets): 100 % success, median 0.09 mm / 0.007 deg, ~3 iterations, 0.2 ms/solve
    assert rate >= 0.98
    ok = [r for r in results if r.success]
    assert max(r.position_error for r in ok) <= 1e-3
    assert max(r.rotation_error for r in ok) <= np.deg2rad(0.5)
    assert np.median([r.position_error for r in ok]) < 5e-4
    for r in results:
        assert np.all(r.q >= robot.lower) and np.all(r.q <= robot.upper)


def test_ik_cold_started_with_restarts(robot):
    qs, targets = _targets(robot, 60, seed=321)
    rng = np.random.default_rng(11)
    results = [solve_ik(robot, p, o, np.zeros(7), rng=rng, restarts=10) for p, o in targets]
    rate = np.mean([r.success for r in results])
    for r, (p, _) in zip(results, targets):  # reported errors are the real ones
        assert abs(np.linalg.norm(robot.fk(r.q)[0] - p) - r.position_error) < 1e-9
    # measured (100 targets): 100 % with <= 10 restarts (97 % without restarts), median 0.09 mm /
    # 0.008 deg, mean 22 iterations, 1.8 ms/solve
    assert rate >= 0.95
    for r in results:
        assert np.all(r.q >= robot.lower) and np.all(r.q <= robot.upper)
        if r.success:
            assert r.position_error <= 1e-3 and r.rotation_error <= np.deg2rad(0.5)


def test_ik_is_reproducible_and_reports_failure(robot):
    p, o = robot.fk(np.array([0.3, 0.8, -0.2, -1.1, 0.4, 0.9, 0.1]))
    a = solve_ik(robot, p, o, np.zeros(7), rng=np.random.default_rng(5), restarts=3)
    b = solve_ik(robot, p, o, np.zeros(7), rng=np.random.default_rng(5), restarts=3)
    np.testing.assert_array_equal(a.q, b.q)
    # 3 m away: unreachable, best effort returned with success False
    far = solve_ik(robot, [3.0, 0.0, 0.5], o, np.zeros(7), rng=np.random.default_rng(0), restarts=1, max_iterations=50)
    assert not far.success
    assert far.position_error > 1.5
    assert np.all(far.q >= robot.lower) and np.all(far.q <= robot.upper)


def test_other_arm_with_extra_movable_joints(client):
    """Panda: 7 arm joints + 2 finger joints after the hand (calculateJacobian needs all 9)."""
    panda = RobotModel.load(client, "franka_panda/panda.urdf", (0, 0, 0), (0, 0, 0, 1), "panda_hand")
    assert panda.n_joints == 7 and len(panda._movable) == 9
    rng = np.random.default_rng(2)
    q = rng.uniform(panda.lower, panda.upper)
    J = panda.jacobian(q)
    h = 1e-6
    for i in range(7):
        dq = np.zeros(7)
        dq[i] = h
        num = (panda.fk_matrix(q + dq)[0] - panda.fk_matrix(q - dq)[0]) / (2 * h)
        np.testing.assert_allclose(J[:3, i], num, atol=1e-5)
    qs = rng.uniform(panda.lower, panda.upper, (10, 7))
    ok = [solve_ik(panda, *panda.fk(qt), panda.home, rng=rng).success for qt in qs]
    assert np.mean(ok) >= 0.9  # measured 100 % on 50 targets


def test_ik_gives_up_early_on_unreachable_targets_only(robot, monkeypatch):
    import planboot.kinematics.ik as ik

    _, o = robot.fk(np.zeros(7))
    far = solve_ik(robot, [1.6, 0.0, 0.5], o, np.zeros(7), rng=np.random.default_rng(0), restarts=0)
    assert not far.success
    assert far.iterations <= 120  # stalls at the reach residual (measured 100); the budget is 200
    # the cut changes nothing on reachable targets: same answers as running every attempt out
    qs, targets = _targets(robot, 40, seed=99)

    def solve_all():
        rng = np.random.default_rng(4)
        return [solve_ik(robot, p, q_o, np.zeros(7), rng=rng, restarts=10) for p, q_o in targets]

    with_cut = solve_all()
    monkeypatch.setattr(ik, "STALL_WINDOW", 10_000)
    without = solve_all()
    assert sum(r.success for r in with_cut) == sum(r.success for r in without) >= 38
    for a, b in zip(with_cut, without):
        np.testing.assert_array_equal(a.q, b.q)


def test_free_roll_ik_meets_the_axis_and_the_tool_point_and_leaves_the_roll_free(robot):
    """5-D IK: the tool point on target and the link's z axis along the target's, whatever the roll.
    A target whose orientation is rolled about z by any angle is the same 5-D task."""
    from scipy.spatial.transform import Rotation

    from planboot.kinematics.ik import axis_error_vector

    tool = np.array([0.0, 0.03, 0.045])  # off the axis: the link origin's target depends on the roll
    qs, targets = _targets(robot, 30, seed=5)
    rng = np.random.default_rng(3)
    rolled_apart = []
    for q, (p, o) in zip(qs, targets):
        R = quat_to_matrix(o)
        point = p + R @ tool
        # the same axis, rolled by a random angle about it: the 6-D task differs, the 5-D one does not
        o_rolled = matrix_to_quat(R @ Rotation.from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)]).as_matrix())
        q0 = np.clip(q + rng.normal(0.0, 0.3, 7), robot.lower, robot.upper)
        res = solve_ik(robot, point, o_rolled, q0, rng=rng, restarts=5, free_axis=[0, 0, 1], point=tool)
        assert res.success
        p_got, R_got = robot.fk_matrix(res.q)
        assert np.linalg.norm(p_got + R_got @ tool - point) <= 1e-3
        assert np.degrees(np.linalg.norm(axis_error_vector(R[:, 2], R_got[:, 2]))) <= 0.5
        assert abs(res.rotation_error - np.linalg.norm(axis_error_vector(R[:, 2], R_got[:, 2]))) < 1e-9
        roll = np.degrees(np.linalg.norm(rotation_error_vector(quat_to_matrix(o_rolled), R_got)))
        rolled_apart.append(roll)
    # the solver did not turn the wrist to the requested roll: it stayed near where it started
    assert np.median(rolled_apart) > 20.0


def test_axis_error_vector_is_the_smallest_rotation():
    from scipy.spatial.transform import Rotation

    from planboot.kinematics.ik import axis_error_vector

    a, b = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    w = axis_error_vector(b, a)
    np.testing.assert_allclose(w, [0.0, 0.0, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(Rotation.from_rotvec(w).apply(a), b, atol=1e-12)
    w = axis_error_vector(-a, a)  # opposite: pi about some axis perpendicular to a
    assert abs(np.linalg.norm(w) - np.pi) < 1e-12 and abs(np.dot(w, a)) < 1e-12
    np.testing.assert_allclose(Rotation.from_rotvec(w).apply(a), -a, atol=1e-12)
    assert np.linalg.norm(axis_error_vector(a, a)) == 0.0

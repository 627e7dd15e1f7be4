"""Inverse kinematics of the end-effector link frame by damped least squares.

PyBullet's ``calculateInverseKinematics`` is not used as the solver: it is inaccurate (median error of
centimetres cold-started) and may return out-of-limit configurations. Instead :func:`solve_ik` iterates

.. math::  \\Delta q = J^T (J J^T + \\lambda^2 I)^{-1} e, \\qquad e = [p^* - p;\\ \\log(R^* R^T)^\\vee]

on :meth:`RobotModel.jacobian` (world-frame geometric Jacobian at the link-frame origin, or at a tool
point fixed to the link), scales the
step so that no joint moves more than ``max_step`` and clamps to the joint limits. A joint pinned at a
limit whose update points out of the range is removed from the next step's Jacobian (so the remaining
joints absorb the error instead of fighting the clamp). If the warm start does not converge, the solver
restarts from configurations drawn uniformly within the limits from the given ``rng`` only, so a given
generator state reproduces the same answer.

With ``free_axis`` the task is 5-D: the point on target and one link axis (the tool's approach axis)
along the target's, the roll about it free. The rotation error is then the smallest rotation taking
the link's axis to the target axis, and the angular rows of the Jacobian are projected on the two
directions perpendicular to the axis: a flat tool pushing a door does not care how it is rolled,
and the solver then does not spend joint motion on a roll nobody asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planboot import exact
from planboot.errors import ConfigError
from planboot.kinematics.robot import RobotModel, quat_to_matrix

__all__ = ["IKResult", "solve_ik", "rotation_error_vector", "axis_error_vector"]


@dataclass
class IKResult:
    """Outcome of :func:`solve_ik`.

    ``q`` is the best configuration found (always within joint limits), ``success`` tells whether it
    meets both tolerances, ``position_error`` is in metres, ``rotation_error`` in radians (angle of the
    residual rotation) and ``iterations`` counts DLS iterations over all attempts.
    """

    q: np.ndarray
    success: bool
    position_error: float
    rotation_error: float
    iterations: int


def rotation_error_vector(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector ``w`` (world frame) with ``exp([w]) R = R_target``; ``|w|`` is the angle."""
    E = exact.matmul(R_target, R.T)
    cos = np.clip((np.trace(E) - 1.0) * 0.5, -1.0, 1.0)
    angle = math.acos(float(cos))  # libm's, not numpy's loop (which dispatches on the CPU)
    v = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    if angle < 1e-7:
        return 0.5 * v
    if np.pi - angle < 1e-4:
        # Near 180 degrees the antisymmetric part vanishes: take the axis from the symmetric part.
        B = (E + np.eye(3)) * 0.5
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / max(axis[k], 1e-12)
        axis /= exact.norm(axis)
        return angle * axis
    return angle / (2.0 * math.sin(angle)) * v


# An attempt gives up early when its best tolerance-weighted error has not fallen by STALL_PROGRESS
# (relative) over the last STALL_WINDOW iterations. DLS converges linearly towards a reachable target
# and stalls at the least-squares residual of an unreachable one, so this only shortens the attempts
# that would fail anyway: most of the planner's IK time was spent on the 200 iterations of attempts at
# poses beyond the arm's reach (where a grasp path runs past it).
STALL_WINDOW = 20
STALL_PROGRESS = 0.01


def axis_error_vector(a_target: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) of the smallest rotation taking unit vector ``a`` to ``a_target``;
    its norm is the angle between them."""
    c = np.cross(a, a_target)
    s, d = float(exact.norm(c)), float(exact.matmul(a, a_target))
    angle = math.atan2(s, d)
    if s < 1e-12:
        if d > 0.0:
            return np.zeros(3)
        # opposite: turn about any axis perpendicular to a
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return angle * p / exact.norm(p)
    return angle * c / s


def _perpendicular_basis(axis: np.ndarray) -> np.ndarray:
    """(3, 2): two unit vectors completing ``axis`` to an orthonormal frame."""
    u = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= exact.norm(u)
    return np.column_stack([u, np.cross(axis, u)])


def _dls_attempt(
    robot, p_target, R_target, q0, max_iterations, pos_tol, rot_tol, damping, max_step, free_axis=None, point=None
):
    lower, upper = robot.lower, robot.upper
    q = np.clip(np.asarray(q0, dtype=float), lower, upper)
    lam2 = damping * damping
    best = None
    checkpoint = np.inf
    it = 0
    if free_axis is not None:
        a_target = exact.matmul(R_target, free_axis)  # the direction the link's free_axis must point in (world)
        perp = _perpendicular_basis(free_axis)  # link-frame directions whose rotation matters
    rows = 6 if free_axis is None else 5
    for it in range(1, max_iterations + 1):
        p, R = robot.fk_matrix(q)
        if point is not None:
            arm = exact.matmul(R, point)
            p = p + arm
        e_pos = p_target - p
        if free_axis is None:
            e_rot = rotation_error_vector(R_target, R)
        else:
            e_rot = axis_error_vector(a_target, exact.matmul(R, free_axis))
        pe, re = float(exact.norm(e_pos)), float(exact.norm(e_rot))
        score = pe / pos_tol + re / rot_tol
        if best is None or score < best[0]:
            best = (score, q.copy(), pe, re)
        if pe <= pos_tol and re <= rot_tol:
            return best, it, True
        if it == max_iterations:
            break
        if it % STALL_WINDOW == 0:  # no 1 % progress over a window: the target is out of reach
            if best[0] > (1.0 - STALL_PROGRESS) * checkpoint:
                break
            checkpoint = best[0]
        J = robot.jacobian(q)
        if point is not None:  # velocity of the point: v + w x arm = v - [arm]x w
            J = np.vstack([J[:3] - exact.matmul(_skew(arm), J[3:]), J[3:]])
        if free_axis is None:
            err = np.concatenate([e_pos, e_rot])
        else:  # 5-D: the rotation about the free axis is left out of the task
            B = exact.matmul(R, perp)
            J = np.vstack([J[:3], exact.matmul(B.T, J[3:])])
            err = np.concatenate([e_pos, exact.matmul(B.T, e_rot)])
        dq = exact.matmul(J.T, exact.solve_spd(exact.matmul(J, J.T) + lam2 * np.eye(rows), err))
        # Joints pinned at a limit and pushed outwards: drop them and re-solve with the others.
        pinned = ((q <= lower + 1e-12) & (dq < 0.0)) | ((q >= upper - 1e-12) & (dq > 0.0))
        if pinned.any() and not pinned.all():
            Jf = J[:, ~pinned]
            dq = np.zeros_like(q)
            dq[~pinned] = exact.matmul(Jf.T, exact.solve_spd(exact.matmul(Jf, Jf.T) + lam2 * np.eye(rows), err))
        m = float(np.max(np.abs(dq)))
        if m > max_step:
            dq *= max_step / m
        q = np.clip(q + dq, lower, upper)
    return best, it, False


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def solve_ik(
    robot: RobotModel,
    target_position,
    target_orientation_xyzw,
    q_init,
    *,
    rng: np.random.Generator,
    max_iterations: int = 200,
    restarts: int = 10,
    position_tolerance: float = 1e-3,
    rotation_tolerance: float = float(np.deg2rad(0.5)),
    damping: float = 1e-2,
    max_step: float = 0.3,
    free_axis=None,
    point=None,
) -> IKResult:
    """Damped-least-squares IK of ``robot``'s end-effector link frame.

    Parameters
    ----------
    target_position, target_orientation_xyzw:
        Desired world position (m) and orientation (quaternion x, y, z, w) of the ee link frame.
    q_init:
        Warm start (clipped to the limits). The first attempt starts here.
    rng:
        The only source of randomness: each restart draws ``q ~ U(lower, upper)`` from it.
    max_iterations:
        DLS iterations per attempt (forward-kinematics evaluations).
    restarts:
        Random restarts after a failed warm-started attempt (0 = warm start only).
    position_tolerance, rotation_tolerance:
        Success thresholds in metres and radians (default 1 mm, 0.5 deg).
    damping:
        ``lambda`` of the DLS step (units of the task error; small values converge fast, larger ones
        are steadier near singularities).
    max_step:
        Largest joint change (rad) of one iteration; larger steps are scaled down as a whole.
    free_axis:
        ``None`` (default): a 6-D task, the whole orientation. A unit vector in the ee link frame: a
        5-D task, in which that link axis must point along the target orientation's same axis and the
        rotation about it (the roll) is free; ``rotation_error`` is then the angle between the two
        axes. The Jacobian's angular rows are projected on the two directions perpendicular to the
        axis, so the solver never fights for a roll nobody asked for.
    point:
        ``None`` (default): ``target_position`` is the link frame's origin. A point (3,) in the link
        frame (a tool point): ``target_position`` is where that point must be (with a free roll the
        link origin's place depends on the roll unless the point is on the free axis).

    Returns
    -------
    IKResult
        The best configuration over all attempts (weighted by the tolerances), with ``success`` set when
        both tolerances hold. Attempts stop at the first success. The robot's joints are left set to an
        arbitrary configuration (caller beware).
    """
    if max_iterations < 1:
        raise ConfigError("max_iterations", max_iterations, "an integer >= 1")
    if restarts < 0:
        raise ConfigError("restarts", restarts, "an integer >= 0")
    p_target = np.asarray(target_position, dtype=float).reshape(3)
    R_target = quat_to_matrix(np.asarray(target_orientation_xyzw, dtype=float).reshape(4))
    if free_axis is not None:
        free_axis = np.asarray(free_axis, dtype=float).reshape(3)
        n = float(exact.norm(free_axis))
        if not n > 1e-9:
            raise ConfigError("free_axis", free_axis.tolist(), "a non-zero direction in the link frame, or None")
        free_axis = free_axis / n
    if point is not None:
        point = np.asarray(point, dtype=float).reshape(3)
    total = 0
    best = None
    starts = [np.asarray(q_init, dtype=float).reshape(robot.n_joints)]
    for attempt in range(restarts + 1):
        q0 = starts[0] if attempt == 0 else rng.uniform(robot.lower, robot.upper)
        res, its, ok = _dls_attempt(
            robot,
            p_target,
            R_target,
            q0,
            max_iterations,
            position_tolerance,
            rotation_tolerance,
            damping,
            max_step,
            free_axis,
            point,
        )
        total += its
        if best is None or res[0] < best[0]:
            best = res
        if ok:
            break
    _, q, pe, re = best
    success = pe <= position_tolerance and re <= rotation_tolerance
    return IKResult(q=q, success=bool(success), position_error=pe, rotation_error=re, iterations=total)

"""Inverse kinematics of the end-effector link frame by damped least squares.

PyBullet's ``calculateInverseKinematics`` is not used as the solver: it is inaccurate (median error of
centimetres cold-started) and may return out-of-limit configurations. Instead :func:`solve_ik` iterates

.. math::  \\Delta q = J^T (J J^T + \\lambda^2 I)^{-1} e, \\qquad e = [p^* - p;\\ \\log(R^* R^T)^\\vee]

on :meth:`RobotModel.jacobian` (world-frame geometric Jacobian at the link-frame origin), scales the
step so that no joint moves more than ``max_step`` and clamps to the joint limits. A joint pinned at a
limit whose update points out of the range is removed from the next step's Jacobian (so the remaining
joints absorb the error instead of fighting the clamp). If the warm start does not converge, the solver
restarts from configurations drawn uniformly within the limits from the given ``rng`` only, so a given
generator state reproduces the same answer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot.errors import ConfigError
from planboot.kinematics.robot import RobotModel, quat_to_matrix

__all__ = ["IKResult", "solve_ik", "rotation_error_vector"]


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
    E = R_target @ R.T
    cos = np.clip((np.trace(E) - 1.0) * 0.5, -1.0, 1.0)
    angle = float(np.arccos(cos))
    v = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    if angle < 1e-7:
        return 0.5 * v
    if np.pi - angle < 1e-4:
        # Near 180 degrees the antisymmetric part vanishes: take the axis from the symmetric part.
        B = (E + np.eye(3)) * 0.5
        axis = np.sqrt(np.clip(np.diag(B), 0.0, None))
        k = int(np.argmax(axis))
        axis = B[k] / max(axis[k], 1e-12)
        axis /= np.linalg.norm(axis)
        return angle * axis
    return angle / (2.0 * np.sin(angle)) * v


# An attempt gives up early when its best tolerance-weighted error has not fallen by STALL_PROGRESS
# (relative) over the last STALL_WINDOW iterations. DLS converges linearly towards a reachable target
# and stalls at the least-squares residual of an unreachable one, so this only shortens the attempts
# that would fail anyway: most of the planner's IK time was spent on the 200 iterations of attempts at
# poses beyond the arm's reach (where a grasp path runs past it).
STALL_WINDOW = 20
STALL_PROGRESS = 0.01


def _dls_attempt(robot, p_target, R_target, q0, max_iterations, pos_tol, rot_tol, damping, max_step):
    lower, upper = robot.lower, robot.upper
    q = np.clip(np.asarray(q0, dtype=float), lower, upper)
    lam2 = damping * damping
    best = None
    checkpoint = np.inf
    it = 0
    for it in range(1, max_iterations + 1):
        p, R = robot.fk_matrix(q)
        e_pos = p_target - p
        e_rot = rotation_error_vector(R_target, R)
        pe, re = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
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
        err = np.concatenate([e_pos, e_rot])
        dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), err)
        # Joints pinned at a limit and pushed outwards: drop them and re-solve with the others.
        pinned = ((q <= lower + 1e-12) & (dq < 0.0)) | ((q >= upper - 1e-12) & (dq > 0.0))
        if pinned.any() and not pinned.all():
            Jf = J[:, ~pinned]
            dq = np.zeros_like(q)
            dq[~pinned] = Jf.T @ np.linalg.solve(Jf @ Jf.T + lam2 * np.eye(6), err)
        m = float(np.max(np.abs(dq)))
        if m > max_step:
            dq *= max_step / m
        q = np.clip(q + dq, lower, upper)
    return best, it, False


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
    total = 0
    best = None
    starts = [np.asarray(q_init, dtype=float).reshape(robot.n_joints)]
    for attempt in range(restarts + 1):
        q0 = starts[0] if attempt == 0 else rng.uniform(robot.lower, robot.upper)
        res, its, ok = _dls_attempt(
            robot, p_target, R_target, q0, max_iterations, position_tolerance, rotation_tolerance, damping, max_step
        )
        total += its
        if best is None or res[0] < best[0]:
            best = res
        if ok:
            break
    _, q, pe, re = best
    success = pe <= position_tolerance and re <= rotation_tolerance
    return IKResult(q=q, success=bool(success), position_error=pe, rotation_error=re, iterations=total)

"""Inverse kinematics along end-effector paths: the follower, the pre-grasp search, the IK task.

* :func:`follow_pose_path` -- warm-started IK along a path of end-effector poses, stopping (without
  raising) at the first pose it cannot follow, with why (:class:`FollowResult`).
* :func:`pregrasp_candidates` -- collision-free IK solutions for one pose from several starts, and
  what the others ran into (:class:`PregraspSearch`).
* :func:`ik_task`, :func:`ik_targets` -- the IK's task for ``object.grasp_roll`` (6-D, or 5-D with the
  roll about the tool's z axis free) and where it puts its point.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from planboot.errors import ConfigError, PlanningError
from planboot.kinematics.ik import IKResult, solve_ik
from planboot.kinematics.robot import RobotModel

__all__ = [
    "FollowResult",
    "follow_pose_path",
    "PregraspSearch",
    "pregrasp_candidates",
    "ik_task",
    "ik_targets",
    "nearer",
]


def nearer(res: IKResult, closest: IKResult | None) -> IKResult:
    """Of a failed IK attempt ``res`` and the nearest one so far, the nearer to its pose: 1 mm of
    position error weighs as 0.01 rad of rotation error."""
    if closest is None or (
        res.position_error / 1e-3 + res.rotation_error / 0.01
        < closest.position_error / 1e-3 + closest.rotation_error / 0.01
    ):
        return res
    return closest


@dataclass
class FollowResult:
    """Outcome of :func:`follow_pose_path`.

    ``q[i]`` reaches pose ``i`` for ``i < n_reached`` (so ``q`` has ``n_reached`` rows);
    ``reached_fraction = n_reached / n_poses``; ``stop_reason`` is ``"complete"`` or why pose
    ``n_reached`` could not be followed: ``"ik_failed"`` (no IK solution within tolerance),
    ``"joint_jump"`` (solutions exist but only with a joint step above ``max_joint_jump``) or
    ``"collision"`` (a close-enough solution is invalid). ``position_errors``/``rotation_errors``
    hold the IK residuals of the reached poses. ``stop_detail`` says more about the pose where it
    stopped: ``pose`` (its index), for ``"ik_failed"`` the closest IK residuals ``position_error`` (m)
    and ``rotation_error`` (rad), for ``"joint_jump"`` the largest joint step ``jump`` (rad) and which
    ``joint`` (its index in q), for ``"collision"`` the contacts of the nearest solution,
    ``collisions`` = [(robot link, body, link, distance), ...] (when ``is_valid`` can list them).
    """

    q: np.ndarray
    n_reached: int
    reached_fraction: float
    stop_reason: str
    position_errors: np.ndarray | None = None
    rotation_errors: np.ndarray | None = None
    stop_detail: dict | None = None


_REASON_RANK = {"ik_failed": 0, "joint_jump": 1, "collision": 2}


def follow_pose_path(
    robot: RobotModel,
    positions,
    orientations_xyzw,
    q_init,
    *,
    rng: np.random.Generator,
    is_valid: Callable[[np.ndarray], bool] | None = None,
    max_joint_jump: float = 0.25,
    perturbation_retries: int = 5,
    perturbation_scale: float = 0.05,
    stage: str = "robot_path",
    **ik_kwargs,
) -> FollowResult:
    """Follow a path of end-effector poses with warm-started IK.

    Each pose is solved from the previous solution (the first from ``q_init``). A solution is accepted
    when IK succeeds, no joint moves more than ``max_joint_jump`` (rad) from the previous solution
    (not checked for the first pose, whose reference ``q_init`` is only a seed -- get there with
    :func:`planboot.planning.ompl_planner.plan_joint_path`) and ``is_valid`` (if given) accepts it. Otherwise up to
    ``perturbation_retries`` more attempts start from the previous solution plus Gaussian noise of
    std ``perturbation_scale`` rad drawn from ``rng``. The follower stops at the first pose that
    cannot be followed and reports how far it got; only the motion *between* waypoints is not
    collision-checked (use :func:`planboot.planning.collision.check_path` on ``result.q`` if the poses are far apart).

    ``ik_kwargs`` go to :func:`solve_ik` (e.g. ``position_tolerance``, ``max_iterations``, and
    ``free_axis``/``point`` for a 5-D task with a free roll: ``positions`` are then where ``point``
    must be). Its ``restarts`` defaults to 0 here after the first pose (random restarts would jump),
    and to 10 for the first pose. With a free roll every pose is solved from the previous solution,
    so the roll stays continuous along the path (and ``max_joint_jump`` holds it so).

    Raises
    ------
    PlanningError
        Only if the very first pose cannot be reached.
    """
    positions = np.atleast_2d(np.asarray(positions, dtype=float))
    orientations = np.atleast_2d(np.asarray(orientations_xyzw, dtype=float))
    n = positions.shape[0]
    if positions.shape != (n, 3) or orientations.shape != (n, 4) or n == 0:
        raise ConfigError(
            "positions/orientations_xyzw",
            (positions.shape, orientations.shape),
            "arrays of shape (n, 3) and (n, 4), n >= 1",
        )
    if max_joint_jump <= 0.0:
        raise ConfigError("max_joint_jump", max_joint_jump, "a positive joint step in radians")
    unknown = set(ik_kwargs) - {
        "max_iterations",
        "restarts",
        "position_tolerance",
        "rotation_tolerance",
        "damping",
        "max_step",
        "free_axis",
        "point",
    }
    if unknown:
        raise ConfigError("ik_kwargs", sorted(unknown), "keyword arguments of solve_ik")
    first_restarts = ik_kwargs.pop("restarts", None)
    later_restarts = 0 if first_restarts is None else first_restarts
    first_restarts = 10 if first_restarts is None else first_restarts

    q_prev = np.asarray(q_init, dtype=float).ravel()
    qs, pes, res_ = [], [], []
    stop_reason = "complete"
    detail = None
    for i in range(n):
        first = i == 0
        reason = "ik_failed"
        accepted = None
        closest = None  # the failed attempt nearest the pose (ik_failed)
        jump = None  # the smallest too-large step (joint_jump)
        blocked = None  # a solution in collision (collision)
        for attempt in range(perturbation_retries + 1):
            if attempt == 0:
                seed_q = q_prev
            else:
                seed_q = np.clip(q_prev + rng.normal(0.0, perturbation_scale, q_prev.shape), robot.lower, robot.upper)
            res = solve_ik(
                robot,
                positions[i],
                orientations[i],
                seed_q,
                rng=rng,
                restarts=first_restarts if first else later_restarts,
                **ik_kwargs,
            )
            if not res.success:
                closest = nearer(res, closest)
                continue
            step = np.abs(res.q - q_prev)
            if not first and float(np.max(step)) > max_joint_jump:
                if jump is None or float(np.max(step)) < jump[0]:
                    jump = (float(np.max(step)), int(np.argmax(step)))
                if _REASON_RANK["joint_jump"] > _REASON_RANK[reason]:
                    reason = "joint_jump"
                continue
            if is_valid is not None and not is_valid(res.q):
                reason = "collision"
                blocked = blocked if blocked is not None else res.q.copy()
                continue
            accepted = res
            break
        if accepted is None:
            detail = {"pose": i}
            if reason == "ik_failed" and closest is not None:
                detail.update(position_error=closest.position_error, rotation_error=closest.rotation_error)
            elif reason == "joint_jump":
                detail.update(jump=jump[0], joint=jump[1])
            elif reason == "collision" and hasattr(is_valid, "collisions"):
                detail["collisions"] = [tuple(c) for c in is_valid.collisions(blocked)]
            if first:
                raise PlanningError(
                    stage, f"the first pose of the path cannot be followed ({reason.replace('_', ' ')})"
                )
            stop_reason = reason
            break
        qs.append(accepted.q)
        pes.append(accepted.position_error)
        res_.append(accepted.rotation_error)
        q_prev = accepted.q
    m = len(qs)
    return FollowResult(
        q=np.array(qs).reshape(m, robot.n_joints),
        n_reached=m,
        reached_fraction=m / n,
        stop_reason=stop_reason,
        position_errors=np.array(pes),
        rotation_errors=np.array(res_),
        stop_detail=detail,
    )


def ik_task(task, fixed_roll: bool = False) -> dict:
    """The IK's task for ``object.grasp_roll``: ``{}`` (6-D, "fixed", or ``fixed_roll``: a grasp that
    holds its roll, ``planning.grasp.Grasp.fixed_roll``) or the 5-D task of a free roll, the tool
    point on the grasp point and the tool's z axis along the approach (``solve_ik``'s ``free_axis``
    and ``point``)."""
    if task.object.grasp_roll == "free" and not fixed_roll:
        return {"free_axis": np.array([0.0, 0.0, 1.0]), "point": np.asarray(task.robot.tool_offset, dtype=float)}
    return {}


def ik_targets(poses, ik: dict) -> np.ndarray:
    """Where the IK puts its point for each link pose of ``poses`` (a ``PosePath``): the link origin
    (6-D), or the tool point (5-D: origin + R · tool offset)."""
    if "point" not in ik:
        return poses.positions
    return poses.positions + Rotation.from_quat(poses.orientations).apply(ik["point"])


@dataclass
class PregraspSearch:
    """What the pre-grasp IK found: collision-free ``candidates`` (nearest the reference first), how
    many IK ``solutions`` within the joint limits it reached in all, those rejected for collision
    (``blocked``), and the failed attempt nearest the pose (``closest``, when no attempt succeeded)."""

    candidates: list
    solutions: int
    blocked: list
    closest: object | None


def pregrasp_candidates(
    robot,
    position,
    orientation,
    home,
    is_valid,
    *,
    rng,
    restarts,
    n_candidates=4,
    ik: dict | None = None,
    give_up: tuple[int, float] | None = None,
) -> PregraspSearch:
    """Collision-free IK solutions for the pre-grasp pose: the one nearest ``home`` (the IK's first
    seed) first, then others. ``give_up = (n, d)``: stop after ``n`` starts that found no solution
    at all while the closest attempt is still more than ``d`` m off (``approach = "auto"``'s
    directions that are plainly out of reach; the search is otherwise the same, draw for draw)."""
    out, blocked, closest, solutions = [], [], None, 0
    starts = [home] + [rng.uniform(robot.lower, robot.upper) for _ in range(3 * n_candidates)]
    for k, q0 in enumerate(starts):
        if give_up is not None and k >= give_up[0] and solutions == 0 and closest.position_error > give_up[1]:
            break
        res = solve_ik(robot, position, orientation, q0, rng=rng, restarts=restarts, **(ik or {}))
        if not res.success:
            closest = nearer(res, closest)
            continue
        solutions += 1
        if not is_valid(res.q):
            blocked.append(res.q)
            continue
        if all(np.max(np.abs(res.q - c)) > 0.1 for c in out):
            out.append(res.q)
        if len(out) >= n_candidates:
            break
    out.sort(key=lambda q: float(np.sum((q - home) ** 2)))
    return PregraspSearch(out, solutions, blocked, closest)

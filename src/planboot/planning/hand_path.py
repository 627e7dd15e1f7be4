"""Stage 4 of Algorithm 2 for a hand-commanded robot (``[robot] action = "hand_velocity"``): the
robot path is the hand path itself.

The robot's configuration is ``[x, y, z, g]`` (``planning.hand_scene``): the hand's position and the
gripper command. Stages 1-3 are the same as for an arm (the object plan, the grasp, the grasp frame's
path through the object's forward kinematics); then :func:`hand_path`:

1. *The hand path*: the grasp frame's origin along the grasp path, less ``robot.tool_offset`` (the
   tool point relative to the hand, in the world: the hand never turns), each waypoint within the
   hand's box and checked against the scene with the object where the plan puts it (the hand may
   touch the object's moving part: that is how it pushes). The first waypoint that fails ends the
   path there (a partial reach, reported with why, as the IK follower's is).
2. *The move in*: a straight line along the approach (``object.approach``, in the grasp frame) from
   the pre-grasp, ``planning.approach_distance`` back, to the grasp; the hand may touch the moving
   part on it.
3. *The approach*: from the start (``robot.home``) to the pre-grasp in the hand's position space,
   against the whole scene with the planning margin: the straight line when its dense check passes,
   else OMPL (``planning.planner``), re-checked densely (``ompl_planner.plan_joint_path``).
4. *The gripper* (``planning.gripper``): ``"open"`` or ``"closed"`` all along, or ``"grasp"``: open
   on the approach and the move in, closed at the grasp (the hand holds still while it closes), closed
   along the grasp path.
5. *Retime* to the velocity limits × ``planning.velocity_scale`` and the acceleration limits, with
   the object's value carried along the same time law (as for an arm).
"""

from __future__ import annotations

import time

import numpy as np

from planboot.errors import PlanningError
from planboot.planning.ee_path import grasp_transforms
from planboot.planning.ompl_planner import PlannerSettings, plan_joint_path
from planboot.planning.retime import retime
from planboot.planning.robot_path import RobotPath

OPEN, CLOSED = -1.0, 1.0  # the gripper command: -1 open, +1 closed (Meta-World's convention)
STEP = 0.005  # m between the move in's checked points


def gripper_plan(mode: str) -> tuple[float, float]:
    """The gripper command (on the approach and move in, along the grasp path) of ``planning.gripper``."""
    return {"open": (OPEN, OPEN), "closed": (CLOSED, CLOSED), "grasp": (OPEN, CLOSED)}[mode]


def hand_path(
    scene,
    task,
    model,
    grasp,
    object_path,
    eepath=None,
    *,
    rng: np.random.Generator | None = None,
    seed: int,
    ik_reference=None,
    reach=None,
) -> RobotPath:
    """Stage 4 for a hand-commanded robot (see the module docstring): a path of ``[x, y, z, g]``.
    ``eepath``, ``rng``, ``ik_reference`` and ``reach`` are the arm stage's and unused (the hand path
    needs no IK). Raises PlanningError(stage="robot_path") when the start, the pre-grasp or the grasp
    is in collision or outside the hand's box, or OMPL finds no approach."""
    pl = task.planning
    home = np.asarray(task.robot.home, dtype=float)
    lo, hi = scene.robot.lower, scene.robot.upper
    offset = np.asarray(task.robot.tool_offset, dtype=float)
    g_in, g_along = gripper_plan(pl.gripper)
    report: dict = {"gripper": pl.gripper}
    T = grasp_transforms(np.asarray(object_path, dtype=float), model, grasp)
    hand = T[:, :3, 3] - offset
    approach = T[0, :3, 2]  # the tool frame's +z in the world: the approach
    pre = hand[0] - grasp.approach_distance * approach
    scene.set_object(model.start)
    strict = scene.validity_fn(margin=pl.collision_margin)
    pushing = scene.validity_fn(margin=pl.collision_margin, touch_object=True)

    def refuse(what: str, p) -> None:
        p = np.asarray(p)
        if np.any(p < lo[:3] - 1e-9) or np.any(p > hi[:3] + 1e-9):
            why = f"outside the hand's box {np.round(lo[:3], 3).tolist()} .. {np.round(hi[:3], 3).tolist()}"
        else:
            why = f"in collision (margin {pl.collision_margin} m): {strict.describe(p)}"
        raise PlanningError("robot_path", f"{what} {np.round(p, 3).tolist()} is {why}")

    if not strict(home[:3]):
        refuse("the hand's start", home[:3])
    if not strict(pre):
        refuse(f"the pre-grasp ({100 * grasp.approach_distance:.0f} cm back along the approach)", pre)
    n_in = max(2, int(np.ceil(grasp.approach_distance / STEP)) + 1)
    move_in = pre + np.linspace(0.0, 1.0, n_in)[:, None] * (hand[0] - pre)
    bad = [i for i, p in enumerate(move_in) if not pushing(p)]
    if bad:
        refuse(f"the move in, {100 * bad[0] / (n_in - 1):.0f}% of the way to the grasp, at", move_in[bad[0]])
    t0 = time.perf_counter()
    n = 0
    stop = "complete"
    for i, p in enumerate(hand):
        scene.set_object(object_path[i])
        if not pushing(p):
            stop = "collision" if np.all(p >= lo[:3] - 1e-9) and np.all(p <= hi[:3] + 1e-9) else "beyond the hand's box"
            report["diagnosis"] = (
                f"the hand path stops at q_O = {object_path[max(i - 1, 0)]:.3g}: the hand at "
                f"{np.round(p, 3).tolist()} is {stop if stop != 'collision' else 'in collision: ' + pushing.describe(p)}"
            )
            break
        n = i + 1
    scene.set_object(model.start)
    report["follow_seconds"] = time.perf_counter() - t0
    report["pregrasp_q"] = [*pre.tolist(), g_in]
    report["reached_fraction"] = n / len(hand)
    report["stop_reason"] = stop
    report["reached_waypoints"] = int(n)
    report["object_reached"] = float(object_path[max(n - 1, 0)])
    if n == 0:
        raise PlanningError("robot_path", report["diagnosis"])
    t0 = time.perf_counter()
    settings = PlannerSettings(
        time_limit=pl.time_limit,
        planner=pl.planner,
        try_straight_line=True,
        max_planner_iterations=pl.rrtstar_iterations if pl.planner == "rrtstar" else None,
    )
    plan = plan_joint_path(strict, home[:3], [pre], lo[:3], hi[:3], seed=seed, settings=settings, stage="robot_path")
    report["approach_seconds"] = time.perf_counter() - t0
    report["approach_waypoints"] = len(plan.path)
    report["approach_planner"] = plan.planner
    report["approach_planner_iterations"] = plan.planner_iterations
    report["approach_length"] = plan.path_length
    # [x, y, z, g] waypoints: the approach (the gripper going to its approach command on it), the move
    # in, the gripper's change at the grasp (the hand still), the grasp path
    approach_q = np.c_[plan.path, np.linspace(home[3], g_in, len(plan.path))]
    segments = [approach_q, np.c_[move_in[1:], np.full(n_in - 1, g_in)]]
    if g_along != g_in:
        segments.append(np.r_[hand[0], g_along][None, :])
    segments.append(np.c_[hand[1:n], np.full(n - 1, g_along)])
    path = np.vstack(segments)
    obj = np.r_[np.full(len(path) - (n - 1), model.start), np.asarray(object_path[1:n], dtype=float)]
    scale = 1e-3
    v = np.asarray(task.robot.velocity_limits, dtype=float) * pl.velocity_scale
    a = np.asarray(task.robot.acceleration_limits, dtype=float)
    t, qa, qda = retime(np.c_[path, scale * obj], np.r_[v, 1e6], np.r_[a, 1e6], 1.0 / task.sim.physics_hz)
    report["duration"] = float(t[-1])
    return RobotPath(t, qa[:, :-1], qda[:, :-1], qa[:, -1] / scale, report)


__all__ = ["hand_path", "gripper_plan", "OPEN", "CLOSED"]

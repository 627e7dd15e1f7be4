"""Stage 4 of Algorithm 2: ``T_R <- MotionPlanner(C_R, eepath, f_R^-1)``, the robot's joint path.

:func:`robot_path` puts the building blocks together: the reach of the grasp (:func:`reach_grasp`:
pre-grasp IK and the follow, :mod:`planboot.planning.ik_follower`), the approach from home
(:mod:`planboot.planning.ompl_planner`) and the retiming (:mod:`planboot.planning.retime`). Why a
reach fails is said by :mod:`planboot.planning.diagnosis`; :data:`REACH_SLACK` and
:func:`near_the_furthest` are the one rule by which a nearer pre-grasp may win over a further follow
(here among one direction's pre-grasp configurations, and in ``approach = "auto"`` among
directions, :func:`planboot.planning.demos.choose_approach`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planboot.errors import PlanningError
from planboot.planning.diagnosis import failure, follow_words, nearness, unreachable_or_blocked, where
from planboot.planning.ee_path import approach_path
from planboot.planning.ik_follower import FollowResult, follow_pose_path, ik_targets, ik_task, pregrasp_candidates
from planboot.planning.model import PlannerModel
from planboot.planning.ompl_planner import PlannerSettings, plan_joint_path
from planboot.planning.retime import retime

__all__ = ["RobotPath", "REACH_SLACK", "near_the_furthest", "validity_fns", "Reach", "reach_grasp", "robot_path"]


@dataclass
class RobotPath:
    """The robot's joint trajectory for a demo, retimed, with the object value it expects."""

    t: np.ndarray  # (m,)
    q: np.ndarray  # (m, d)
    qd: np.ndarray  # (m, d)
    object_q: np.ndarray  # (m,)
    report: dict


REACH_SLACK = 0.1  # fraction of the grasp path a nearer-home pre-grasp may fall short of the best


def near_the_furthest(n_reached: Sequence[int], n_poses: int) -> list[bool]:
    """Which of several follows of one grasp path of ``n_poses`` poses (each reached ``n_reached``
    poses) fall short of the furthest by no more than ``REACH_SLACK`` of the path: those among which
    the nearer pre-grasp wins."""
    best = max(n_reached)
    slack = int(np.ceil(REACH_SLACK * n_poses))
    return [n >= best - slack for n in n_reached]


def validity_fns(scene: PlannerModel, task):
    """The two collision checks of ``robot_path``: ``strict`` (nothing may be touched, with the
    planning margin) and ``pushing`` (the robot may touch the object's moving links)."""
    home = np.asarray(task.robot.home, dtype=float)
    margin = task.planning.collision_margin
    return (
        scene.validity_fn(margin=margin, reference_q=home),
        scene.validity_fn(margin=margin, reference_q=home, touch_object=True),
    )


@dataclass
class Reach:
    """How the robot reaches the grasp and follows the grasp path (``reach_grasp``): the pre-grasp
    configuration, the move in (``descend``) and the follow along the grasp path, with a report."""

    q_pre: np.ndarray
    descend: FollowResult
    follow: FollowResult
    report: dict
    beyond_reach: bool = False  # the follow stopped where the tool point leaves the arm's reach


def reach_grasp(
    scene,
    task,
    model,
    grasp,
    object_path,
    eepath,
    *,
    rng: np.random.Generator,
    ik_reference: np.ndarray | None = None,
    validity=None,
    give_up: tuple[int, float] | None = None,
) -> Reach:
    """Steps 1-2 of :func:`robot_path`: pre-grasp IK, the move in, the follow along the grasp path.

    Raises PlanningError(stage="robot_path") that says which problem it is: *unreachable* (no IK
    solution within the joint limits: the closest errors, the distance from the base against the
    arm's reach), *blocked* (solutions exist but collide: which links touch which, by how much) or
    *the move in ended early* (at what fraction, and why), each with the likely change.
    """
    robot = scene.robot
    pl = task.planning
    home = np.asarray(task.robot.home, dtype=float)
    scene.set_object(model.start)
    strict, pushing = validity if validity is not None else validity_fns(scene, task)
    ik = ik_task(task, fixed_roll=grasp.fixed_roll)
    report: dict = {"grasp_roll": "fixed" if grasp.fixed_roll else task.object.grasp_roll}
    appr = approach_path(model.start, model, grasp, task.robot.tool_offset, step=0.005)
    appr_targets = ik_targets(appr, ik)
    t0 = time.perf_counter()
    reference = home if ik_reference is None else np.asarray(ik_reference, dtype=float)
    search = pregrasp_candidates(
        robot,
        appr_targets[0],
        appr.orientations[0],
        reference,
        strict,
        rng=rng,
        restarts=pl.ik_restarts,
        ik=ik,
        give_up=give_up,
    )
    candidates = search.candidates
    report["pregrasp_candidates"] = len(candidates)
    report["ik_seconds"] = time.perf_counter() - t0
    tool = {"point": np.asarray(task.robot.tool_offset, dtype=float)}  # messages say where the tool point is
    if not candidates:
        raise failure(
            *unreachable_or_blocked(scene, task, search, ik_targets(appr, tool)[0], strict), near=nearness(search)
        )
    tried, stuck = [], []
    t0 = time.perf_counter()
    path_targets = ik_targets(eepath, ik)
    for q_pre in candidates:  # nearest the reference first
        desc = follow_pose_path(
            robot, appr_targets, appr.orientations, q_pre, rng=rng, is_valid=pushing if grasp.contact else strict, **ik
        )
        if desc.stop_reason != "complete":
            stuck.append(desc)
            continue
        fol = follow_pose_path(robot, path_targets, eepath.orientations, desc.q[-1], rng=rng, is_valid=pushing, **ik)
        tried.append((q_pre, desc, fol))
        if fol.stop_reason == "complete":
            break
    report["follow_seconds"] = time.perf_counter() - t0
    if not tried:
        worst = max(stuck, key=lambda f: f.n_reached)
        tool_at = ik_targets(appr, tool)
        raise failure(
            *follow_words(
                scene,
                task,
                worst,
                tool_at,
                "the move in",
                f" of the straight {100 * grasp.approach_distance:.0f} cm from the pre-grasp in to the grasp at "
                f"{np.round(tool_at[-1], 3).tolist()}",
            ),
            near=worst.reached_fraction,
        )
    # The arm is redundant: several pre-grasp configurations (elbow up/down, wrist flipped) may each
    # follow most of the grasp path. Of those within REACH_SLACK of the furthest reach, take the one
    # nearest the reference, so that demos planned from nearby starts use the same arm configuration
    # (demos that switch between configurations give behaviour cloning contradictory labels).
    near = near_the_furthest([f.n_reached for _, _, f in tried], len(eepath.positions))
    q_pre, desc, fol = next(c for c, ok in zip(tried, near, strict=True) if ok)
    report["pregrasp_q"] = q_pre.tolist()
    n = fol.n_reached
    report["reached_fraction"] = float(fol.reached_fraction)
    report["stop_reason"] = fol.stop_reason
    report["reached_waypoints"] = int(n)
    report["object_reached"] = float(object_path[max(n - 1, 0)])
    beyond = False
    if fol.stop_reason != "complete":
        tool_path = ik_targets(eepath, tool)
        beyond = where(scene, task, tool_path[min(n, len(tool_path) - 1)])[1]
        report["stop_detail"] = {
            k: (v if not isinstance(v, list) else [list(map(float, c)) for c in v])
            for k, v in (fol.stop_detail or {}).items()
        }
        report["diagnosis"] = follow_words(
            scene,
            task,
            fol,
            ik_targets(eepath, tool),
            "the follow",
            f" of the grasp path, at q_O = {object_path[max(n - 1, 0)]:.3g}",
        )[0]
    return Reach(q_pre, desc, fol, report, beyond)


def robot_path(
    scene,
    task,
    model,
    grasp,
    object_path,
    eepath,
    *,
    rng: np.random.Generator,
    seed: int,
    ik_reference: np.ndarray | None = None,
    reach: Reach | None = None,
) -> RobotPath:
    """Stage 4 of Algorithm 2: a joint path that reaches the grasp and follows the grasp path.

    1. *Pre-grasp*: IK (damped least squares, restarts) for the grasp pose at the object's start,
       backed off by ``approach_distance`` along the approach axis; several collision-free solutions.
       With ``object.grasp_roll = "free"`` the IK (here and below) is a 5-D task: the tool point and
       the tool's z axis along the approach, the roll about it free.
    2. *Descend and follow*: for each pre-grasp solution, the IK follower moves the tool straight in to
       the grasp (the handle counts as an obstacle, unless the grasp is a contact point on the
       object's surface, ``grasp.contact``) and then along the grasp path (contact between the
       robot and the object's moving links is allowed: that is how it pushes). The candidate that gets
       furthest along the grasp path wins; a partial reach is kept and reported (``diagnosis`` says
       why it stopped and what to change), not an error.
    3. *Approach*: OMPL (RRTConnect) from home to the winning pre-grasp configuration, collision
       checked with a margin against the floor and the whole object, re-checked densely.
    4. *Retime* the whole path to the velocity limits × ``planning.velocity_scale`` and the
       acceleration limits, at the physics rate.

    Steps 1-2 are :func:`reach_grasp`; pass its result as ``reach`` (``approach = "auto"`` has already
    computed it for the chosen direction). ``ik_reference`` (default: home) is the configuration the
    pre-grasp IK starts from and ranks its solutions by; pass another demo's pre-grasp configuration
    (``report["pregrasp_q"]``) to plan a perturbed demo in the same arm configuration.

    Raises PlanningError(stage="robot_path") if home is in collision, no pre-grasp configuration
    exists (unreachable or blocked, see :func:`reach_grasp`), the tool cannot move in to the grasp,
    or OMPL finds no approach.
    """
    robot = scene.robot
    pl = task.planning
    home = np.asarray(task.robot.home, dtype=float)
    scene.set_object(model.start)
    strict, pushing = validity_fns(scene, task)
    if not strict(home):
        raise PlanningError(
            "robot_path",
            f"the home configuration {home.round(3).tolist()} is in collision "
            f"(margin {pl.collision_margin} m): {strict.describe(home)}",
        )
    if reach is None:
        reach = reach_grasp(
            scene,
            task,
            model,
            grasp,
            object_path,
            eepath,
            rng=rng,
            ik_reference=ik_reference,
            validity=(strict, pushing),
        )
    report = dict(reach.report)
    q_pre, desc, fol = reach.q_pre, reach.descend, reach.follow
    n = fol.n_reached
    t0 = time.perf_counter()
    settings = PlannerSettings(
        time_limit=pl.time_limit,
        planner=pl.planner,
        try_straight_line=False,
        max_planner_iterations=pl.rrtstar_iterations if pl.planner == "rrtstar" else None,
    )
    plan = plan_joint_path(
        strict, home, [q_pre], robot.lower, robot.upper, seed=seed, settings=settings, stage="robot_path"
    )
    approach = plan.path
    report["approach_seconds"] = time.perf_counter() - t0
    report["approach_waypoints"] = len(approach)
    report["approach_planner"] = plan.planner
    report["approach_planner_iterations"] = plan.planner_iterations
    report["approach_length"] = plan.path_length
    path = np.vstack([approach, desc.q[1:], fol.q[1:]])
    obj = np.concatenate([np.full(len(approach) + len(desc.q) - 1, model.start), object_path[1:n]])
    # Retime robot and object together: the object column (scaled down, unconstrained) is carried
    # along the same time law, so the demo knows where the object should be at each instant.
    scale = 1e-3
    v = np.asarray(task.robot.velocity_limits) * pl.velocity_scale
    a = np.asarray(task.robot.acceleration_limits)
    t, qa, qda = retime(np.c_[path, scale * obj], np.r_[v, 1e6], np.r_[a, 1e6], 1.0 / task.sim.physics_hz)
    report["duration"] = float(t[-1])
    return RobotPath(t, qa[:, :-1], qda[:, :-1], qa[:, -1] / scale, report)

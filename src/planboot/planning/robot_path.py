"""Robot joint paths: OMPL planning in joint space, an IK follower for end-effector pose paths, retiming.

Three building blocks of Algorithm 2's last stage (``robot_path``):

* :func:`plan_joint_path` -- collision-free joint path from a start to any of several goal
  configurations (OMPL RRTConnect or RRT*), simplified, interpolated and re-checked densely.
* :func:`follow_pose_path` -- warm-started IK along a path of end-effector poses, stopping (without
  raising) at the first pose it cannot follow.
* :func:`retime` -- time-optimal parameterisation (TOPP-RA, ``toppra``) of a piecewise-linear joint path
  under per-joint velocity and acceleration limits, starting and ending at rest.

Determinism of OMPL (measured with ompl 2.0.1 from PyPI)
--------------------------------------------------------
OMPL seeds every random generator it creates from one global seed generator. :func:`plan_joint_path`
calls ``ompl.util.RNG.setSeed`` before it builds the setup (planner, samplers, path simplifier), and
in this OMPL build re-seeding resets that generator even after random numbers were drawn (OMPL still
logs "Random number generation already started", which we silence for that one call). Hence:

* Same ``seed`` + same problem + same validity function => the same path, both within one process
  (any number of calls in between) and across fresh processes -- for RRTConnect, as long as a
  solution is found before ``time_limit`` (the planner stops at its first solution; the simplifier
  runs to convergence, not for a duration). Tested in ``tests/planning/test_robot_path.py``.
* NOT deterministic: anything that stops on wall-clock time. RRT* keeps improving until its budget
  runs out, so with only ``time_limit`` its path depends on machine speed and load; pass
  ``max_planner_iterations`` to stop it after a fixed number of iterations (deterministic, tested)
  instead. (An RRTConnect run that hits ``time_limit`` raises, so it never returns a
  time-dependent path.) Other code that creates OMPL generators between ``setSeed`` and the plan
  (e.g. another thread planning concurrently) breaks the guarantee; planning is single-threaded
  because PyBullet is not thread-safe.
* The straight-line shortcut (``try_straight_line``) uses no randomness at all.

OMPL prints "Info:" lines to stdout while planning; this module leaves OMPL's global log level alone
(applications may call :func:`quiet_ompl`, as the CLI and the executors' workers do).
"""

from __future__ import annotations

import math
import time
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from planboot.errors import ConfigError, PlanningError
from planboot.kinematics.ik import solve_ik
from planboot.kinematics.robot import RobotModel
from planboot.planning.collision import check_path
from planboot.planning.model import PlannerModel
from planboot.planning.reach import ArmReach, arm_reach

__all__ = ["quiet_ompl", "plan_joint_path", "densify", "FollowResult", "follow_pose_path", "retime", "RobotPath",
           "Reach", "reach_grasp", "robot_path", "ArmReach", "arm_reach"]

_PLANNERS = ("rrtconnect", "rrtstar")


def densify(path, max_segment: float) -> np.ndarray:
    """Insert evenly spaced states so that no joint moves more than ``max_segment`` between rows.

    The original waypoints are kept exactly.
    """
    if max_segment <= 0.0:
        raise ConfigError("max_segment", max_segment, "a positive joint step in radians")
    path = np.atleast_2d(np.asarray(path, dtype=float))
    if path.shape[0] < 2:
        return path.copy()
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / max_segment - 1e-9)))
        f = (np.arange(1, n + 1) / n)[:, None]
        seg = a + (b - a) * f
        seg[-1] = b
        out.append(seg)
    return np.vstack(out)


# ------------------------------------------------------------------------------------------------
# OMPL joint-space planning
# ------------------------------------------------------------------------------------------------
def _ompl():
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # pragma: no cover - ompl is a hard requirement of planning
        raise PlanningError("robot_path", f"OMPL is not installed ({exc}); pip install ompl") from exc
    return ob, og, ou


def quiet_ompl() -> None:
    """Keep OMPL's warnings and errors only: it prints Info/Debug lines on stdout by default. For
    applications (the CLI, and every worker process an executor starts); the library never calls it."""
    _, _, ou = _ompl()
    ou.setLogLevel(ou.LOG_WARN)


def _set_ompl_seed(ou, seed: int) -> int:
    """Seed OMPL's global generator (OMPL rejects 0: map any int to [1, 2**31 - 1])."""
    ompl_seed = int(seed) % (2**31 - 1) + 1
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)  # silence "Random number generation already started" (re-seeding works)
    try:
        ou.RNG.setSeed(ompl_seed)
    finally:
        ou.setLogLevel(level)
    return ompl_seed


def plan_joint_path(
    is_valid: Callable[[np.ndarray], bool],
    q_start,
    q_goals: Sequence[np.ndarray],
    lower,
    upper,
    *,
    seed: int,
    time_limit: float = 5.0,
    planner: str = "rrtconnect",
    max_segment: float = 0.05,
    stage: str = "robot_path",
    motion_resolution: float = 0.02,
    check_resolution: float = 0.01,
    max_planner_iterations: int | None = None,
    planner_range: float | None = None,
    try_straight_line: bool = True,
    info: dict | None = None,
) -> np.ndarray:
    """Plan a collision-free joint path from ``q_start`` to any of ``q_goals``.

    Parameters
    ----------
    is_valid:
        ``q -> bool`` (e.g. from :func:`planboot.planning.collision.make_validity_fn`). Called from
        OMPL's planning thread, which is this thread (no multi-threaded planners are used).
    q_start, q_goals:
        Start configuration (d,) and one or more goal configurations (e.g. several IK solutions of a
        grasp pose); the path ends at whichever goal is reached first.
    lower, upper:
        Joint bounds of the state space.
    seed:
        Seeds OMPL's global generator before the setup is built (see the module docstring for what is
        and is not deterministic).
    time_limit:
        Wall-clock budget of the planner (s). RRTConnect stops at its first solution and raises
        :class:`PlanningError` if it reaches the limit first. RRT* always uses the whole budget (or
        ``max_planner_iterations``) to improve its path and raises only if it found no exact solution.
    planner:
        ``"rrtconnect"`` (default) or ``"rrtstar"`` (path-length objective).
    max_segment:
        Largest joint change (rad, per joint) between consecutive rows of the returned path.
    stage:
        Name put in raised :class:`PlanningError`.
    motion_resolution:
        Joint-space (Euclidean, rad) spacing at which OMPL checks motions while planning.
    check_resolution:
        Per-joint spacing (rad) of the final dense re-check with :func:`check_path`.
    max_planner_iterations:
        Optional cap on evaluations of the termination condition (once per iteration for RRT*, once
        per outer loop for RRTConnect): a deterministic budget, which makes RRT* reproducible.
    planner_range:
        Maximum extension length (rad, Euclidean) of the tree planners; ``None`` keeps OMPL's default
        (20 % of the space's extent, ~2.7 rad for the KUKA). Short ranges (0.3-1 rad) make RRT*
        iterations much cheaper with a Python collision checker.
    try_straight_line:
        First try the straight line to each goal (nearest first); if it passes the dense check it is
        returned without calling OMPL.
    info:
        Optional dict filled with statistics: ``goal_index``, ``straight_line``, ``planning_time``,
        ``simplification_time``, ``validity_checks``, ``raw_states``, ``simplified_states``,
        ``ompl_seed``, ``path_length``, ``planner`` (OMPL's name of the planner that ran, e.g.
        ``"RRTConnect"``, ``"RRTstar"``; ``"straight line"`` when no planner was needed),
        ``planner_iterations``.

    Returns
    -------
    np.ndarray (m, d)
        Starts exactly at ``q_start`` and ends exactly at the reached goal.

    Raises
    ------
    PlanningError
        start invalid, all goals invalid, time limit reached without an exact solution, or the dense
        re-check of the final path failed.
    """
    if planner not in _PLANNERS:
        raise ConfigError("planner", planner, f"one of {list(_PLANNERS)}")
    if time_limit <= 0.0:
        raise ConfigError("time_limit", time_limit, "a positive number of seconds")
    if motion_resolution <= 0.0:
        raise ConfigError("motion_resolution", motion_resolution, "a positive joint step in radians")
    lower = np.asarray(lower, dtype=float).ravel()
    upper = np.asarray(upper, dtype=float).ravel()
    d = lower.size
    if upper.size != d or np.any(upper <= lower):
        raise ConfigError("upper", upper.tolist(), "upper bounds of the same size as lower, each > lower")
    q_start = np.asarray(q_start, dtype=float).ravel()
    if q_start.size != d:
        raise ConfigError("q_start", q_start.tolist(), f"a configuration of {d} joints")
    goals = [np.asarray(g, dtype=float).ravel() for g in q_goals]
    if not goals:
        raise ConfigError("q_goals", q_goals, "at least one goal configuration")
    for g in goals:
        if g.size != d:
            raise ConfigError("q_goals", g.tolist(), f"configurations of {d} joints")
    stats = info if info is not None else {}
    stats.update(straight_line=False, planning_time=0.0, simplification_time=0.0, validity_checks=0,
                 planner="straight line", planner_iterations=0)

    if not is_valid(q_start):
        raise PlanningError(stage, f"start configuration is invalid (out of limits or in collision): {q_start.round(4).tolist()}")
    valid_goals = [i for i, g in enumerate(goals) if is_valid(g)]
    if not valid_goals:
        raise PlanningError(stage, f"all {len(goals)} goal configuration(s) are invalid (out of limits or in collision)")

    def finish(path: np.ndarray, goal_index: int) -> np.ndarray:
        path = densify(path, max_segment)
        path[0] = q_start
        path[-1] = goals[goal_index]
        ok, bad = check_path(is_valid, path, check_resolution)
        if not ok:
            raise PlanningError(
                stage,
                f"path re-check failed: state near waypoint {bad} of {len(path)} is in collision at "
                f"resolution {check_resolution} rad (plan with a larger collision margin or finer motion_resolution)",
            )
        stats["goal_index"] = goal_index
        stats["path_length"] = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
        return path

    if try_straight_line:
        order = sorted(valid_goals, key=lambda i: float(np.max(np.abs(goals[i] - q_start))))
        for i in order:
            line = np.vstack([q_start, goals[i]])
            if check_path(is_valid, line, check_resolution)[0]:
                stats["straight_line"] = True
                return finish(line, i)

    ob, og, ou = _ompl()
    stats["ompl_seed"] = _set_ompl_seed(ou, seed)

    space = ob.RealVectorStateSpace(d)
    bounds = ob.RealVectorBounds(d)
    for j in range(d):
        bounds.setLow(j, float(lower[j]))
        bounds.setHigh(j, float(upper[j]))
    space.setBounds(bounds)
    ss = og.SimpleSetup(space)
    counter = [0]
    failure: list[BaseException] = []

    def _checker(state) -> bool:
        # An exception must not unwind through OMPL's C++ frames: remember it, report the state as
        # invalid, and stop the planner (see _stop); it is re-raised after solve() returns.
        if failure:
            return False
        counter[0] += 1
        try:
            return bool(is_valid(np.fromiter((state[j] for j in range(d)), dtype=float, count=d)))
        except BaseException as exc:  # noqa: BLE001 - re-raised below, after OMPL returned
            failure.append(exc)
            return False

    ss.setStateValidityChecker(_checker)
    si = ss.getSpaceInformation()
    si.setStateValidityCheckingResolution(min(1.0, motion_resolution / space.getMaximumExtent()))

    start = space.allocState()
    start[0:d] = q_start.tolist()
    ss.setStartState(start)
    goal = ob.GoalStates(si)
    goal_states = []
    for i in valid_goals:
        s = space.allocState()
        s[0:d] = goals[i].tolist()
        goal.addState(s)
        goal_states.append(s)
    ss.setGoal(goal)
    if planner == "rrtconnect":
        plan = og.RRTConnect(si)
    else:
        plan = og.RRTstar(si)
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    if planner_range is not None:
        if planner_range <= 0.0:
            raise ConfigError("planner_range", planner_range, "a positive distance in radians or None")
        plan.setRange(float(planner_range))
    ss.setPlanner(plan)
    ss.setup()
    stats["planner"] = plan.getName()

    t0 = time.perf_counter()
    n_calls = [0]
    cap = max_planner_iterations

    def _stop() -> bool:
        if failure:
            return True
        n_calls[0] += 1
        if cap is not None and n_calls[0] > cap:
            return True
        return time.perf_counter() - t0 > time_limit

    ptc = ob.PlannerTerminationCondition(_stop)
    status = ss.solve(ptc)
    if failure:
        raise failure.pop()  # pop: no reference cycle exception -> frame -> list
    stats["planning_time"] = time.perf_counter() - t0
    stats["planner_iterations"] = n_calls[0]
    exact = status.getStatus() == ob.PlannerStatus.EXACT_SOLUTION and ss.haveExactSolutionPath()
    if not exact:
        stats["validity_checks"] = counter[0]
        reason = (
            f"time limit reached ({time_limit:.3g} s)"
            if cap is None or n_calls[0] <= cap
            else f"iteration budget reached ({cap} iterations)"
        )
        raise PlanningError(
            stage,
            f"{reason} without an exact solution ({planner}, status {status.asString()}, "
            f"{counter[0]} validity checks); the goal may be unreachable",
        )
    raw = ss.getSolutionPath()
    stats["raw_states"] = raw.getStateCount()
    t1 = time.perf_counter()
    ss.simplifySolution()  # duration 0 => simplify until no further improvement (deterministic)
    if failure:
        raise failure.pop()  # pop: no reference cycle exception -> frame -> list
    stats["simplification_time"] = time.perf_counter() - t1
    sol = ss.getSolutionPath()
    states = sol.getStates()
    path = np.array([[s[j] for j in range(d)] for s in states], dtype=float)
    stats["simplified_states"] = len(path)
    stats["validity_checks"] = counter[0]
    end = path[-1]
    goal_index = min(valid_goals, key=lambda i: float(np.max(np.abs(goals[i] - end))))
    if float(np.max(np.abs(goals[goal_index] - end))) > 1e-9:  # pragma: no cover - OMPL ends on a goal state
        path = np.vstack([path, goals[goal_index]])
    return finish(path, goal_index)


# ------------------------------------------------------------------------------------------------
# IK follower for end-effector pose paths
# ------------------------------------------------------------------------------------------------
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
    :func:`plan_joint_path`) and ``is_valid`` (if given) accepts it. Otherwise up to
    ``perturbation_retries`` more attempts start from the previous solution plus Gaussian noise of
    std ``perturbation_scale`` rad drawn from ``rng``. The follower stops at the first pose that
    cannot be followed and reports how far it got; only the motion *between* waypoints is not
    collision-checked (use :func:`check_path` on ``result.q`` if the poses are far apart).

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
            "positions/orientations_xyzw", (positions.shape, orientations.shape), "arrays of shape (n, 3) and (n, 4), n >= 1"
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
                if closest is None or (res.position_error / 1e-3 + res.rotation_error / 0.01
                                       < closest.position_error / 1e-3 + closest.rotation_error / 0.01):
                    closest = res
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


# ------------------------------------------------------------------------------------------------
# Retiming
# ------------------------------------------------------------------------------------------------
# A waypoint where the path turns by more than 90 degrees is a stop (cos of the turn < this): the spline
# must nearly stop in such a corner anyway, and stopping exactly at it is mostly faster. Measured on five
# random 7-joint paths (tests' test_retime_planned_like_path...): 18.58 s in all when stopping at turns
# > 90 degrees, 18.66 s at turns > 120 degrees, 18.84 s never stopping (one path of the five is slower,
# 4.11 s against 4.04 s); on the built-in tasks' demos, 5 of 8 shorter and one longer (commit message).
REVERSAL_COS = 0.0


@contextmanager
def _quiet_toppra():
    """toppra logs every grid point of its passes at DEBUG and each solve at INFO (and a failure at
    WARNING, which :func:`retime` reports itself): silence its logger for one call, then restore it."""
    import logging

    logger = logging.getLogger("toppra")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


def _toppra_piece(knots: np.ndarray, V: np.ndarray, A: np.ndarray, grid_step: float):
    """The time-optimal trajectory along the natural cubic spline through ``knots`` (chord-length
    parameter), from rest to rest, under |qd| <= V and |qdd| <= A (TOPP-RA, toppra's seidel LP
    solver: deterministic), with constant sddot between grid points (``ParametrizeConstAccel``)."""
    import toppra
    import toppra.algorithm
    import toppra.constraint

    s_knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))])
    L = float(s_knots[-1])
    path = toppra.SplineInterpolator(s_knots, knots, bc_type="natural")
    grid = np.linspace(0.0, L, max(20, int(math.ceil(L / grid_step))) + 1)
    constraints = [toppra.constraint.JointVelocityConstraint(np.c_[-V, V]),
                   toppra.constraint.JointAccelerationConstraint(np.c_[-A, A])]
    algo = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel",
                                   parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise PlanningError("robot_path", f"toppra found no time parameterisation of the joint path "
                                          f"({algo.problem_data.return_code}); the path may be degenerate")
    return traj


def retime(
    path,
    velocity_limits,
    acceleration_limits,
    dt: float,
    *,
    resample_step: float = 0.02,
    grid_step: float | None = None,
    max_refinements: int = 8,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time-parameterise a piecewise-linear joint path under velocity and acceleration limits.

    Method
    ------
    1. Consecutive duplicate waypoints are dropped; the path is cut at every *reversal*, a waypoint
       where it turns by more than 90 degrees (``REVERSAL_COS``; the arm stops there, as it must at a
       true reversal).
    2. Each piece is resampled so that no joint moves more than ``resample_step`` between knots
       (original waypoints kept), and a natural cubic spline ``q(s)`` through its knots, ``s`` the
       cumulative chord length, is its geometric path: C2, through every knot, close to the polyline
       in between (its deviation grows with corner sharpness and is at most ~0.2 ``resample_step``;
       0 on straight lines). Re-check the result with :func:`check_path` when clearance is tight.
    3. Each piece gets the time-optimal parameterisation from rest to rest under ``|qd_j| <= v_j``
       and ``|qdd_j| <= a_j`` by TOPP-RA (Pham & Pham 2018; ``toppra``) on a uniform grid in ``s``
       (step ``grid_step``, default ``resample_step / 4``), constant ``sddot`` between grid points.
    4. The pieces are played one after the other; the duration is rounded up to a multiple of ``dt``
       (uniformly slowing the whole by < dt / T). The samples are then checked -- ``|qd|`` and
       ``|qdd|`` by differences of ``qd`` and second differences of ``q`` -- and the trajectory is
       uniformly slowed (``T -> c T``) until they meet the limits; this only corrects the grid's
       discretisation error (TOPP-RA enforces the limits at the grid points).

    Straight segments get the time-optimal trapezoidal/triangular profile; reversals come to rest.
    A 1 rad out-and-back path at v = 1, a = 2 takes 3.0 s, the optimum (the hand-written
    reachability pass this replaced took 3.2 s); deterministic (no randomness, no time limits).

    Parameters
    ----------
    path:
        Waypoints (n, d).
    velocity_limits, acceleration_limits:
        Positive per-joint limits (d,) in rad/s and rad/s^2.
    dt:
        Sampling period of the output (s).

    Returns
    -------
    (t, q, qd)
        ``t = dt * arange(m)``; ``q[0]`` and ``q[-1]`` are the path's endpoints exactly; ``qd[0]`` and
        ``qd[-1]`` are zero. A path with a single distinct waypoint gives ``m = 1``.
    """
    path = np.atleast_2d(np.asarray(path, dtype=float))
    n, d = path.shape
    V = np.asarray(velocity_limits, dtype=float).ravel()
    A = np.asarray(acceleration_limits, dtype=float).ravel()
    if V.size != d or np.any(~np.isfinite(V)) or np.any(V <= 0):
        raise ConfigError("velocity_limits", V.tolist(), f"{d} positive finite values")
    if A.size != d or np.any(~np.isfinite(A)) or np.any(A <= 0):
        raise ConfigError("acceleration_limits", A.tolist(), f"{d} positive finite values")
    if not dt > 0:
        raise ConfigError("dt", dt, "a positive time step in seconds")
    if n == 0:
        raise ConfigError("path", path.shape, "at least one waypoint")
    keep = np.concatenate([[True], np.max(np.abs(np.diff(path, axis=0)), axis=1) > 1e-12])
    pts = path[keep]
    if len(pts) == 1:
        return np.zeros(1), path[:1].copy(), np.zeros((1, d))

    u = np.diff(pts, axis=0)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    cuts = [0, *(1 + np.flatnonzero(np.sum(u[:-1] * u[1:], axis=1) < REVERSAL_COS)), len(pts) - 1]
    h = resample_step / 4.0 if grid_step is None else float(grid_step)
    with _quiet_toppra():
        pieces = [_toppra_piece(densify(pts[a:b + 1], resample_step), V, A, h) for a, b in zip(cuts[:-1], cuts[1:])]
    durations = np.array([float(p.duration) for p in pieces])
    starts = np.concatenate([[0.0], np.cumsum(durations)])
    T0 = float(starts[-1])

    def sample(T: float):
        m = max(1, int(math.ceil(T / dt - 1e-9)))
        c = m * dt / T0  # time stretch >= 1
        t = np.arange(m + 1) * dt
        tau = t / c
        k = np.clip(np.searchsorted(starts, tau, side="right") - 1, 0, len(pieces) - 1)
        q, qd = np.empty((m + 1, d)), np.empty((m + 1, d))
        for i, piece in enumerate(pieces):
            at = k == i
            if at.any():
                r = np.clip(tau[at] - starts[i], 0.0, durations[i])
                q[at], qd[at] = piece(r), piece(r, 1) / c
        q[0], q[-1] = path[0], path[-1]
        qd[0], qd[-1] = 0.0, 0.0
        return t, q, qd

    T = T0
    for _ in range(max_refinements):
        t, q, qd = sample(T)
        rv = float(np.max(np.abs(qd) / V))
        ra = 0.0
        if len(t) > 2:
            ra = max(
                float(np.max(np.abs(np.diff(qd, axis=0)) / dt / A)),
                float(np.max(np.abs(q[2:] - 2.0 * q[1:-1] + q[:-2]) / dt**2 / A)),
            )
        scale = max(rv, math.sqrt(ra) if ra > 0 else 0.0)
        if scale <= 1.0 + 1e-9:
            break
        T = T * max(scale, 1.0 + 1e-6) * 1.001
    return t, q, qd


# ------------------------------------------------------------------------------------------------
# Algorithm 2, stage 4: T_R <- MotionPlanner(C_R, eepath, f_R^-1)
# ------------------------------------------------------------------------------------------------
@dataclass
class RobotPath:
    """The robot's joint trajectory for a demo, retimed, with the object value it expects."""

    t: np.ndarray  # (m,)
    q: np.ndarray  # (m, d)
    qd: np.ndarray  # (m, d)
    object_q: np.ndarray  # (m,)
    report: dict


REACH_SLACK = 0.1  # fraction of the grasp path a nearer-home pre-grasp may fall short of the best


def ik_task(task) -> dict:
    """The IK's task for ``object.grasp_roll``: ``{}`` (6-D, "fixed") or the 5-D task of a free roll,
    the tool point on the grasp point and the tool's z axis along the approach (``solve_ik``'s
    ``free_axis`` and ``point``)."""
    if task.object.grasp_roll == "free":
        return {"free_axis": np.array([0.0, 0.0, 1.0]), "point": np.asarray(task.robot.tool_offset, dtype=float)}
    return {}


def ik_targets(poses, ik: dict) -> np.ndarray:
    """Where the IK puts its point for each link pose of ``poses`` (a ``PosePath``): the link origin
    (6-D), or the tool point (5-D: origin + R · tool offset)."""
    if "point" not in ik:
        return poses.positions
    from scipy.spatial.transform import Rotation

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


def _pregrasp_candidates(robot, position, orientation, home, is_valid, *, rng, restarts, n_candidates=4,
                         ik: dict | None = None) -> PregraspSearch:
    """Collision-free IK solutions for the pre-grasp pose: the one nearest ``home`` (the IK's first
    seed) first, then others."""
    out, blocked, closest, solutions = [], [], None, 0
    starts = [home] + [rng.uniform(robot.lower, robot.upper) for _ in range(3 * n_candidates)]
    for q0 in starts:
        res = solve_ik(robot, position, orientation, q0, rng=rng, restarts=restarts, **(ik or {}))
        if not res.success:
            if closest is None or (res.position_error / 1e-3 + res.rotation_error / 0.01
                                   < closest.position_error / 1e-3 + closest.rotation_error / 0.01):
                closest = res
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


def fix_hint(task, *, far: bool, angle_only: bool = False) -> str:
    """The change most likely to help, in the task file's words (a free object has no
    ``object.approach``: it is approached along its axis)."""
    roll = ', or set object.grasp_roll = "free"' if task.object.grasp_roll == "fixed" else ""
    approach = ("" if task.object.free else 'object.approach (or "auto")' if task.object.approach != "auto"
                else "object.approach (to a direction other than auto's)")
    if far:
        return "move the object (or robot.base_position) nearer the robot"
    if angle_only and approach:
        return f"the point is within reach but not along this approach: change {approach}{roll}"
    if angle_only:
        return f"the point is within reach but not with the tool along object.axis{roll}"
    return f"move the object, or change {approach + ' or ' if approach else ''}robot.tool_offset{roll}"


def _where(scene, task, point) -> tuple[str, bool]:
    """'1.12 m from the robot's base, 0.99 m from its shoulder 'j2' (the arm reaches 0.95 m from
    there)', and whether the point is beyond (or at the very edge of) that reach."""
    base = float(np.linalg.norm(np.asarray(point) - np.asarray(task.robot.base_position, dtype=float)))
    r = scene.arm_reach()
    dist = float(np.linalg.norm(np.asarray(point) - r.shoulder))
    return (f"{base:.2f} m from the robot's base and {dist:.2f} m from its shoulder {r.joint!r}, which reaches "
            f"{r.reach:.2f} m at most"), dist > 0.97 * r.reach


def _contacts(scene, validity, qs, limit: int = 3) -> str:
    """The contacts of colliding configurations ``qs``, aggregated: each touching pair, how close
    (the worst over ``qs``) and in how many of them."""
    pairs: dict[tuple, list] = {}
    for q in qs:
        seen = {}
        for a, b, c, d in validity.collisions(q):
            seen[(a, b, c)] = min(d, seen.get((a, b, c), np.inf))
        for key, d in seen.items():
            pairs.setdefault(key, []).append(d)
    ranked = sorted(pairs.items(), key=lambda kv: (-len(kv[1]), min(kv[1])))
    words = [scene.contact_words((*key, min(ds)))
             + (f" (in {len(ds)} of {len(qs)})" if len(qs) > 1 else "") for key, ds in ranked[:limit]]
    more = f" and {len(ranked) - limit} more" if len(ranked) > limit else ""
    return "; ".join(words) + more if words else "no contact"


def unreachable_or_blocked(scene, task, search: PregraspSearch, position, validity) -> tuple[str, str, bool]:
    """Why no pre-grasp configuration was found: one line that names the likely fix, a short form
    (``approach = "auto"`` lists it for each direction it rejects), and whether it is out of reach."""
    at = np.round(np.asarray(position), 3).tolist()
    where, far = _where(scene, task, position)
    if search.solutions == 0:
        c = search.closest
        close = (f" (closest: {100 * c.position_error:.1f} cm and {np.degrees(c.rotation_error):.1f}° off)"
                 if c is not None else "")
        angle_only = c is not None and c.position_error < 0.01 and c.rotation_error > np.deg2rad(1.0) and not far
        return (f"unreachable: no IK solution within the joint limits for the pre-grasp (tool point at {at}){close}, "
                f"{where}: " + fix_hint(task, far=far, angle_only=angle_only), f"unreachable{close}", far)
    return (f"blocked: {search.solutions} IK solution{'s' if search.solutions > 1 else ''} reach the pre-grasp (tool "
            f"point at {at}) but every one collides: {_contacts(scene, validity, search.blocked)}: "
            + fix_hint(task, far=False), f"blocked ({_contacts(scene, validity, search.blocked, limit=1)})", False)


def follow_words(scene, task, fol, targets, what: str, total: str = "") -> tuple[str, str]:
    """Why a follow stopped early (``fol.stop_detail``): one line that names the likely fix, and a
    short form."""
    d = fol.stop_detail or {}
    head = f"{what} ended at {100 * fol.reached_fraction:.0f}%{total} ({fol.stop_reason})"
    short = f"{what} ended at {100 * fol.reached_fraction:.0f}% ({fol.stop_reason})"
    i = d.get("pose", fol.n_reached)
    where, far = _where(scene, task, targets[min(i, len(targets) - 1)])
    if fol.stop_reason == "ik_failed":
        close = (f" (closest: {100 * d['position_error']:.1f} cm and {np.degrees(d['rotation_error']):.1f}° off)"
                 if "position_error" in d else "")
        angle_only = ("position_error" in d and d["position_error"] < 0.01 and d["rotation_error"] > np.deg2rad(1.0)
                      and not far)
        return (f"{head}: no IK solution within the joint limits for the next pose{close}, its tool point {where}: "
                + fix_hint(task, far=far, angle_only=angle_only), short)
    if fol.stop_reason == "joint_jump":
        name = scene.robot.joint_names[d["joint"]] if "joint" in d else "a joint"
        roll = ', or set object.grasp_roll = "free"' if task.object.grasp_roll == "fixed" else ""
        change = "move the object" if task.object.free else 'change object.approach (or "auto") or move the object'
        if task.object.approach == "auto":
            change = "move the object, or write another object.approach than auto's"
        return (f"{head}: the next pose needs {name!r} to turn {d.get('jump', float('nan')):.2f} rad at once (a joint "
                f"limit or a singularity is in the way): {change}{roll}", short)
    if fol.stop_reason == "collision":
        hits = sorted(d.get("collisions", []), key=lambda h: h[3])[:3]
        words = "; ".join(scene.contact_words(h) for h in hits) or "a contact"
        return f"{head}: at the next pose {words}: " + fix_hint(task, far=False), short
    return head, short


def _failure(message: str, short: str, far: bool = False) -> PlanningError:
    err = PlanningError("robot_path", message)
    err.short = short  # what approach = "auto" says of a direction it rejects
    err.far = far  # the point is beyond the arm's reach
    return err


def validity_fns(scene: PlannerModel, task):
    """The two collision checks of ``robot_path``: ``strict`` (nothing may be touched, with the
    planning margin) and ``pushing`` (the robot may touch the object's moving links)."""
    home = np.asarray(task.robot.home, dtype=float)
    margin = task.planning.collision_margin
    return (scene.validity_fn(margin=margin, reference_q=home),
            scene.validity_fn(margin=margin, reference_q=home, touch_object=True))


@dataclass
class Reach:
    """How the robot reaches the grasp and follows the grasp path (``reach_grasp``): the pre-grasp
    configuration, the move in (``descend``) and the follow along the grasp path, with a report."""

    q_pre: np.ndarray
    descend: FollowResult
    follow: FollowResult
    report: dict


def reach_grasp(scene, task, model, grasp, object_path, eepath, *, rng: np.random.Generator,
                ik_reference: np.ndarray | None = None, validity=None) -> Reach:
    """Steps 1-2 of :func:`robot_path`: pre-grasp IK, the move in, the follow along the grasp path.

    Raises PlanningError(stage="robot_path") that says which problem it is: *unreachable* (no IK
    solution within the joint limits: the closest errors, the distance from the base against the
    arm's reach), *blocked* (solutions exist but collide: which links touch which, by how much) or
    *the move in ended early* (at what fraction, and why), each with the likely change.
    """
    from planboot.planning.ee_path import approach_path

    robot = scene.robot
    pl = task.planning
    home = np.asarray(task.robot.home, dtype=float)
    scene.set_object(model.start)
    strict, pushing = validity if validity is not None else validity_fns(scene, task)
    ik = ik_task(task)
    report: dict = {"grasp_roll": task.object.grasp_roll}
    appr = approach_path(model.start, model, grasp, task.robot.tool_offset, step=0.005)
    appr_targets = ik_targets(appr, ik)
    t0 = time.perf_counter()
    reference = home if ik_reference is None else np.asarray(ik_reference, dtype=float)
    search = _pregrasp_candidates(robot, appr_targets[0], appr.orientations[0], reference, strict,
                                  rng=rng, restarts=pl.ik_restarts, ik=ik)
    candidates = search.candidates
    report["pregrasp_candidates"] = len(candidates)
    report["ik_seconds"] = time.perf_counter() - t0
    tool = {"point": np.asarray(task.robot.tool_offset, dtype=float)}  # messages say where the tool point is
    if not candidates:
        raise _failure(*unreachable_or_blocked(scene, task, search, ik_targets(appr, tool)[0], strict))
    tried, stuck = [], []
    t0 = time.perf_counter()
    path_targets = ik_targets(eepath, ik)
    for q_pre in candidates:  # nearest the reference first
        desc = follow_pose_path(robot, appr_targets, appr.orientations, q_pre, rng=rng,
                                is_valid=pushing if grasp.contact else strict, **ik)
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
        raise _failure(*follow_words(
            scene, task, worst, tool_at, "the move in",
            f" of the straight {100 * grasp.approach_distance:.0f} cm from the pre-grasp in to the grasp at "
            f"{np.round(tool_at[-1], 3).tolist()}"))
    # The arm is redundant: several pre-grasp configurations (elbow up/down, wrist flipped) may each
    # follow most of the grasp path. Of those within REACH_SLACK of the furthest reach, take the one
    # nearest the reference, so that demos planned from nearby starts use the same arm configuration
    # (demos that switch between configurations give behaviour cloning contradictory labels).
    best_n = max(f.n_reached for _, _, f in tried)
    slack = int(np.ceil(REACH_SLACK * len(eepath.positions)))
    q_pre, desc, fol = next(c for c in tried if c[2].n_reached >= best_n - slack)
    report["pregrasp_q"] = q_pre.tolist()
    n = fol.n_reached
    report["reached_fraction"] = float(fol.reached_fraction)
    report["stop_reason"] = fol.stop_reason
    report["reached_waypoints"] = int(n)
    report["object_reached"] = float(object_path[max(n - 1, 0)])
    if fol.stop_reason != "complete":
        report["stop_detail"] = {k: (v if not isinstance(v, list) else [list(map(float, c)) for c in v])
                                 for k, v in (fol.stop_detail or {}).items()}
        report["diagnosis"] = follow_words(scene, task, fol, ik_targets(eepath, tool), "the follow",
                                           f" of the grasp path, at q_O = {object_path[max(n - 1, 0)]:.3g}")[0]
    return Reach(q_pre, desc, fol, report)


def robot_path(scene, task, model, grasp, object_path, eepath, *, rng: np.random.Generator, seed: int,
               ik_reference: np.ndarray | None = None, reach: Reach | None = None) -> RobotPath:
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
        raise PlanningError("robot_path", f"the home configuration {home.round(3).tolist()} is in collision "
                            f"(margin {pl.collision_margin} m): {strict.describe(home)}")
    if reach is None:
        reach = reach_grasp(scene, task, model, grasp, object_path, eepath, rng=rng, ik_reference=ik_reference,
                            validity=(strict, pushing))
    report = dict(reach.report)
    q_pre, desc, fol = reach.q_pre, reach.descend, reach.follow
    n = fol.n_reached
    t0 = time.perf_counter()
    info: dict = {}
    approach = plan_joint_path(strict, home, [q_pre], robot.lower, robot.upper, seed=seed,
                               time_limit=pl.time_limit, planner=pl.planner, stage="robot_path",
                               max_planner_iterations=pl.rrtstar_iterations if pl.planner == "rrtstar" else None,
                               try_straight_line=False, info=info)
    report["approach_seconds"] = time.perf_counter() - t0
    report["approach_waypoints"] = len(approach)
    report["approach_planner"] = info["planner"]
    report["approach_planner_iterations"] = info["planner_iterations"]
    report["approach_length"] = info["path_length"]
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

"""Joint-space planning with OMPL: a collision-free joint path from a start to any of several goals.

:func:`plan_joint_path` plans with RRTConnect or RRT* (:data:`PLANNERS`), simplifies, interpolates
(:func:`planboot.planning.retime.densify`) and re-checks the path densely. Its knobs are one
:class:`PlannerSettings`; it returns a :class:`JointPlan`, the path with what the planner did.
Stage 1 (``object_plan``) plans the object's path with it, stage 4 (``robot_path``) the robot's
approach.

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

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planboot.errors import ConfigError, PlanningError
from planboot.planning.collision import check_path
from planboot.planning.retime import densify
from planboot.planning.settings import PLANNERS  # the owner's names, read by the task spec too

__all__ = ["PLANNERS", "PlannerSettings", "JointPlan", "plan_joint_path", "quiet_ompl"]


@dataclass(frozen=True)
class PlannerSettings:
    """How :func:`plan_joint_path` plans (each field is checked when the settings are made).

    Attributes
    ----------
    time_limit:
        Wall-clock budget of the planner (s). RRTConnect stops at its first solution and raises
        :class:`PlanningError` if it reaches the limit first. RRT* always uses the whole budget (or
        ``max_planner_iterations``) to improve its path and raises only if it found no exact solution.
    planner:
        ``"rrtconnect"`` (default) or ``"rrtstar"`` (path-length objective).
    max_segment:
        Largest joint change (rad, per joint) between consecutive rows of the returned path.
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
    """

    time_limit: float = 5.0
    planner: str = "rrtconnect"
    max_segment: float = 0.05
    motion_resolution: float = 0.02
    check_resolution: float = 0.01
    max_planner_iterations: int | None = None
    planner_range: float | None = None
    try_straight_line: bool = True

    def __post_init__(self):
        if self.planner not in PLANNERS:
            raise ConfigError("planner", self.planner, f"one of {list(PLANNERS)}")
        if self.time_limit <= 0.0:
            raise ConfigError("time_limit", self.time_limit, "a positive number of seconds")
        if self.max_segment <= 0.0:
            raise ConfigError("max_segment", self.max_segment, "a positive joint step in radians")
        if self.motion_resolution <= 0.0:
            raise ConfigError("motion_resolution", self.motion_resolution, "a positive joint step in radians")
        if self.planner_range is not None and self.planner_range <= 0.0:
            raise ConfigError("planner_range", self.planner_range, "a positive distance in radians or None")


@dataclass(frozen=True)
class JointPlan:
    """What :func:`plan_joint_path` returns: the path, and what the planner did to find it.

    Attributes
    ----------
    path:
        (m, d): starts exactly at ``q_start`` and ends exactly at the reached goal, no joint moving
        more than ``max_segment`` between rows.
    goal_index:
        Which of ``q_goals`` the path reaches.
    path_length:
        Euclidean length of the path in joint space (rad).
    straight_line:
        The straight line to the goal was free, and OMPL was not called.
    planner:
        OMPL's name of the planner that ran (``"RRTConnect"``, ``"RRTstar"``), or ``"straight line"``.
    planner_iterations:
        Evaluations of the termination condition (0 for a straight line).
    planning_time, simplification_time:
        Seconds in OMPL's solve and in its path simplifier.
    validity_checks:
        Calls of ``is_valid`` made by OMPL.
    ompl_seed:
        The seed OMPL's global generator got (``None`` for a straight line).
    raw_states, simplified_states:
        States of OMPL's solution before and after simplification (``None`` for a straight line).
    """

    path: np.ndarray
    goal_index: int
    path_length: float
    straight_line: bool
    planner: str
    planner_iterations: int
    planning_time: float
    simplification_time: float
    validity_checks: int
    ompl_seed: int | None
    raw_states: int | None
    simplified_states: int | None


def _ompl():
    try:  # lazy: OMPL's C++ extension loads when a plan is made, and a missing one is a PlanningError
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
    settings: PlannerSettings | None = None,
    stage: str = "robot_path",
) -> JointPlan:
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
    settings:
        The planner, its budget and resolutions (:class:`PlannerSettings`; default its defaults).
    stage:
        Name put in raised :class:`PlanningError`.

    Returns
    -------
    JointPlan
        The path (starts exactly at ``q_start``, ends exactly at the reached goal) and the planner's
        statistics.

    Raises
    ------
    PlanningError
        start invalid, all goals invalid, time limit reached without an exact solution, or the dense
        re-check of the final path failed.
    """
    settings = PlannerSettings() if settings is None else settings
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
    stats = dict(
        straight_line=False,
        planning_time=0.0,
        simplification_time=0.0,
        validity_checks=0,
        planner="straight line",
        planner_iterations=0,
        ompl_seed=None,
        raw_states=None,
        simplified_states=None,
    )

    if not is_valid(q_start):
        raise PlanningError(
            stage, f"start configuration is invalid (out of limits or in collision): {q_start.round(4).tolist()}"
        )
    valid_goals = [i for i, g in enumerate(goals) if is_valid(g)]
    if not valid_goals:
        raise PlanningError(
            stage, f"all {len(goals)} goal configuration(s) are invalid (out of limits or in collision)"
        )

    def finish(path: np.ndarray, goal_index: int) -> JointPlan:
        path = densify(path, settings.max_segment)
        path[0] = q_start
        path[-1] = goals[goal_index]
        ok, bad = check_path(is_valid, path, settings.check_resolution)
        if not ok:
            raise PlanningError(
                stage,
                f"path re-check failed: state near waypoint {bad} of {len(path)} is in collision at "
                f"resolution {settings.check_resolution} rad (plan with a larger collision margin or finer "
                "motion_resolution)",
            )
        return JointPlan(
            path=path,
            goal_index=goal_index,
            path_length=float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))),
            **stats,
        )

    if settings.try_straight_line:
        order = sorted(valid_goals, key=lambda i: float(np.max(np.abs(goals[i] - q_start))))
        for i in order:
            line = np.vstack([q_start, goals[i]])
            if check_path(is_valid, line, settings.check_resolution)[0]:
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
    si.setStateValidityCheckingResolution(min(1.0, settings.motion_resolution / space.getMaximumExtent()))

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
    if settings.planner == "rrtconnect":
        plan = og.RRTConnect(si)
    else:
        plan = og.RRTstar(si)
        ss.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
    if settings.planner_range is not None:
        plan.setRange(float(settings.planner_range))
    ss.setPlanner(plan)
    ss.setup()
    stats["planner"] = plan.getName()

    t0 = time.perf_counter()
    n_calls = [0]
    cap = settings.max_planner_iterations

    def _stop() -> bool:
        if failure:
            return True
        n_calls[0] += 1
        if cap is not None and n_calls[0] > cap:
            return True
        return time.perf_counter() - t0 > settings.time_limit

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
            f"time limit reached ({settings.time_limit:.3g} s)"
            if cap is None or n_calls[0] <= cap
            else f"iteration budget reached ({cap} iterations)"
        )
        raise PlanningError(
            stage,
            f"{reason} without an exact solution ({settings.planner}, status {status.asString()}, "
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

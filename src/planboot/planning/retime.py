"""Joint paths in time: resampling (:func:`densify`) and time-optimal retiming (:func:`retime`).

:func:`retime` is the time-optimal parameterisation (TOPP-RA, ``toppra``) of a piecewise-linear joint
path under per-joint velocity and acceleration limits, starting and ending at rest: the last step of
stage 4 (``robot_path``). :func:`densify` inserts states so that no joint moves more than a step
between rows (used here, and by :func:`planboot.planning.ompl_planner.plan_joint_path`).
"""

from __future__ import annotations

import logging
import math
from contextlib import contextmanager

import numpy as np

from planboot.errors import ConfigError, PlanningError

__all__ = ["densify", "retime", "REVERSAL_COS"]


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
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(1, int(math.ceil(float(np.max(np.abs(b - a))) / max_segment - 1e-9)))
        f = (np.arange(1, n + 1) / n)[:, None]
        seg = a + (b - a) * f
        seg[-1] = b
        out.append(seg)
    return np.vstack(out)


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
    import toppra  # lazy: 0.5 s to import (measured), paid by the first retiming only
    import toppra.algorithm
    import toppra.constraint

    s_knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(knots, axis=0), axis=1))])
    L = float(s_knots[-1])
    path = toppra.SplineInterpolator(s_knots, knots, bc_type="natural")
    grid = np.linspace(0.0, L, max(20, int(math.ceil(L / grid_step))) + 1)
    constraints = [
        toppra.constraint.JointVelocityConstraint(np.c_[-V, V]),
        toppra.constraint.JointAccelerationConstraint(np.c_[-A, A]),
    ]
    algo = toppra.algorithm.TOPPRA(
        constraints, path, gridpoints=grid, solver_wrapper="seidel", parametrizer="ParametrizeConstAccel"
    )
    traj = algo.compute_trajectory(0.0, 0.0)
    if traj is None:
        raise PlanningError(
            "robot_path",
            f"toppra found no time parameterisation of the joint path "
            f"({algo.problem_data.return_code}); the path may be degenerate",
        )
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
       0 on straight lines). Re-check the result with ``planning.collision.check_path`` when clearance is tight.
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
        pieces = [
            _toppra_piece(densify(pts[a : b + 1], resample_step), V, A, h)
            for a, b in zip(cuts[:-1], cuts[1:], strict=True)
        ]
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

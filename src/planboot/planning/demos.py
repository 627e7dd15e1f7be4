"""Algorithm 2 of the paper, ``InitialMPDemos``: a demonstration planned from kinematics alone.

    T_O    <- MotionPlanner(C_O, q_O*)          object_plan.object_plan
    g      <- EstimateGrasp(C_O, f_O)           grasp.estimate_grasp
    eepath <- GraspPath(T_O, C_O, f_O, g)       ee_path.grasp_path
    T_R    <- MotionPlanner(C_R, eepath, f_R⁻¹) robot_path.robot_path (approach + IK follower + retiming)

With ``object.approach = "auto"`` EstimateGrasp plans each candidate direction as far as the follow
(:func:`choose_approach`: it is here, where the stages are put together, because it runs stage 2
through the reach of stage 4). Each stage is timed and reported. The result is a :class:`Demo`:
plain data (time stamps, joint positions and velocities, the object path it was planned for, and
the per-stage report, ``planning.demo``), saved as an ``.npz`` of arrays plus a ``.json`` report.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np

from planboot.errors import Diagnosis, PlanningError
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.demo import Demo  # the plain data Algorithm 2 returns
from planboot.planning.diagnosis import none_reaches
from planboot.planning.ee_path import grasp_path, grasp_transforms
from planboot.planning.grasp import Grasp, _vector_label, approach_candidates, around, estimate_grasp, grasp_surface
from planboot.planning.hand_path import hand_path
from planboot.planning.model import URDF, PlannerWorld
from planboot.planning.object_plan import object_plan
from planboot.planning.robot_path import REACH_SLACK, Reach, near_the_furthest, reach_grasp, robot_path, validity_fns
from planboot.tasks.spec import TaskSpec


@dataclass
class ApproachChoice:
    """What :func:`choose_approach` found: the winning grasp, its reach (to be reused by
    ``robot_path``) and one record per candidate."""

    grasp: Grasp
    reach: Reach
    candidates: list[dict]
    seconds: float


# robot.action -> stage 4: an arm's joint path (IK follower), or a hand-commanded robot's hand path
ROBOT_PATHS = {"joint_velocity": robot_path, "hand_velocity": hand_path}

GIVE_UP = (4, 0.02)  # a direction's pre-grasp search stops after 4 starts without a solution, if 2 cm off
# a grasp link's origin (object.grasp_point = "origin", or no geometry): the directions auto tried before
ORIGIN_DIRECTIONS = ("+z", "base", "+x", "-x", "+y", "-y", "-z")
REFINE_BEST = 3  # the best directions refined locally, 15° around each; then the best of all, 7.5° around
REFINE_ANGLES = (15.0, 7.5)  # degrees


def choose_approach(
    scene, task, model: ObjectModel, object_path, eepath_of, *, seed: int, ik_reference=None, surface=None
) -> ApproachChoice:
    """``approach = "auto"``: EstimateGrasp's choice among ``grasp.approach_candidates``, refined.

    Each candidate is planned as far as ``robot_path`` goes before the approach motion (pre-grasp IK,
    the move in, the follow along the grasp path), with the generator a fixed approach would get, so
    the winner's demo is exactly the one its direction written into the task file gives. The winner
    is the candidate with a reachable, collision-free pre-grasp whose follow gets furthest along the
    grasp path; among those within ``REACH_SLACK`` of the furthest, the one whose pre-grasp is
    nearest the start (``ik_reference``, default home) in joint space, and then the earlier
    candidate. Every candidate's record says how far it got, or why it failed, and why it lost.

    With a surface grasp point (``surface``, ``grasp.grasp_surface``) the candidates are all of
    ``grasp.approach_candidates`` (the 26 directions over the sphere and the base's horizontal); a
    direction whose pre-grasp lies beyond the stretched arm is rejected without an IK search
    (:func:`out_of_reach`), one whose pre-grasp search finds no solution in :data:`GIVE_UP` starts
    while still 2 cm off gives up; and unless the winner follows the whole grasp path, the search is
    refined locally
    (:data:`REFINE_ANGLES`): 4 directions 15° around each of the :data:`REFINE_BEST` best candidates
    (the furthest followers first, then the failures that came nearest, ``errors.Diagnosis.near``),
    then 4 directions 7.5° around the best of all; a direction within 3° of one already tried is
    not tried again; the refinement stops where the best stops only because the tool point leaves
    the arm's reach. With the grasp link's origin (``surface`` None) the candidates are today's
    seven (:data:`ORIGIN_DIRECTIONS`), searched as before.

    Raises PlanningError(stage="estimate_grasp") when no candidate reaches its grasp, with the
    reason of each.
    """
    t0 = time.perf_counter()
    fns = validity_fns(scene, task)
    reference = np.asarray(task.robot.home if ik_reference is None else ik_reference, dtype=float)
    records, reached, stops_beyond = [], [], []
    n_poses = len(object_path)

    def attempt(label, direction):
        rec = {"approach": label, "direction": [float(v) for v in direction]}
        records.append(rec)
        try:
            g = estimate_grasp(model, task.planning.approach_distance, approach=direction, label=label, surface=surface)
            if surface is not None:
                out_of_reach(scene, task, model, g)
            reach = reach_grasp(
                scene,
                task,
                model,
                g,
                object_path,
                eepath_of(g),
                rng=np.random.default_rng([seed, 2]),
                ik_reference=ik_reference,
                validity=fns,
                give_up=GIVE_UP if surface is not None else None,
            )
        except PlanningError as e:
            diag = e.diagnosis or Diagnosis(e.reason)
            rec.update(reached_fraction=0.0, error=e.reason, short=diag.short, far=diag.far, near=diag.near)
            return
        rec.update(
            reached_fraction=float(reach.follow.reached_fraction),
            stop_reason=reach.follow.stop_reason,
            reached_waypoints=int(reach.follow.n_reached),
            pregrasp_distance=float(np.linalg.norm(reach.q_pre - reference)),
        )
        reached.append((g, reach, rec))
        if reach.beyond_reach:
            stops_beyond.append(rec)

    def rank(rec):  # best first: furthest follow (then nearest pre-grasp), then the nearest failure
        if "error" in rec:
            return (0, rec["near"], 0.0)
        return (1, rec["reached_waypoints"], -rec["pregrasp_distance"])

    candidates = approach_candidates(model, task.robot.base_position)
    if surface is None:  # the grasp link's origin: today's seven directions, as before
        candidates = [c for c in candidates if c[0] in ORIGIN_DIRECTIONS]
    for label, direction in candidates:
        attempt(label, direction)
    for k, angle in enumerate(REFINE_ANGLES if surface is not None else ()):
        best = sorted(records, key=rank, reverse=True)
        if "error" not in best[0] and (best[0]["reached_waypoints"] >= n_poses or best[0] in stops_beyond):
            break  # the best follows the whole path, or stops where the arm's reach ends: no turn helps
        best = best[: REFINE_BEST if k == 0 else 1]
        for rec in best:
            if rec.get("near") == -np.inf or rec.get("far"):
                continue  # nothing to reach along it, or out of the arm's reach: no turn helps
            for d in around(rec["direction"], np.deg2rad(angle)):
                if all(float(np.dot(d, r["direction"])) < np.cos(np.deg2rad(3.0)) for r in records):
                    attempt(_vector_label(d), d)
    if not reached:
        raise PlanningError("estimate_grasp", none_reaches(task, records, group=surface is not None))
    # Furthest along the grasp path wins. Within REACH_SLACK of the furthest, as among one direction's
    # pre-grasp configurations, the nearer pre-grasp (joint space, from the reference) wins: less
    # motion to get there (e.g. a hook entered from above by an arm that starts pointing down, not
    # from below, when both follow the whole path).
    near = near_the_furthest(
        [rec["reached_waypoints"] for _, _, rec in reached], len(eepath_of(reached[0][0]).positions)
    )
    g, reach, winner = min(
        (c for c, ok in zip(reached, near, strict=True) if ok), key=lambda c: c[2]["pregrasp_distance"]
    )
    behind = [id(rec) for (_, _, rec), ok in zip(reached, near, strict=True) if not ok]
    for r in records:
        r.pop("near", None)
        if r is winner:
            r["chosen"] = True
        elif "error" in r:
            r["lost"] = r["short"]  # unreachable, blocked, the move in ended early: and the main reason
        elif id(r) in behind:
            r["lost"] = (
                f"followed {100 * r['reached_fraction']:.0f}% of the grasp path ({r['stop_reason']}), "
                f"{winner['approach']} {100 * winner['reached_fraction']:.0f}%"
            )
        else:
            r["lost"] = (
                f"followed {100 * r['reached_fraction']:.0f}% of the grasp path, within "
                f"{100 * REACH_SLACK:.0f}% of the furthest, but its pre-grasp is {r['pregrasp_distance']:.2f} "
                f"rad from the start, {winner['approach']}'s {winner['pregrasp_distance']:.2f}"
            )
    return ApproachChoice(g, reach, records, time.perf_counter() - t0)


def out_of_reach(scene, task, model: ObjectModel, g: Grasp) -> None:
    """Raise the robot_path stage's "unreachable" when the pre-grasp's tool point lies beyond the
    arm's stretched reach (no IK can find it: ``approach = "auto"`` need not try)."""
    T = grasp_transforms(np.array([model.start]), model, g)[0]
    point = T[:3, 3] - g.approach_distance * T[:3, 2]  # the tool point at the pre-grasp
    r = scene.arm_reach()
    dist = float(np.linalg.norm(point - r.shoulder))
    if dist > r.reach:
        short = "unreachable (its pre-grasp is beyond the stretched arm's reach)"
        raise PlanningError(
            "robot_path",
            f"{short}: the pre-grasp's tool point is {dist:.2f} m from the shoulder {r.joint!r}, which reaches "
            f"{r.reach:.2f} m at most",
            Diagnosis(short, far=True, near=-(dist - r.reach) / 0.01),
        )


def initial_mp_demo(
    task: TaskSpec,
    seed: int | None = None,
    model: ObjectModel | None = None,
    ik_reference: np.ndarray | None = None,
    approach=None,
    *,
    world: PlannerWorld = URDF,
) -> Demo:
    """Algorithm 2 for ``task`` with the planner's object ``model`` (default: ``world``'s estimate).

    ``world`` builds the planner's model and knows the object's kinematics (``planning.model.
    PlannerWorld``): planboot's own, from the task's URDFs, by default; a suite's task is planned in
    its suite's (``world=planboot.suites.of(task)``).

    ``seed`` (default ``task.planning.seed``) drives OMPL and the IK restarts. ``ik_reference``
    (default: home) seeds the pre-grasp IK (see ``robot_path.robot_path``). ``approach`` (default:
    the task's ``object.approach``) overrides it with a ``(label, direction)`` another demo chose, or
    ``"auto"``.

    With ``approach = "auto"`` the estimate_grasp stage plans each candidate direction up to the
    follow (:func:`choose_approach`) and its report lists them (``candidates``: how far each got,
    or why it failed, and why it lost).

    Raises
    ------
    PlanningError
        with the failing stage, when a stage cannot produce anything usable.
    """
    seed = task.planning.seed if seed is None else int(seed)
    rng = np.random.default_rng([seed, 2])
    model = ObjectModel.estimated(task, world.object_model(task)) if model is None else model
    report: dict = {"seed": seed, "stages": {}}
    stages = report["stages"]
    approach = task.object.approach if approach is None else approach

    t0 = time.perf_counter()
    T_O = object_plan(model, resolution=task.planning.object_resolution, seed=seed, time_limit=task.planning.time_limit)
    stages["object_plan"] = {
        "seconds": time.perf_counter() - t0,
        "waypoints": len(T_O),
        "start": float(T_O[0]),
        "end": float(T_O[-1]),
    }

    scene = world.planner_model(task, model)
    try:
        t0 = time.perf_counter()
        reach, choice = None, None
        surface = grasp_surface(scene, task, model)
        if approach == "auto":
            choice = choose_approach(
                scene,
                task,
                model,
                T_O,
                lambda g: grasp_path(T_O, model, g, task.robot.tool_offset),
                seed=seed,
                ik_reference=ik_reference,
                surface=surface,
            )
            g, reach = choice.grasp, choice.reach
        elif isinstance(approach, tuple) and len(approach) == 2 and isinstance(approach[0], str):
            g = estimate_grasp(
                model, task.planning.approach_distance, approach=approach[1], label=approach[0], surface=surface
            )
        else:
            g = estimate_grasp(model, task.planning.approach_distance, approach=approach or None, surface=surface)
        stages["estimate_grasp"] = {
            "seconds": time.perf_counter() - t0,
            "grasp_in_link": g.T_local[:3, 3].tolist(),
            "approach": g.approach.tolist(),
            "approach_label": g.label,
        }
        if surface is not None:
            stages["estimate_grasp"]["grasp_point"] = surface_words(surface, g)
        if choice is not None:
            stages["estimate_grasp"]["candidates"] = choice.candidates

        t0 = time.perf_counter()
        eepath = grasp_path(T_O, model, g, task.robot.tool_offset)
        stages["grasp_path"] = {
            "seconds": time.perf_counter() - t0,
            "poses": len(eepath),
            "start_position": eepath.positions[0].tolist(),
            "end_position": eepath.positions[-1].tolist(),
        }

        t0 = time.perf_counter()
        rp = ROBOT_PATHS[task.robot.action](
            scene, task, model, g, T_O, eepath, rng=rng, seed=seed, ik_reference=ik_reference, reach=reach
        )
        stages["robot_path"] = {"seconds": time.perf_counter() - t0, **rp.report}
    finally:
        scene.close()
    report["seconds"] = sum(s["seconds"] for s in stages.values())
    report["reached_fraction"] = rp.report["reached_fraction"]
    report["stop_reason"] = rp.report["stop_reason"]
    if "diagnosis" in rp.report:
        report["diagnosis"] = rp.report["diagnosis"]
    report["object_reached"] = float(rp.object_q[-1])
    return Demo(rp.t, rp.q, rp.qd, rp.object_q, T_O, report)


def surface_words(surface, g: Grasp) -> dict:
    """The report of a surface grasp point: how it was found and where (the grasp link's frame)."""
    if surface.face is None:
        return {
            "rule": "straddle",
            "opening": float(surface.tool.opening),
            "fingers_across": (g.T_local[:3, :3] @ surface.tool.finger_axis).tolist(),
        }
    return {
        "rule": "pushed face",
        "motion": surface.motion.tolist(),
        "face_point": surface.face[0].tolist(),
        "face_normal": surface.face[1].tolist(),
        "tool_half_widths": surface.tool.half_widths.tolist(),
    }


def chosen_approach(demo: Demo) -> tuple[str, list[float]]:
    """The approach a demo was planned with, as ``initial_mp_demo``'s ``approach`` takes it."""
    st = demo.report["stages"]["estimate_grasp"]
    return st["approach_label"], st["approach"]


def initial_mp_demos(
    task: TaskSpec, log=None, *, world: PlannerWorld = URDF, reference_demo: Demo | None = None
) -> tuple[list[Demo], list[dict]]:
    """Algorithm 1, lines 2-4: D <- InitialMPDemos(...) ∪ D, ``task.demos.n`` times, each planned in
    ``world`` (see :func:`initial_mp_demo`).

    Demo 0 is the noise-free plan. Demo k > 0 perturbs the start state (robot home + N(0,
    start_std²) per joint, clipped to the joint limits) and the kinematic plan (the grasp point in
    the moving link's frame + N(0, grasp_std²) per axis; planning seed + k). The noise is drawn from
    a generator keyed by (planning seed, k), so the set of demos is a function of the task alone.
    Later demos seed their pre-grasp IK with the first planned demo's pre-grasp configuration (demo
    0's unless it failed), so that all demos use the same arm configuration (elbow, wrist) and
    behaviour cloning gets consistent labels; with ``approach = "auto"`` they also reuse its
    approach direction instead of choosing again. ``reference_demo``: a demo planned before (another
    scene's, for a varied task) that every demo, the first too, takes its pre-grasp configuration
    and approach from instead.

    Returns the demos that could be planned and a report for each one that could not (a planning
    failure of a perturbed problem is reported and dropped, not fatal, unless no demo is left).
    """
    spec = task.demos
    base_model = ObjectModel.estimated(task, world.object_model(task))
    demos, failures = [], []
    first_error: PlanningError | None = None
    home = np.asarray(task.robot.home, dtype=float)
    if spec.n > 1:
        _, lo, hi = world.arm_joints(task)
    reference, approach = None, None
    if reference_demo is not None:
        reference = np.asarray(reference_demo.report["stages"]["robot_path"]["pregrasp_q"])
        approach = chosen_approach(reference_demo) if task.object.approach == "auto" else None
    for k in range(spec.n):
        rng = np.random.default_rng([task.planning.seed, 3, k])
        t_k, model = task, base_model
        noise = {"start": [0.0] * len(home), "grasp": [0.0, 0.0, 0.0]}
        if k > 0:
            d_start = rng.normal(0.0, spec.start_std, len(home))
            d_grasp = rng.normal(0.0, spec.grasp_std, 3)
            start = np.clip(home + d_start, lo, hi)
            t_k = dataclasses.replace(task, robot=dataclasses.replace(task.robot, home=tuple(start.tolist())))
            T = base_model.T_joint_grasp.copy()
            T[:3, 3] += d_grasp
            model = base_model.with_(T_joint_grasp=T)
            noise = {"start": (start - home).tolist(), "grasp": d_grasp.tolist()}
        try:
            demo = initial_mp_demo(
                t_k, seed=task.planning.seed + k, model=model, ik_reference=reference, approach=approach, world=world
            )
        except PlanningError as e:
            first_error = first_error or e
            failures.append({"demo": k, "stage": e.stage, "error": str(e), "noise": noise})
            if log is not None:
                log(f"  demo {k}: dropped ({e})")
            continue
        demo.report["index"] = k
        demo.report["noise"] = noise
        if reference is None:
            reference = np.asarray(demo.report["stages"]["robot_path"]["pregrasp_q"])
            if task.object.approach == "auto":
                approach = chosen_approach(demo)
        demos.append(demo)
    if not demos:
        n = len(failures)
        raise PlanningError(
            first_error.stage,
            first_error.reason if n == 1 else f"{first_error.reason} (the other {n - 1} demonstrations failed too)",
        )
    return demos, failures

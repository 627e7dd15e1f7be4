"""MuJoCo engine against PyBullet's, measured side by side in one process (issue 15).

    python bench/mujoco_vs_bullet.py [--quick] [--json out.json]

Both engines run the same work through the engine protocol, interleaved (bullet, mujoco, bullet,
...) and the median of the repeats is kept, so a ratio is two things measured one right after the
other on the same loaded machine. The work is the DMP policy search's: the task's planner demo
fitted by a DMP (dmp.fit), and K rollouts sampled around it by PI²-CMA's first update, tracked at
control_hz with physics_hz physics steps (a = clip(ẏ + k (y − q))), as ``experiments.learners``
executes them.

``mujoco_vs_bullet_engine[collision]``
    Bare stepping: the time inside ``step()`` alone during those drawer rollouts (the arm moving,
    the hook pulling the drawer), PyBullet's over MuJoCo's, for ``collision = "mesh"`` and
    ``"primitive"``; and the idle scene (zero command) for context.
``mujoco_vs_bullet_env[task, collision]``
    The env's whole step (command, physics, observation, fault check, reward) in those rollouts,
    on the drawer and the t-ball. Target >= 2.5.
``mujoco_breakdown[task]``
    Where MuJoCo's time goes in those rollouts: its stage timers, the solver's iterations and
    constraint rows, and the steps/s with contact detection off.
``demo_execution``
    Per built-in task, its noise-free planner demo executed on each engine: q_O at the end.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import time
from pathlib import Path

import numpy as np

import planboot.sim.mujoco  # noqa: F401  (headless GL before mujoco is imported)
from planboot.benchmarks import StepTimer
from planboot.sim.env import JOINT_MARGIN, task_reward
from planboot.tasks.spec import load_task

TASKS = ("drawer", "microwave", "tball")


def with_collision(task, collision: str):
    return dataclasses.replace(task, sim=dataclasses.replace(
        task.sim, mujoco=dataclasses.replace(task.sim.mujoco, collision=collision)))


def make(engine: str, task):
    """The task's engine of that name, through the seam (``sim.engine.make_engine``)."""
    from planboot.sim.engine import make_engine

    return make_engine(dataclasses.replace(task, sim=dataclasses.replace(task.sim, engine=engine)))


def planner_demo(task):
    from planboot.planning.demos import initial_mp_demos

    one = dataclasses.replace(task, demos=dataclasses.replace(task.demos, n=1))
    demos, failures = initial_mp_demos(one, log=None)
    if not demos:
        raise RuntimeError(f"{task.name}: no demo ({failures})")
    return demos[0]


def dmp_rollouts(task, demo, k: int):
    """(y, yd) of shape (k, N, d): PI²-CMA's first K samples around the DMP fitted to ``demo``."""
    from types import SimpleNamespace

    from planboot.experiments.learners import DMPLearner
    from planboot.experiments.rollouts import EXPLORATION, generator

    learner = DMPLearner(task, env=None)
    learner.dmp = learner.fit_policy(SimpleNamespace(demos=[demo]))
    learner.search = learner.make_search(learner.dmp, task.search.weight_std)
    thetas = learner.search.ask(generator(0, "planner", EXPLORATION, 0))[:k]
    y, yd, _ = learner.dmp.rollout_params(thetas, task.control_dt, task.n_steps)
    return y, yd


def env_rollouts(engine, task, y, yd) -> tuple[float, float, float]:
    """The env's loop over every rollout, on the engine protocol alone: command, ``substeps``
    physics steps, observation, the fault check and the reward, as ``PlanbootEnv.step`` does them.
    Returns (total seconds, seconds inside step, mean final q_O)."""
    timer = StepTimer(engine)
    lim = np.asarray(task.robot.velocity_limits, dtype=float)
    neg = -lim
    d = engine.n_joints
    lower, upper = engine.joint_limits()
    sane = [(lo - JOINT_MARGIN, hi + JOINT_MARGIN) for lo, hi in zip(lower.tolist(), upper.tolist())]
    sane.append(engine.object_sane_range())
    goal, c, w = float(task.object.goal), float(task.reward.c), float(task.reward.action_weight)
    gain, substeps = task.sim.tracking_gain, task.substeps
    obs = np.zeros(d + 1)
    finals = []
    t0 = time.perf_counter()
    for yi, ydi in zip(y, yd):
        engine.reset()
        obs[:d] = engine.robot_q()
        obs[d] = engine.object_q()
        for i in range(len(yi)):
            a = np.minimum(np.maximum(ydi[i] + gain * (yi[i] - obs[:d]), neg), lim)
            engine.command_velocity(a)
            engine.step(substeps)
            obs[:d] = engine.robot_q()
            obs[d] = engine.object_q()
            for v, (lo, hi) in zip(obs.tolist(), sane):
                if not lo <= v <= hi:
                    break
            else:
                engine.object_escaped()
            task_reward(obs[d], a, goal, c, w)
        finals.append(obs[d])
    total = time.perf_counter() - t0
    engine.step = timer._step
    return total, timer.seconds, float(np.mean(finals))


def side_by_side(task_name: str, collision: str, k: int, repeats: int, y=None, yd=None) -> dict:
    task = load_task(task_name)
    if y is None:
        y, yd = dmp_rollouts(task, planner_demo(task), k)
    engines = {"bullet": make("bullet", task), "mujoco": make("mujoco", with_collision(task, collision))}
    n_phys = len(y) * task.n_steps * task.substeps
    out = {name: {"total": [], "step": []} for name in engines}
    finals = {}
    try:
        for name, e in engines.items():  # warm-up
            env_rollouts(e, task, y[:1], yd[:1])
        for _ in range(repeats):
            for name, e in engines.items():
                total, inside, final = env_rollouts(e, task, y, yd)
                out[name]["total"].append(total)
                out[name]["step"].append(inside)
                finals[name] = final
        idle = {}
        for name, e in engines.items():
            e.reset()
            t = time.perf_counter()
            e.step(n_phys // 4)
            idle[name] = (n_phys // 4) / (time.perf_counter() - t)
    finally:
        for e in engines.values():
            e.close()
    med = {name: {key: statistics.median(v) for key, v in d.items()} for name, d in out.items()}
    return {
        "engine_ratio": med["bullet"]["step"] / med["mujoco"]["step"],
        "env_ratio": med["bullet"]["total"] / med["mujoco"]["total"],
        "idle_ratio": idle["mujoco"] / idle["bullet"],
        "steps_per_s": {name: n_phys / m["step"] for name, m in med.items()},
        "env_physics_steps_per_s": {name: n_phys / m["total"] for name, m in med.items()},
        "idle_steps_per_s": idle,
        "final_q_object": finals,
    }


def breakdown(task_name: str, y, yd) -> dict:
    """Where MuJoCo's time goes in these rollouts: its own stage timers (fractions of ``mj_step``;
    the Python timer callback adds a little to every stage) and, for context, the steps/s with
    contact detection off (the arm then moves through everything)."""
    import mujoco

    from planboot.sim.mujoco import MujocoEngine

    task = load_task(task_name)
    n_phys = len(y) * task.n_steps * task.substeps
    e = MujocoEngine(task)
    stats = {"iterations": 0, "nefc": 0, "ncon": 0, "steps": 0}
    step = e.step

    def counted(n: int = 1) -> None:
        for _ in range(n):
            step(1)
            stats["iterations"] += int(e.data.solver_niter[0])
            stats["nefc"] += int(e.data.nefc)
            stats["ncon"] += int(e.data.ncon)
            stats["steps"] += 1

    e.step = counted
    env_rollouts(e, task, y[:1], yd[:1])
    e.step = step
    mujoco.set_mjcb_time(time.perf_counter)
    try:
        e.reset()
        env_rollouts(e, task, y[-1:], yd[-1:])  # the timers count from the last reset: one rollout
        t = e.data.timer
        total = t[mujoco.mjtTimer.mjTIMER_STEP].duration
        stages = {"collision: broadphase": mujoco.mjtTimer.mjTIMER_COL_BROAD,
                  "collision: narrowphase": mujoco.mjtTimer.mjTIMER_COL_NARROW,
                  "constraint solver": mujoco.mjtTimer.mjTIMER_CONSTRAINT,
                  "kinematics": mujoco.mjtTimer.mjTIMER_POS_KINEMATICS,
                  "inertia": mujoco.mjtTimer.mjTIMER_POS_INERTIA,
                  "making constraints": mujoco.mjtTimer.mjTIMER_POS_MAKE,
                  "velocity": mujoco.mjtTimer.mjTIMER_VELOCITY,
                  "integration": mujoco.mjtTimer.mjTIMER_ADVANCE}
        fractions = {name: t[timer].duration / total for name, timer in stages.items()}
    finally:
        mujoco.set_mjcb_time(None)
    e.close()
    e = MujocoEngine(task)
    e.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    _, inside_off, _ = env_rollouts(e, task, y, yd)
    e.close()
    e = MujocoEngine(task)
    _, inside, _ = env_rollouts(e, task, y, yd)
    m = e.model
    e.close()
    n = max(stats["steps"], 1)
    return {"fractions_of_mj_step": fractions, "steps_per_s": n_phys / inside,
            "steps_per_s_contact_off": n_phys / inside_off,
            "mean_solver_iterations": stats["iterations"] / n, "mean_constraint_rows": stats["nefc"] / n,
            "mean_contacts": stats["ncon"] / n,
            "model": {"nv": int(m.nv), "nbody": int(m.nbody), "ngeom": int(m.ngeom), "explicit_pairs": int(m.npair)}}


def demo_execution() -> dict:
    """Each task's noise-free planner demo tracked on both engines: q_O at the end."""
    out = {}
    for name in TASKS:
        task = load_task(name)
        demo = planner_demo(task)
        times = np.arange(task.n_steps) * task.control_dt
        y, yd = demo.sample(times)
        row = {"planned": float(demo.report["object_reached"])}
        for label, t, engine in (("bullet", task, "bullet"), ("mujoco mesh", task, "mujoco"),
                                 ("mujoco primitive", with_collision(task, "primitive"), "mujoco")):
            e = make(engine, t)
            lim = np.asarray(task.robot.velocity_limits)
            e.reset(q_robot=demo.q[0])
            for i in range(len(y)):
                e.command_velocity(np.clip(yd[i] + task.sim.tracking_gain * (y[i] - e.robot_q()), -lim, lim))
                e.step(task.substeps)
            row[label] = float(e.object_q())
            if task.object.free:
                row[label + " left_rest"] = e.object_left_rest()
            e.close()
        out[name] = row
    return out


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 rollouts, 2 repeats")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    k, repeats = (3, 2) if args.quick else (10, 3)
    from planboot.planning.robot_path import quiet_ompl

    quiet_ompl()
    r: dict = {"rollouts": k, "repeats": repeats}
    drawer = load_task("drawer")
    y, yd = dmp_rollouts(drawer, planner_demo(drawer), k)
    for collision in ("mesh", "primitive"):
        s = side_by_side("drawer", collision, k, repeats, y, yd)
        r[f"mujoco_vs_bullet_engine[{collision}]"] = s["engine_ratio"]
        r[f"mujoco_vs_bullet_engine_idle[{collision}]"] = s["idle_ratio"]
        r[f"mujoco_vs_bullet_env[drawer, {collision}]"] = s["env_ratio"]
        r[f"detail[drawer, {collision}]"] = s
        print(f"drawer {collision:9s}: engine {s['engine_ratio']:.2f}x (idle {s['idle_ratio']:.2f}x), "
              f"env {s['env_ratio']:.2f}x; steps/s {_fmt(s['steps_per_s'])}; env physics steps/s "
              f"{_fmt(s['env_physics_steps_per_s'])}; final q_O {_fmt(s['final_q_object'], '.3f')}", flush=True)
    tball = load_task("tball")
    ty, tyd = dmp_rollouts(tball, planner_demo(tball), k)
    for collision in ("mesh", "primitive"):
        s = side_by_side("tball", collision, k, repeats, ty, tyd)
        r[f"mujoco_vs_bullet_env[tball, {collision}]"] = s["env_ratio"]
        r[f"detail[tball, {collision}]"] = s
        print(f"tball  {collision:9s}: engine {s['engine_ratio']:.2f}x, env {s['env_ratio']:.2f}x; steps/s "
              f"{_fmt(s['steps_per_s'])}; env physics steps/s {_fmt(s['env_physics_steps_per_s'])}; "
              f"final q_O {_fmt(s['final_q_object'], '.3f')}", flush=True)
    for name, (by, byd) in (("drawer", (y, yd)), ("tball", (ty, tyd))):
        b = r[f"mujoco_breakdown[{name}]"] = breakdown(name, by, byd)
        print(f"breakdown {name}: " + ", ".join(f"{k} {100 * v:.0f}%" for k, v in b["fractions_of_mj_step"].items())
              + f"; {b['steps_per_s']:.0f} steps/s, contact off {b['steps_per_s_contact_off']:.0f}; solver "
              f"iterations {b['mean_solver_iterations']:.1f}, rows {b['mean_constraint_rows']:.1f}, contacts "
              f"{b['mean_contacts']:.2f}; {b['model']}", flush=True)
    r["demo_execution"] = demo_execution()
    for name, row in r["demo_execution"].items():
        print(f"demo {name}: " + ", ".join(f"{key} {_val(v)}" for key, v in row.items()), flush=True)
    if args.json:
        args.json.write_text(json.dumps(r, indent=1, default=str))
    return r


def _fmt(d: dict, spec: str = ".0f") -> str:
    return ", ".join(f"{k} {format(v, spec)}" for k, v in d.items())


def _val(v) -> str:
    return f"{v:+.4f}" if isinstance(v, float) else str(v)


if __name__ == "__main__":
    main()

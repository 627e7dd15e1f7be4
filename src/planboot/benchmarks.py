"""``planboot bench``: where the time goes, measured side by side in one process.

Absolute times are noise on a shared machine; each figure below is a ratio of two things measured
one right after the other in this process, or a median of repeats.

Every figure is of one engine (``--engine``, default each task's ``[sim] engine``: PyBullet), named
in the output's ``engine``.

``engine_steps_per_s``
    The drawer scene advanced by the engine's ``step`` alone: the time inside those calls during the
    env's DMP rollouts below, so the engine steps exactly the states the env steps (the arm moving,
    the hook in contact). The idle scene's rate (``engine_idle_scene_steps_per_s``) is given for
    context; stepping an idle scene is cheaper.
``env_physics_steps_per_s``, ``env_ratio``
    Physics steps per second inside the drawer env during DMP rollouts (control, observation and
    reward included), and its ratio to the engine's.
``rollout_speedup_2_workers``
    One PI²-CMA update's K rollouts on 2 persistent worker processes against 1 process.
``plan_seconds``
    Per task, the median wall time of Algorithm 2 for one demo.
``learning_overhead_fraction``
    Per task, the fraction of an update's wall time spent outside the engine's ``step`` (policy
    integration, the search's update, observation and reward, bookkeeping).
``dmp_vs_movement_primitives``
    Rolling out 20 samples of a 7-joint, 32-basis DMP (each with its own weights, goal and τ): a
    loop over ``movement_primitives`` DMPs over planboot's batched DMP, wall-time ratio (needs the
    ``bench`` extra).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import platform
import statistics
import time
from pathlib import Path

import numpy as np

TASKS = ("drawer", "microwave", "tball")


def _timed(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls."""
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


class StepTimer:
    """Wraps an engine's ``step`` so that the seconds spent inside it add up in ``self.seconds``."""

    def __init__(self, engine):
        self.seconds = 0.0
        self._step = engine.step
        engine.step = self

    def __call__(self, n: int = 1) -> None:
        t = time.perf_counter()
        self._step(n)
        self.seconds += time.perf_counter() - t


def _task(name: str, engine: str | None):
    from planboot.tasks.spec import load_task, with_engine

    return with_engine(load_task(name), engine)


def engine_and_env(quick: bool, engine: str | None = None) -> dict:
    """DMP rollouts in the drawer env, with the time inside the engine's ``step`` measured in the same
    rollouts: the engine's limit for exactly these states (the arm moving, the hook in contact)."""
    from planboot.experiments.learners import DMPLearner
    from planboot.experiments.ppb import collect_demos
    from planboot.experiments.rollouts import EXPLORATION, generator
    from planboot.sim.env import PlanbootEnv

    task = _task("drawer", engine)
    demos = collect_demos(task, log=lambda *a: None)
    env = PlanbootEnv(task)
    learner = DMPLearner(task, env)
    learner.init_policy("planner", demos, 0)
    thetas = learner.search.ask(generator(0, "planner", EXPLORATION, 0))[: 3 if quick else 10]
    n_phys = len(thetas) * task.n_steps * task.substeps
    timer = StepTimer(env.engine)
    learner.rollout(thetas[:1])  # warm-up
    totals, insides = [], []
    for _ in range(3 if quick else 5):
        timer.seconds = 0.0
        t = time.perf_counter()
        learner.rollout(thetas)
        totals.append(time.perf_counter() - t)
        insides.append(timer.seconds)
    # context: the same scene idle (no motion, no contact) is cheaper to step
    env.engine.reset()
    t = time.perf_counter()
    timer._step(n_phys)  # the engine's own step, unwrapped
    idle = n_phys / (time.perf_counter() - t)
    env.close()
    total, engine = statistics.median(totals), statistics.median(insides)
    return {"engine_steps_per_s": n_phys / engine, "env_physics_steps_per_s": n_phys / total,
            "env_ratio": engine / total, "engine_idle_scene_steps_per_s": idle}


_WORKER = {}


def _init_worker(task_name: str, engine: str | None = None) -> None:
    from planboot.experiments.learners import DMPLearner
    from planboot.experiments.ppb import collect_demos
    from planboot.planning.robot_path import quiet_ompl
    from planboot.sim.env import PlanbootEnv

    quiet_ompl()  # a spawned worker starts with OMPL's chatty default, as the CLI does
    task = _task(task_name, engine)
    env = PlanbootEnv(task)
    learner = DMPLearner(task, env)
    learner.init_policy("planner", collect_demos(task, log=lambda *a: None), 0)
    _WORKER["learner"] = learner


def _rollout_costs(thetas):
    return _WORKER["learner"].rollout(thetas).costs


def rollout_speedup(quick: bool, engine: str | None = None) -> dict:
    from planboot.experiments.rollouts import EXPLORATION, generator

    _init_worker("drawer", engine)
    learner = _WORKER["learner"]
    thetas = learner.search.ask(generator(0, "planner", EXPLORATION, 0))
    reps = 2 if quick else 5
    serial = _timed(lambda: _rollout_costs(thetas), reps)
    ctx = mp.get_context("spawn")
    with ctx.Pool(2, initializer=_init_worker, initargs=("drawer", engine)) as pool:
        half = len(thetas) // 2
        pool.map(_rollout_costs, [thetas[:1], thetas[1:2]])  # warm both workers
        parallel = _timed(lambda: pool.map(_rollout_costs, [thetas[:half], thetas[half:]]), reps)
    return {"rollout_speedup_2_workers": serial / parallel, "rollout_serial_s": serial, "rollout_2_workers_s": parallel}


def plan_seconds(quick: bool, engine: str | None = None) -> dict:
    """(The planner's model does not depend on the engine.)"""
    from planboot.planning.demos import initial_mp_demo
    from planboot.tasks.spec import load_task

    out = {}
    for name in TASKS:
        task = load_task(name)
        out[name] = _timed(lambda: initial_mp_demo(task), 1 if quick else 3)
    return {"plan_seconds": out}


def learning_overhead(quick: bool, engine: str | None = None) -> dict:
    """Fraction of one update's wall time spent outside the engine's step, per task."""
    import dataclasses

    from planboot.experiments.learners import make_learner
    from planboot.experiments.ppb import collect_demos
    from planboot.sim.env import PlanbootEnv

    out = {}
    for name in TASKS:
        task = _task(name, engine)
        if quick:
            task = dataclasses.replace(task, search=dataclasses.replace(task.search, rollouts=4))
        demos = collect_demos(task, log=lambda *a: None)
        env = PlanbootEnv(task)
        learner = make_learner(task, env)
        learner.init_policy("planner", demos, 0)
        timer = StepTimer(env.engine)
        learner.update(0, "planner", 0)  # warm-up (first-call costs)
        timer.seconds = 0.0
        t = time.perf_counter()
        learner.update(0, "planner", 1)
        total = time.perf_counter() - t
        out[name] = 1.0 - timer.seconds / total
        env.close()
    return {"learning_overhead_fraction": out}


def dmp_vs_movement_primitives(quick: bool) -> dict:
    try:
        from movement_primitives.dmp import DMP as MPDMP
    except ImportError:
        return {"dmp_vs_movement_primitives": None,
                "dmp_vs_movement_primitives_note": "movement_primitives not installed (pip install 'planboot[bench]')"}
    from planboot.policies.dmp import DMP, DMPConfig

    rng = np.random.default_rng(0)
    d, k, dt, n = 7, 20, 1.0 / 60.0, 300
    t = np.arange(n) * dt
    y = np.stack([np.sin(0.5 * t + j) for j in range(d)], axis=1)
    ours = DMP.fit(t, y, DMPConfig(n_basis=32))
    base = ours.get_params()
    thetas = base + rng.normal(0.0, 1.0, (k, base.size)) * np.r_[np.full(base.size - d - 1, 5.0), np.full(d, 0.05), 0.1]
    blocks = ours.param_blocks()

    def planboot_batched():
        ours.rollout_params(thetas, dt, n)

    def loop_mp():
        for th in thetas:
            # their explicit Euler at the control period: one step per sample where planboot takes
            # four RK4 steps (max_step 1/240 s), so this favours them
            m = MPDMP(n_dims=d, execution_time=float(th[blocks["tau"]][0]), dt=dt, n_weights_per_dim=32, int_dt=dt)
            m.configure(start_y=y[0], goal_y=th[blocks["goal"]])
            m.set_weights(th[: d * 32])
            m.open_loop(run_t=n * dt, step_function="euler")

    reps = 3 if quick else 7
    a, b = [], []
    for _ in range(reps):
        a.append(_timed(planboot_batched, 1))
        b.append(_timed(loop_mp, 1))
    return {"dmp_vs_movement_primitives": statistics.median(b) / statistics.median(a),
            "dmp_planboot_s": statistics.median(a), "dmp_movement_primitives_s": statistics.median(b)}


TARGETS = {"env_ratio": 0.7, "rollout_speedup_2_workers": 1.7, "plan_seconds": 1.0,
           "learning_overhead_fraction": 0.10, "dmp_vs_movement_primitives": 5.0}


def run(quick: bool = False, log=print, engine: str | None = None) -> dict:
    """Every figure; ``engine`` overrides each task's ``[sim] engine``."""
    import os

    out = {"machine": {"python": platform.python_version(), "platform": platform.platform(),
                       "cpus": os.cpu_count(), "processor": platform.processor()}, "quick": quick,
           "engine": engine or _task("drawer", None).sim.engine}
    for fn in (engine_and_env, rollout_speedup, plan_seconds, learning_overhead):
        log(f"bench: {fn.__name__} ...")
        out.update(fn(quick, engine))
    log("bench: dmp_vs_movement_primitives ...")
    out.update(dmp_vs_movement_primitives(quick))
    return out


def format_table(r: dict) -> str:
    def ok(v, target, smaller=False):
        if v is None:
            return "n/a"
        return "meets" if (v <= target if smaller else v >= target) else "misses"

    rows = [
        ("engine_steps_per_s", f"{r['engine_steps_per_s']:.0f}", "", ""),
        ("env_physics_steps_per_s", f"{r['env_physics_steps_per_s']:.0f}", "", ""),
        ("env_ratio", f"{r['env_ratio']:.2f}", ">= 0.7", ok(r["env_ratio"], 0.7)),
        ("rollout_speedup_2_workers", f"{r['rollout_speedup_2_workers']:.2f}", ">= 1.7",
         ok(r["rollout_speedup_2_workers"], 1.7)),
    ]
    for name, v in r["plan_seconds"].items():
        rows.append((f"plan_seconds[{name}]", f"{v:.2f}", "<= 1.0", ok(v, 1.0, smaller=True)))
    for name, v in r["learning_overhead_fraction"].items():
        tgt = "<= 0.10" if name != "microwave" else "(MLP)"
        rows.append((f"learning_overhead_fraction[{name}]", f"{v:.3f}", tgt,
                     ok(v, 0.10, smaller=True) if name != "microwave" else ""))
    v = r["dmp_vs_movement_primitives"]
    rows.append(("dmp_vs_movement_primitives", "n/a" if v is None else f"{v:.1f}", ">= 5", ok(v, 5.0)))
    w = max(len(a) for a, *_ in rows)
    return "\n".join(f"{a:<{w}}  {b:>10}  {c:>8}  {d}" for a, b, c, d in rows)


def write_json(r: dict, path: str | Path) -> None:
    from planboot.io import atomic_write_json

    atomic_write_json(Path(path), r)
    json.loads(Path(path).read_text())

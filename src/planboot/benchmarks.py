"""``planboot bench``: where the time goes, measured side by side in one process.

Absolute times are noise on a shared machine; each figure below is a ratio of two things measured
one right after the other in this process, or a median of repeats.

Every figure but the MuJoCo ones (below) is of one engine (``--engine``, default each task's
``[sim] engine``: PyBullet), named in the output's ``engine``.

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

**MuJoCo against PyBullet** (whatever ``--engine`` says; ``None`` with ``mujoco_note`` when the
``mujoco`` extra is not installed), per ``[sim.mujoco] collision`` (``"mesh"``, ``"primitive"``):
the same DMP rollouts (the planner demo, planned and executed on PyBullet, fitted by the DMP, and
PI²-CMA's first samples around it, run by ``DMPLearner.rollout``) in one env per engine, run
interleaved rollout by rollout (the order rotating), timed in this thread's CPU time (``CLOCK``),
medians of the repeats; a ratio is the median of the repeats' ratios (:func:`side_by_side`).

``mujoco_engine_steps_per_s``, ``mujoco_vs_bullet_engine``
    Bare stepping: physics steps per second inside MuJoCo's ``step()`` alone during the drawer's
    rollouts (the arm moving, the hook pulling the drawer), and MuJoCo's rate over PyBullet's.
``mujoco_vs_bullet_env``
    Per task (drawer, t-ball): physics steps per second of the env (the time inside its ``step()``
    and ``reset()``: command, physics, observation, fault check, reward) during the rollouts,
    MuJoCo's over PyBullet's. Target >= 2.5.
``mujoco_env_ratio``
    Per task: MuJoCo's time inside its engine's ``step()`` over the time inside the env. Target
    >= 0.7. (``mujoco_side_by_side`` also has both over the whole rollout, DMP integration and
    tracking controller included, as ``env_ratio`` counts it: ``rollout_ratio``, ``vs_bullet_rollout``.)
``kitchen_env_ratio``
    The FrankaKitchen wrapper (``suites.kitchen``: planboot's env over the suite's own env,
    ``kitchen-microwave``) against the suite's env stepped bare with a zero action, env steps per
    second, interleaved, CPU time; and both rates (``kitchen_env_steps_per_s``,
    ``kitchen_suite_steps_per_s``). ``None`` with a note without gymnasium-robotics.
``metaworld_env_ratio``
    The Meta-World wrapper (``suites.metaworld``: planboot's env over the suite's own env,
    ``metaworld-drawer-open``, a hand-commanded robot) against the suite's env stepped bare with a
    zero action, env steps per second, interleaved, CPU time; and both rates
    (``metaworld_env_steps_per_s``, ``metaworld_suite_steps_per_s``). ``None`` with a note without
    metaworld.
``robot_local_vs_direct``, ``robot_tcp_vs_local``
    The robot interface (``planboot.robot``): the drawer's planner demo tracked through ``RobotEnv``
    over an in-process ``SimRobot`` against tracking it in the env directly, and through ``RobotEnv``
    over ZeroMQ to a ``planboot robot-server`` in another process on localhost against in-process;
    wall time, episode by episode in turn. ``None`` with ``robot_note`` without pyzmq.
``mujoco_breakdown`` (JSON only)
    Per task, where MuJoCo's time goes in one of those rollouts (:func:`mujoco_breakdown`): the
    cost of each stage of ``mj_step``, the solver's iterations and line-search evaluations,
    constraint rows, islands and contacts per physics step.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import multiprocessing as mp
import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from planboot import suites
from planboot.errors import TaskError
from planboot.experiments.learners import DMPLearner, make_learner
from planboot.experiments.ppb import collect_demos
from planboot.experiments.rollouts import EXPLORATION, generator, track
from planboot.io import atomic_write_json
from planboot.planning.demos import initial_mp_demo, initial_mp_demos
from planboot.planning.ompl_planner import quiet_ompl
from planboot.policies.dmp import DMP, DMPConfig
from planboot.robot.interface import RobotEnv, SimRobot
from planboot.robot.network import RemoteRobot
from planboot.sim.engine import engine_class, make_engine
from planboot.sim.env import PlanbootEnv
from planboot.sim.settings import COLLISIONS
from planboot.suites import kitchen
from planboot.tasks.spec import load_task, with_engine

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
    """Wraps an engine's ``step`` so that the seconds spent inside it add up in ``self.seconds``
    (by ``clock``: wall time by default)."""

    def __init__(self, engine, clock=time.perf_counter):
        self.seconds = 0.0
        self._step = engine.step
        self._clock = clock
        engine.step = self

    def __call__(self, n: int = 1) -> None:
        clock = self._clock
        t = clock()
        self._step(n)
        self.seconds += clock() - t


def _task(name: str, engine: str | None):
    return with_engine(load_task(name), engine)


@contextlib.contextmanager
def planner_learner(task, demos=None, make=DMPLearner) -> Iterator[tuple]:
    """The set-up every rollout figure shares: ``task``'s env and a learner (``make(task, env)``:
    a ``DMPLearner`` by default) fitted to its planner demos (``demos``, or planned and executed
    now), yielded as ``(learner, env)``; the env is closed on leaving, whatever happened."""
    demos = collect_demos(task, log=lambda *a: None) if demos is None else demos
    env = PlanbootEnv(task)
    try:
        learner = make(task, env)
        learner.init_policy("planner", demos, 0)
        yield learner, env
    finally:
        env.close()


def engine_and_env(quick: bool, engine: str | None = None) -> dict:
    """DMP rollouts in the drawer env, with the time inside the engine's ``step`` measured in the same
    rollouts: the engine's limit for exactly these states (the arm moving, the hook in contact)."""
    task = _task("drawer", engine)
    with planner_learner(task) as (learner, env):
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
    total, engine = statistics.median(totals), statistics.median(insides)
    return {
        "engine_steps_per_s": n_phys / engine,
        "env_physics_steps_per_s": n_phys / total,
        "env_ratio": engine / total,
        "engine_idle_scene_steps_per_s": idle,
    }


_WORKER = {}


def _init_worker(task_name: str, engine: str | None = None) -> None:
    """A pool worker's learner, kept (and its env closed) until the worker exits."""
    quiet_ompl()  # a spawned worker starts with OMPL's chatty default, as the CLI does
    stack = contextlib.ExitStack()
    _WORKER["learner"], _ = stack.enter_context(planner_learner(_task(task_name, engine)))
    _WORKER["stack"] = stack


def _rollout_costs(thetas):
    return _WORKER["learner"].rollout(thetas).costs


def rollout_speedup(quick: bool, engine: str | None = None) -> dict:
    reps = 2 if quick else 5
    with planner_learner(_task("drawer", engine)) as (learner, _):
        thetas = learner.search.ask(generator(0, "planner", EXPLORATION, 0))
        serial = _timed(lambda: learner.rollout(thetas).costs, reps)
    ctx = mp.get_context("spawn")
    with ctx.Pool(2, initializer=_init_worker, initargs=("drawer", engine)) as pool:
        half = len(thetas) // 2
        pool.map(_rollout_costs, [thetas[:1], thetas[1:2]])  # warm both workers
        parallel = _timed(lambda: pool.map(_rollout_costs, [thetas[:half], thetas[half:]]), reps)
    return {"rollout_speedup_2_workers": serial / parallel, "rollout_serial_s": serial, "rollout_2_workers_s": parallel}


def plan_seconds(quick: bool, engine: str | None = None) -> dict:
    """(The planner's model does not depend on the engine.)"""
    out = {}
    for name in TASKS:
        task = load_task(name)
        out[name] = _timed(lambda t=task: initial_mp_demo(t), 1 if quick else 3)
    return {"plan_seconds": out}


def learning_overhead(quick: bool, engine: str | None = None) -> dict:
    """Fraction of one update's wall time spent outside the engine's step, per task."""
    out = {}
    for name in TASKS:
        task = _task(name, engine)
        if quick:
            task = dataclasses.replace(task, search=dataclasses.replace(task.search, rollouts=4))
        with planner_learner(task, make=make_learner) as (learner, env):
            timer = StepTimer(env.engine)
            learner.update(0, "planner", 0)  # warm-up (first-call costs)
            timer.seconds = 0.0
            t = time.perf_counter()
            learner.update(0, "planner", 1)
            total = time.perf_counter() - t
        out[name] = 1.0 - timer.seconds / total
    return {"learning_overhead_fraction": out}


def dmp_vs_movement_primitives(quick: bool) -> dict:
    try:
        from movement_primitives.dmp import DMP as MPDMP  # optional: the bench extra
    except ImportError:
        return {
            "dmp_vs_movement_primitives": None,
            "dmp_vs_movement_primitives_note": "movement_primitives not installed (pip install 'planboot[bench]')",
        }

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
    return {
        "dmp_vs_movement_primitives": statistics.median(b) / statistics.median(a),
        "dmp_planboot_s": statistics.median(a),
        "dmp_movement_primitives_s": statistics.median(b),
    }


# ---------------------------------------------------------------------------- MuJoCo and PyBullet

MUJOCO_TASKS = ("drawer", "tball")
MUJOCO_KEYS = ("mujoco_engine_steps_per_s", "mujoco_vs_bullet_engine", "mujoco_vs_bullet_env", "mujoco_env_ratio")
# The side by side counts this thread's CPU time: on a shared machine the time the process waits for a
# core is not its own, and it falls on either engine at random. Measured (three runs of each at a load
# of 4 on 2 cores, MuJoCo over PyBullet over whole batched rollouts): drawer 1.47-1.99 by wall time,
# 2.01-2.06 by CPU time; t-ball 1.57-2.11 and 1.73-1.80. Both engines step in this thread; what is
# left out is the work of BLAS threads in the DMP integration (the same for both engines). A reading
# costs 0.3 µs, against 50-150 µs of physics per control step.
CLOCK = time.thread_time


def with_collision(task, collision: str):
    """``task`` on MuJoCo with ``[sim.mujoco] collision = collision``."""
    task = with_engine(task, "mujoco")
    return dataclasses.replace(
        task, sim=dataclasses.replace(task.sim, mujoco=dataclasses.replace(task.sim.mujoco, collision=collision))
    )


def mujoco_unavailable() -> str | None:
    """Why the MuJoCo engine cannot be built here (its one-line install hint), or None."""
    try:
        engine_class("mujoco")
    except TaskError as e:
        return str(e)
    return None


class CallTimer:
    """Wraps ``obj.<name>`` (a method) so that the seconds spent inside its calls add up in
    ``self.seconds``, by ``clock``."""

    def __init__(self, obj, name: str, clock=time.perf_counter):
        self.seconds = 0.0
        self._fn = getattr(obj, name)
        self._clock = clock
        setattr(obj, name, self)

    def __call__(self, *args, **kwargs):
        clock = self._clock
        t = clock()
        out = self._fn(*args, **kwargs)
        self.seconds += clock() - t
        return out


def side_by_side(task_name: str, rollouts: int, repeats: int) -> dict:
    """The task's DMP rollouts on PyBullet and on MuJoCo (each collision kind), interleaved.

    Every env runs the same ``rollouts`` parameter vectors (PI²-CMA's first samples around the DMP
    fitted to the planner demo, which is planned and executed on PyBullet, so that every engine
    gets the same demo) through ``DMPLearner.rollout``, one rollout per call, each rollout on every
    config before the next (the order rotating). Three times are taken in each: inside the engine's
    ``step()``, inside the env's ``step()`` and ``reset()`` (the command, physics, observation,
    fault check and reward: the env's own work), and the whole rollout (with the DMP integration and
    the tracking controller, as ``env_ratio`` counts it). A repeat sums them over the rollouts. Per
    config the medians of the repeats, and per MuJoCo config the median of the repeats'
    PyBullet-over-MuJoCo ratios of each."""
    task = _task(task_name, "bullet")
    demos = collect_demos(task, log=lambda *a: None)
    configs = {"bullet": task, **{c: with_collision(task, c) for c in COLLISIONS}}
    runs = {}
    with contextlib.ExitStack() as stack:  # every env closed, whatever happens
        for label, t in configs.items():
            learner, env = stack.enter_context(planner_learner(t, demos))
            # the engine's step inside the env's: the env's timers include the engine's
            timers = (StepTimer(env.engine, CLOCK), CallTimer(env, "step", CLOCK), CallTimer(env, "reset", CLOCK))
            runs[label] = (learner, timers, env)
        thetas = runs["bullet"][0].search.ask(generator(0, "planner", EXPLORATION, 0))[:rollouts]
        n_phys = len(thetas) * task.n_steps * task.substeps
        for learner, _, _ in runs.values():
            learner.rollout(thetas[:1])  # warm-up
        times = {label: {"engine": [], "env": [], "rollout": []} for label in runs}
        finals = {label: [] for label in runs}
        labels = list(runs)
        for r in range(repeats):
            rollout = dict.fromkeys(labels, 0.0)
            for _, (engine, step, reset), _ in runs.values():
                engine.seconds = step.seconds = reset.seconds = 0.0
            for i in range(len(thetas)):  # rollout by rollout, so that a slow spell hits every config alike
                k = (r * len(thetas) + i) % len(labels)
                for label in labels[k:] + labels[:k]:
                    t0 = CLOCK()
                    ro = runs[label][0].rollout(thetas[i : i + 1])
                    rollout[label] += CLOCK() - t0
                    if r == 0:
                        finals[label].append(float(ro.object_final[0]))
            for label, (_, (engine, step, reset), _) in runs.items():
                times[label]["rollout"].append(rollout[label])
                times[label]["engine"].append(engine.seconds)
                times[label]["env"].append(step.seconds + reset.seconds)

    out = {"rollouts": len(thetas), "repeats": repeats, "physics_steps": n_phys}
    for label, t in times.items():
        med = {key: statistics.median(v) for key, v in t.items()}
        row = {
            "engine_steps_per_s": n_phys / med["engine"],
            "env_physics_steps_per_s": n_phys / med["env"],
            "rollout_physics_steps_per_s": n_phys / med["rollout"],
            "env_ratio": med["engine"] / med["env"],
            "rollout_ratio": med["engine"] / med["rollout"],
            "mean_final_q_object": float(np.mean(finals[label])),
        }
        if label != "bullet":
            for key in ("engine", "env", "rollout"):
                row[f"vs_bullet_{key}"] = statistics.median(b / m for b, m in zip(times["bullet"][key], t[key]))
        out[label] = row
    return out


def mujoco_breakdown(task_name: str, collision: str = "mesh") -> dict:
    """Where MuJoCo's time goes in one of the task's DMP rollouts (the first PI²-CMA sample): the
    MuJoCo engine's own breakdown (``MujocoEngine.breakdown``, ``planboot.sim.mujoco.profile``)."""
    task = _task(task_name, "bullet")
    demos = collect_demos(task, log=lambda *a: None)  # planned and executed on PyBullet, as side_by_side's
    with planner_learner(with_collision(task, collision), demos) as (learner, env):
        theta = learner.search.ask(generator(0, "planner", EXPLORATION, 0))[:1]
        return {"collision": collision, **env.engine.breakdown(lambda: learner.rollout(theta))}


def demo_outcomes(tasks=TASKS) -> dict:
    """Each task's noise-free planner demo tracked on PyBullet and on MuJoCo (each collision kind):
    q_O at the end (README, "Two engines"), and for a free object whether it left its rest."""
    out = {}
    for name in tasks:
        task = _task(name, "bullet")
        one = dataclasses.replace(task, demos=dataclasses.replace(task.demos, n=1))
        demos, failures = initial_mp_demos(one, log=None)
        if not demos:
            raise RuntimeError(f"{name}: no demo ({failures})")
        demo = demos[0]
        y, yd = demo.sample(np.arange(task.n_steps) * task.control_dt)
        lim = np.asarray(task.robot.velocity_limits, dtype=float)
        row = {"planned": float(demo.report["object_reached"])}
        for label, t in (("bullet", task), *((f"mujoco {c}", with_collision(task, c)) for c in COLLISIONS)):
            e = make_engine(t)
            try:
                e.reset(q_robot=demo.q[0])
                for i in range(len(y)):
                    e.command_velocity(np.clip(yd[i] + task.sim.tracking_gain * (y[i] - e.robot_q()), -lim, lim))
                    e.step(task.substeps)
                row[label] = float(e.object_q())
                if task.object.free:
                    row[label + " left_rest"] = e.object_left_rest()
            finally:
                e.close()
        out[name] = row
    return out


def mujoco_vs_bullet(quick: bool, engine: str | None = None) -> dict:
    """The MuJoCo keys (module docstring), whatever ``engine`` is: both engines are measured."""
    why = mujoco_unavailable()
    if why is not None:
        return {**{key: None for key in MUJOCO_KEYS}, "mujoco_note": why}
    rollouts, repeats = (3, 3) if quick else (10, 5)
    detail = {name: side_by_side(name, rollouts, repeats) for name in MUJOCO_TASKS}
    drawer = detail["drawer"]
    return {
        "mujoco_engine_steps_per_s": {c: drawer[c]["engine_steps_per_s"] for c in COLLISIONS},
        "mujoco_vs_bullet_engine": {c: drawer[c]["vs_bullet_engine"] for c in COLLISIONS},
        "mujoco_vs_bullet_env": {name: {c: d[c]["vs_bullet_env"] for c in COLLISIONS} for name, d in detail.items()},
        "mujoco_env_ratio": {name: {c: d[c]["env_ratio"] for c in COLLISIONS} for name, d in detail.items()},
        "mujoco_side_by_side": detail,
        "mujoco_breakdown": {name: mujoco_breakdown(name) for name in MUJOCO_TASKS},
    }


def robot_overhead(quick: bool, engine: str | None = None) -> dict:
    """The robot interface's cost: the drawer's planner demo tracked directly in the env, through
    ``RobotEnv`` over an in-process ``SimRobot``, and through ``RobotEnv`` over ZeroMQ to a
    ``planboot robot-server`` in another process on localhost, episode by episode in turn; wall time
    (the client waits on the socket while the server simulates). ``None`` with a note without pyzmq."""
    try:
        import zmq  # noqa: F401  (optional: the robot extra; only whether it is there)
    except ImportError as e:
        return {"robot_local_vs_direct": None, "robot_tcp_vs_local": None, "robot_note": f"{type(e).__name__}: {e}"}
    task = _task("drawer", engine)
    demo = collect_demos(task, log=lambda *a: None).demos[0]
    y, yd = demo.sample(np.arange(task.n_steps) * task.control_dt)
    gain = task.sim.tracking_gain
    with contextlib.ExitStack() as stack:  # the server stopped and every env closed, whatever happens
        server = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "planboot.cli",
                "robot-server",
                "drawer",
                "--port",
                "0",
                "--engine",
                task.sim.engine,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        stack.callback(server.communicate, timeout=30)
        stack.callback(server.terminate)
        direct = stack.enter_context(contextlib.closing(PlanbootEnv(task)))
        local = stack.enter_context(contextlib.closing(RobotEnv(SimRobot(task), task)))
        endpoint = server.stdout.readline().split(" on ")[1].split(";")[0]
        remote = stack.enter_context(contextlib.closing(RobotEnv(RemoteRobot(endpoint), task)))
        ratios_local, ratios_tcp = [], []
        for _ in range(3 if quick else 10):
            t0 = time.perf_counter()
            track(direct, y, yd, gain)
            t1 = time.perf_counter()
            track(local, y, yd, gain)
            t2 = time.perf_counter()
            track(remote, y, yd, gain)
            t3 = time.perf_counter()
            ratios_local.append((t2 - t1) / (t1 - t0))
            ratios_tcp.append((t3 - t2) / (t2 - t1))
    return {
        "robot_local_vs_direct": statistics.median(ratios_local),
        "robot_tcp_vs_local": statistics.median(ratios_tcp),
    }


def kitchen_env(quick: bool, engine: str | None = None) -> dict:
    """The kitchen wrapper's env steps per second against the suite's env stepped bare (zero
    action), episode by episode in turn, in CPU time (``CLOCK``)."""
    try:
        task = load_task("kitchen-microwave")
    except Exception as e:  # gymnasium-robotics (or mujoco) missing: the key says so
        return {"kitchen_env_ratio": None, "kitchen_note": f"{type(e).__name__}: {e}"}
    zero7, zero9 = np.zeros(7), np.zeros(9)
    n = task.n_steps
    ours, theirs = [], []
    with contextlib.closing(suites.make_env(task)) as env, contextlib.closing(kitchen.bare_env(task)) as bare:
        for _ in range(2 if quick else 5):
            t = CLOCK()
            env.reset()
            for _ in range(n):
                env.step(zero7)
            ours.append(n / (CLOCK() - t))
            t = CLOCK()
            bare.reset(seed=0)
            for _ in range(n):
                bare.step(zero9)
            theirs.append(n / (CLOCK() - t))
    a, b = statistics.median(ours), statistics.median(theirs)
    return {"kitchen_env_ratio": a / b, "kitchen_env_steps_per_s": a, "kitchen_suite_steps_per_s": b}


def metaworld_env(quick: bool, engine: str | None = None) -> dict:
    """The Meta-World wrapper's env steps per second against the suite's env stepped bare (zero
    action), episode by episode in turn, in CPU time (``CLOCK``)."""
    try:
        from planboot.suites import metaworld

        task = load_task("metaworld-drawer-open")
    except Exception as e:  # metaworld (or mujoco) missing: the key says so
        return {"metaworld_env_ratio": None, "metaworld_note": f"{type(e).__name__}: {e}"}
    n = task.n_steps
    zero = np.zeros(4)
    ours, theirs = [], []
    with contextlib.closing(suites.make_env(task)) as env, contextlib.closing(metaworld.bare_env(task)) as bare:
        for _ in range(2 if quick else 5):
            t = CLOCK()
            env.reset()
            for _ in range(n):
                env.step(zero)
            ours.append(n / (CLOCK() - t))
            t = CLOCK()
            bare.reset()
            for _ in range(n):
                bare.step(zero)
            theirs.append(n / (CLOCK() - t))
    a, b = statistics.median(ours), statistics.median(theirs)
    return {"metaworld_env_ratio": a / b, "metaworld_env_steps_per_s": a, "metaworld_suite_steps_per_s": b}


TARGETS = {
    "env_ratio": 0.7,
    "rollout_speedup_2_workers": 1.7,
    "plan_seconds": 1.0,
    "learning_overhead_fraction": 0.10,
    "dmp_vs_movement_primitives": 5.0,
    "mujoco_vs_bullet_env": 2.5,
    "mujoco_env_ratio": 0.7,
}


def run(quick: bool = False, log=print, engine: str | None = None) -> dict:
    """Every figure; ``engine`` overrides each task's ``[sim] engine``."""
    out = {
        "machine": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "cpus": os.cpu_count(),
            "processor": platform.processor(),
        },
        "quick": quick,
        "engine": engine or _task("drawer", None).sim.engine,
    }
    for fn in (
        engine_and_env,
        mujoco_vs_bullet,
        rollout_speedup,
        plan_seconds,
        learning_overhead,
        kitchen_env,
        metaworld_env,
        robot_overhead,
    ):
        log(f"bench: {fn.__name__} ...")
        out.update(fn(quick, engine))
    log("bench: dmp_vs_movement_primitives ...")
    out.update(dmp_vs_movement_primitives(quick))
    return out


def meets(v, target: float, smaller: bool = False) -> str:
    """``meets`` or ``misses`` the target (at most it when ``smaller``), ``n/a`` for no figure."""
    if v is None:
        return "n/a"
    return "meets" if (v <= target if smaller else v >= target) else "misses"


def format_table(r: dict) -> str:
    ok = meets
    rows = [
        ("engine_steps_per_s", f"{r['engine_steps_per_s']:.0f}", "", ""),
        ("env_physics_steps_per_s", f"{r['env_physics_steps_per_s']:.0f}", "", ""),
        ("env_ratio", f"{r['env_ratio']:.2f}", ">= 0.7", ok(r["env_ratio"], 0.7)),
        (
            "rollout_speedup_2_workers",
            f"{r['rollout_speedup_2_workers']:.2f}",
            ">= 1.7",
            ok(r["rollout_speedup_2_workers"], 1.7),
        ),
    ]
    for name, v in r["plan_seconds"].items():
        rows.append((f"plan_seconds[{name}]", f"{v:.2f}", "<= 1.0", ok(v, 1.0, smaller=True)))
    for name, v in r["learning_overhead_fraction"].items():
        tgt = "<= 0.10" if name != "microwave" else "(MLP)"
        rows.append(
            (
                f"learning_overhead_fraction[{name}]",
                f"{v:.3f}",
                tgt,
                ok(v, 0.10, smaller=True) if name != "microwave" else "",
            )
        )
    v = r["dmp_vs_movement_primitives"]
    rows.append(("dmp_vs_movement_primitives", "n/a" if v is None else f"{v:.1f}", ">= 5", ok(v, 5.0)))
    rows += mujoco_rows(r)
    v = r.get("kitchen_env_ratio")
    rows.append(("kitchen_env_ratio", "n/a" if v is None else f"{v:.2f}", "", ""))
    v = r.get("metaworld_env_ratio")
    rows.append(("metaworld_env_ratio", "n/a" if v is None else f"{v:.2f}", "", ""))
    for key in ("robot_local_vs_direct", "robot_tcp_vs_local"):
        v = r.get(key)
        rows.append((key, "n/a" if v is None else f"{v:.3f}", "", ""))
    w = max(len(a) for a, *_ in rows)
    return "\n".join(f"{a:<{w}}  {b:>10}  {c:>8}  {d}" for a, b, c, d in rows)


def mujoco_rows(r: dict) -> list[tuple[str, str, str, str]]:
    """The MuJoCo keys' rows: one per collision kind (and task), ``n/a`` when MuJoCo is missing."""
    rows = []
    specs = (
        ("mujoco_engine_steps_per_s", "{:.0f}", None),
        ("mujoco_vs_bullet_engine", "{:.2f}", None),
        ("mujoco_vs_bullet_env", "{:.2f}", TARGETS["mujoco_vs_bullet_env"]),
        ("mujoco_env_ratio", "{:.2f}", TARGETS["mujoco_env_ratio"]),
    )
    for key, fmt, target in specs:
        v = r.get(key)
        if v is None:
            rows.append((key, "n/a", "" if target is None else f">= {target}", "n/a" if target else ""))
            continue
        per_task = isinstance(next(iter(v.values())), dict)  # {task: {collision: x}} or {collision: x}
        flat = {f"{task},{c}": x for task, per in v.items() for c, x in per.items()} if per_task else v
        for label, x in flat.items():
            rows.append(
                (
                    f"{key}[{label}]",
                    fmt.format(x),
                    "" if target is None else f">= {target}",
                    "" if target is None else meets(x, target),
                )
            )
    return rows


def write_json(r: dict, path: str | Path) -> None:
    """The figures as JSON at ``path`` (atomically), read back to check they parse."""
    atomic_write_json(Path(path), r)
    json.loads(Path(path).read_text())

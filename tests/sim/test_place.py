"""Engine.place: both engines move the object (and the fixtures) per episode without rebuilding the
world, and an episode there is the episode of an engine built on the moved task."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import planboot.sim.mujoco  # noqa: F401  (imports mujoco with its headless GL back end)
from planboot._bullet import pybullet as p
from planboot.planning.demos import initial_mp_demos
from planboot.sim.engine import make_engine
from planboot.tasks.spec import load_task

pytest.importorskip("mujoco")

ENGINES = ["bullet", "mujoco"]
TASKS = ["drawer", "microwave", "tball"]


def on(task, engine):
    return dataclasses.replace(task, sim=dataclasses.replace(task.sim, engine=engine))


def moved(task, d, yaw):
    """``task`` with its object and fixtures moved by ``d`` (m) and turned by ``yaw`` (rad) about the
    vertical through the object's base, the fixtures as one body with it."""
    o = task.object
    c, s = math.cos(yaw), math.sin(yaw)
    base = np.asarray(o.base_position, dtype=float)

    def pose(position, rpy):
        r = np.asarray(position, dtype=float) - base
        p = base + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]]) + np.asarray(d, dtype=float)
        return tuple(p.tolist()), (rpy[0], rpy[1], rpy[2] + yaw)

    op, orpy = pose(o.base_position, o.base_rpy)
    fixtures = []
    for f in task.fixtures:
        fp, frpy = pose(f.base_position, f.base_rpy)
        fixtures.append(dataclasses.replace(f, base_position=fp, base_rpy=frpy))
    return dataclasses.replace(
        task, object=dataclasses.replace(o, base_position=op, base_rpy=orpy), fixtures=tuple(fixtures)
    )


def grasp_position(e) -> np.ndarray:
    """World position of the object's grasp link's frame (a free object's: its body's)."""
    t = e.task
    if t.sim.engine == "bullet":
        if t.object.free:
            return e.obj.position()
        # the link's inertial frame in double precision (getLinkState's link frame is float32-rounded)
        s = p.getLinkState(e.object, e.grasp_link, computeForwardKinematics=True, physicsClientId=e.client)
        assert s[2] == (0.0, 0.0, 0.0)  # a massless grasp frame: its inertial frame is its link frame
        return np.array(s[0])
    name = e.scene.object_body if t.object.free else "object/" + t.object.grasp_link
    return np.array(e.data.xpos[e.model.body(name).id])


@pytest.fixture(scope="module")
def demos():
    out = {}
    for name in TASKS:
        task = load_task(name)
        d, failures = initial_mp_demos(dataclasses.replace(task, demos=dataclasses.replace(task.demos, n=1)))
        assert d, failures
        out[name] = d[0]
    return out


def episode(e, demo, n=None):
    """The demo tracked from reset (the env's tracking law): every control step's q and q_O."""
    task = e.task
    n = task.n_steps if n is None else n
    y, yd = demo.sample(np.arange(n) * task.control_dt)
    lim = np.asarray(task.robot.velocity_limits, dtype=float)
    e.reset(q_robot=demo.q[0])
    out = []
    for i in range(n):
        e.command_velocity(np.clip(yd[i] + task.sim.tracking_gain * (y[i] - e.robot_q()), -lim, lim))
        e.step(task.substeps)
        out.append(np.r_[e.robot_q(), e.object_q()])
    return np.array(out)


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", TASKS)
def test_place_moves_the_object_by_the_offset(engine, name):
    task = on(load_task(name), engine)
    d, yaw = (-0.05, 0.08, 0.0), 0.3
    e = make_engine(task)
    try:
        before = grasp_position(e)
        e.place(moved(task, d, yaw))
        e.reset()
        after = grasp_position(e)
        r = before - np.asarray(task.object.base_position)
        c, s = math.cos(yaw), math.sin(yaw)
        want = np.asarray(task.object.base_position) + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]]) + d
        np.testing.assert_allclose(after, want, rtol=0, atol=1e-9)
        assert abs(after - before).max() > 0.05  # it did move
        assert e.object_q() == pytest.approx(task.object.start, abs=1e-12)
        assert e.task.object.base_position == moved(task, d, yaw).object.base_position
    finally:
        e.close()


@pytest.mark.parametrize("engine", ENGINES)
def test_the_ball_rests_on_the_moved_tee(engine):
    task = on(load_task("tball"), engine)
    e = make_engine(task)
    try:
        e.place(moved(task, (0.06, -0.07, 0.0), 0.2))
        e.reset()
        rest = grasp_position(e).copy()
        e.step(round(task.sim.physics_hz))  # 1 s, the arm still
        assert np.linalg.norm(grasp_position(e) - rest) < 1e-3
        assert e.object_left_rest() is False
        assert abs(e.object_q()) < 1e-3
    finally:
        e.close()


@pytest.mark.parametrize("engine", ENGINES)
def test_place_nominal_is_no_place_bit_for_bit(engine, demos):
    task = on(load_task("drawer"), engine)
    a, b = make_engine(task), make_engine(task)
    try:
        b.place(task)
        assert np.array_equal(episode(a, demos["drawer"], 100), episode(b, demos["drawer"], 100))
    finally:
        a.close()
        b.close()


SCENES = [((0.01, 0.02, 0.0), 0.05), ((-0.05, 0.08, 0.0), 0.3)]  # the first: the demo still opens it


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("name", TASKS)
def test_an_episode_after_place_is_the_moved_tasks(engine, name, demos):
    """Bit for bit: the placed bodies reach the bits a fresh build gives them (PyBullet: the base's
    inertial pose composed as loadURDF composes it; MuJoCo: body_pos/body_quat as the compiler sets
    them, and mj_setConst's qpos0 constants), and nothing else of the world differs."""
    task = on(load_task(name), engine)
    e = make_engine(task)
    try:
        nominal = episode(e, demos[name])
        for k, (d, yaw) in enumerate(SCENES):
            there = moved(task, d, yaw)
            e.place(there)
            placed = episode(e, demos[name])
            fresh = make_engine(there)
            try:
                assert np.array_equal(placed, episode(fresh, demos[name]))
            finally:
                fresh.close()
            if k == 0:
                assert abs(placed[-1, -1] - nominal[-1, -1]) > 1e-3  # the scene moved: the demo ends elsewhere
        e.place(task)
        assert np.array_equal(episode(e, demos[name]), nominal)  # back: today's episode, bit for bit
    finally:
        e.close()


def test_the_kitchen_scene_does_not_vary():
    from planboot import suites
    from planboot.errors import TaskError

    task = load_task("kitchen-microwave")
    e = suites.of(task).make_engine(task)
    try:
        with pytest.raises(TaskError, match=r"^variation: task 'kitchen-microwave' is a kitchen task"):
            e.place(task)
    finally:
        e.close()


def test_an_episode_does_not_depend_on_the_scenes_placed_before():
    """PyBullet keeps collision-detection state across a moved body (scene A then B gave another
    episode in B than B alone: drawer-varied's draws 6 and 7 of default_rng(0)); its place()
    rebuilds, so the episode in a scene is the same whatever came before."""
    from planboot.sim.env import PlanbootEnv
    from planboot.tasks import variation

    task = load_task("drawer-varied")
    ctxs = variation.draw_many(task.variation, np.random.default_rng(0), 8)
    acts = np.random.default_rng(1).uniform(-1, 1, (300, 7))

    def episode(env, ctx):
        obs, _ = env.reset(options={"context": ctx})
        out = [obs]
        for a in acts:
            out.append(env.step(a)[0])
        return np.array(out)

    with PlanbootEnv(task) as after, PlanbootEnv(task) as alone:
        episode(after, ctxs[6])
        assert np.array_equal(episode(after, ctxs[7]), episode(alone, ctxs[7]))

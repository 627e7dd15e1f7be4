"""The gymnasium environment and the World under it: spaces, reward, horizon, determinism, physics.

The env's own claims (spaces, reward, clipping, horizon, determinism of reset, an object at rest)
are tested on each engine (the ``engine`` fixture: ids ``[bullet]``, ``[mujoco]``); the World's
(PyBullet's joint damping, friction, motors) on PyBullet."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet as pb
import pytest

import planboot  # noqa: F401  (registers the envs)
from planboot.sim.bullet import World
from planboot.sim.env import PlanbootEnv, task_reward
from planboot.tasks.spec import TASK_DIR, load_task

DRAWER_TOML = TASK_DIR / "drawer.toml"
DRAWER_URDF = TASK_DIR / "assets" / "drawer.urdf"
LIMITS = np.array([1.71, 1.71, 1.75, 2.27, 2.44, 3.14, 3.14])
HOME = np.array([0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0])


@pytest.fixture(scope="module")
def env(engine):
    e = PlanbootEnv("drawer", engine=engine)
    yield e
    e.close()


def robot_object_contacts(e) -> int:
    """Contacts between the robot and the object, on either engine."""
    if hasattr(e, "contact_points"):  # PyBullet
        return len(e.contact_points())
    m, d = e.model, e.data  # MuJoCo: its scene names the robot's bodies robot/..., the object's object/...
    owner = lambda g: m.body(int(m.geom_bodyid[g])).name.split("/", 1)[0]  # noqa: E731
    return sum(1 for c in d.contact[: d.ncon] if {owner(c.geom1), owner(c.geom2)} == {"robot", "object"})


@pytest.fixture(scope="module")
def drawer_world():
    w = World(load_task("drawer"))
    yield w
    w.close()


def _reward(q_o, a, c=60.0, w=0.001, goal=0.30):
    return -c * (goal - q_o) ** 2 - w * float(np.sum(np.square(a)))


def _random_actions(n, seed=0, scale=1.0):
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 7)) * LIMITS * scale


def _tmp_task(tmp_path, *edits):
    text = DRAWER_TOML.read_text()
    old = 'urdf = "assets/drawer.urdf"'
    assert text.count(old) == 1
    text = text.replace(old, f'urdf = "{DRAWER_URDF.as_posix()}"')
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    path = tmp_path / "custom.toml"
    path.write_text(text)
    return path


# ------------------------------------------------------------------ registration and spaces


def test_gym_make_spaces_and_first_observation(engine):
    # gym.make's env is StandardEnv (normalised actions, float32; tests/sim/test_gym_api.py) around
    # this PlanbootEnv, in the paper's units
    e = gym.make("planboot/DrawerOpen-v0", engine=engine).unwrapped.env
    try:
        assert isinstance(e, PlanbootEnv) and e.task.sim.engine == engine
        assert e.observation_space.shape == (8,)
        assert e.action_space.shape == (7,)
        np.testing.assert_array_equal(e.action_space.high, LIMITS)
        np.testing.assert_array_equal(e.action_space.low, -LIMITS)
        np.testing.assert_array_equal(e.action_space.high, np.array(e.task.robot.velocity_limits))
        obs, info = e.reset(seed=0)
        assert obs.shape == (8,) and obs.dtype == np.float64
        np.testing.assert_allclose(obs[:7], HOME, atol=1e-12)  # q_R
        assert obs[7] == 0.0  # q_O at the task's start
        assert info["q_object"] == 0.0
        obs, r, term, trunc, info = e.step(np.zeros(7))
        assert obs.shape == (8,) and not term and not trunc
        assert r == pytest.approx(-60 * 0.30**2, abs=1e-9)
    finally:
        e.close()


def test_register_is_idempotent():
    from planboot.envs import register_envs

    register_envs()
    register_envs()
    assert gym.registry["planboot/DrawerOpen-v0"].kwargs == {"task": "drawer"}


def test_task_reward_vectorised():
    q = np.array([0.0, 0.1, 0.25])
    a = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    np.testing.assert_allclose(
        task_reward(q, a, 0.25, 60.0, 0.001), [-3.75, -60 * 0.0225 - 0.005, -0.009], rtol=0, atol=1e-12
    )


# ------------------------------------------------------------------ reward


def test_reward_formula_random_actions(env):
    obs, _ = env.reset(seed=3)
    for a in _random_actions(20, seed=1):
        obs, r, term, trunc, info = env.step(a)
        assert not term and not trunc
        assert obs[7] == info["q_object"]
        np.testing.assert_array_equal(info["action"], a)  # within limits: unchanged
        assert abs(r - _reward(obs[7], a)) < 1e-12


def test_action_is_clipped_before_penalty(env):
    env.reset(seed=0)
    big = 10.0 * LIMITS * np.array([1, -1, 1, -1, 1, -1, 1])
    obs, r, _, _, info = env.step(big)
    clipped = LIMITS * np.array([1, -1, 1, -1, 1, -1, 1])
    np.testing.assert_array_equal(info["action"], clipped)
    assert abs(r - _reward(obs[7], clipped)) < 1e-12
    assert abs(r - _reward(obs[7], big)) > 1.0  # the unclipped penalty would be 100x larger


def test_clipped_action_moves_like_the_limit(engine):
    # the simulator, too, receives the clipped action: same trajectory as commanding the limit
    e1, e2 = PlanbootEnv("drawer", engine=engine), PlanbootEnv("drawer", engine=engine)
    try:
        e1.reset(seed=0)
        e2.reset(seed=0)
        a = np.zeros(7)
        a[0] = LIMITS[0]
        for _ in range(5):
            o1 = e1.step(a * 10)[0]
            o2 = e2.step(a)[0]
        np.testing.assert_array_equal(o1, o2)
        assert o1[0] > 0.1  # joint 1 did move (5 steps of 1/60 s at 1.71 rad/s ~ 0.14 rad)
    finally:
        e1.close()
        e2.close()


def test_custom_reward_constants(tmp_path, engine):
    path = _tmp_task(tmp_path, ("c = 60.0", "c = 2.0"), ("action_weight = 0.001", "action_weight = 0.5"))
    custom, default = PlanbootEnv(str(path), engine=engine), PlanbootEnv("drawer", engine=engine)
    try:
        assert custom.c == 2.0 and custom.action_weight == 0.5
        custom.reset(seed=0)
        default.reset(seed=0)
        obs, r, *_ = custom.step(np.zeros(7))
        od, rd, *_ = default.step(np.zeros(7))
        assert obs[7] == 0.0
        assert r == pytest.approx(-2.0 * 0.30**2, abs=1e-12)
        assert rd == pytest.approx(-60.0 * 0.30**2, abs=1e-12)
        for a in _random_actions(10, seed=7):
            oc, rc, *_ = custom.step(a)
            od, rd, *_ = default.step(a)
            np.testing.assert_array_equal(oc, od)  # the reward does not change the physics
            assert abs(rc - _reward(oc[7], a, c=2.0, w=0.5)) < 1e-12
            assert abs(rd - _reward(od[7], a)) < 1e-12
            assert rc != rd
    finally:
        custom.close()
        default.close()


# ------------------------------------------------------------------ horizon


def test_zero_action_episode(env):
    obs, _ = env.reset(seed=0)
    total, steps = 0.0, 0
    while True:
        obs, r, term, trunc, _ = env.step(np.zeros(7))
        total += r
        steps += 1
        assert not term
        if trunc:
            break
        assert steps < 300
    assert steps == 300
    assert total == pytest.approx(-60 * 0.30**2 * 300, rel=1e-3)
    assert abs(obs[7]) < 1e-6  # the drawer stayed shut
    np.testing.assert_allclose(obs[:7], HOME, atol=5e-3)  # the arm held its pose
    # reset starts a new, full-length episode
    env.reset(seed=0)
    assert not env.step(np.zeros(7))[3]


# ------------------------------------------------------------------ determinism


def _rollout(e, actions, seed):
    obs, _ = e.reset(seed=seed)
    out, rewards = [obs], []
    for a in actions:
        obs, r, *_ = e.step(a)
        out.append(obs)
        rewards.append(r)
    return np.array(out), np.array(rewards)


def test_reset_is_deterministic_random_actions(env, engine):
    actions = _random_actions(40, seed=11)
    o1, r1 = _rollout(env, actions, seed=5)
    o2, r2 = _rollout(env, actions, seed=5)
    other = PlanbootEnv("drawer", engine=engine)
    try:
        o3, r3 = _rollout(other, actions, seed=123)
    finally:
        other.close()
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(r1, r2)
    np.testing.assert_array_equal(o1, o3)
    np.testing.assert_array_equal(r1, r3)
    assert np.abs(o1[-1, :7] - HOME).max() > 0.1  # the arm really moved


def test_reset_is_deterministic_with_contacts(env, engine):
    # lean into the cabinet and back out: contacts (and their solver caches) must not leak across resets
    a = np.zeros(7)
    a[1], a[3] = 0.8, 0.5
    actions = [a] * 80 + [-a] * 40

    def run(e):
        obs, _ = e.reset(seed=0)
        out, contacts = [obs], 0
        for x in actions:
            out.append(e.step(x)[0])
            contacts += robot_object_contacts(e.engine)
        return np.array(out), contacts

    o1, c1 = run(env)
    o2, c2 = run(env)
    fresh = PlanbootEnv("drawer", engine=engine)
    try:
        o3, _ = run(fresh)
    finally:
        fresh.close()
    assert c1 > 0 and c1 == c2  # the rollout does touch the object
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(o1, o3)


# ------------------------------------------------------------------ the object in the world


def test_object_joint_damping_from_urdf(drawer_world):
    w = drawer_world
    info = pb.getJointInfo(w.object, w.obj.joint, physicsClientId=w.client)
    assert info[1].decode() == "drawer_slide"
    assert info[2] == pb.JOINT_PRISMATIC
    assert info[6] == 4.0  # jointDamping
    assert (info[8], info[9]) == (0.0, pytest.approx(0.30))


def test_drawer_rests_where_put(env):
    env.reset(seed=0)
    env.engine.reset(q_object=0.1)
    assert env.engine.object_q() == 0.1
    for _ in range(60):
        obs, r, *_ = env.step(np.zeros(7))
    assert abs(obs[7] - 0.1) < 1e-4
    assert abs(r - _reward(obs[7], np.zeros(7))) < 1e-12
    assert r == pytest.approx(-60 * (0.30 - 0.1) ** 2, abs=1e-2)
    assert robot_object_contacts(env.engine) == 0


def _push(w: World, force_x: float, steps: int) -> float:
    drawer = w.object_links["drawer"]
    for _ in range(steps):
        pos, _ = w.link_pose(w.object, drawer)
        pb.applyExternalForce(
            w.object, drawer, [force_x, 0.0, 0.0], pos.tolist(), pb.WORLD_FRAME, physicsClientId=w.client
        )
        w.step()
    return w.object_q()


def test_drawer_is_not_welded(drawer_world):
    w = drawer_world
    w.reset(q_object=0.1)
    q = _push(w, -10.0, 24)  # 10 N towards the robot (the opening direction, -x) for 0.1 s
    assert q > 0.105
    w.reset(q_object=0.1)
    q = _push(w, 10.0, 24)  # and back in
    assert q < 0.095


def test_drawer_friction_holds_small_force(drawer_world):
    w = drawer_world
    w.reset(q_object=0.1)
    q = _push(w, -1.0, 60)  # 1 N < the URDF's 2 N of friction
    assert abs(q - 0.1) < 1e-3


def test_world_reset_and_state(drawer_world):
    w = drawer_world
    q = HOME + 0.1
    w.reset(q_robot=q, q_object=0.2)
    s = w.state()
    np.testing.assert_allclose(s.q_robot, q, atol=1e-12)
    np.testing.assert_array_equal(s.qd_robot, np.zeros(7))
    assert s.q_object == 0.2 and s.qd_object == 0.0
    w.reset()
    np.testing.assert_allclose(w.robot_q(), HOME, atol=1e-12)
    assert w.object_q() == 0.0


def test_link_pose_of_base_is_urdf_frame(drawer_world):
    pos, quat = drawer_world.link_pose(drawer_world.object, -1)
    np.testing.assert_allclose(pos, [0.85, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(np.abs(quat), [0.0, 0.0, 0.0, 1.0], atol=1e-6)
    # the cabinet's inertial origin is (0.2, 0, 0.2): its COM frame is at (1.05, 0, 0.2)


def test_link_pose_of_shifted_rotated_robot_base(tmp_path):
    # the robot's base link_0 has an offset inertial origin too; place it shifted and yawed
    path = _tmp_task(
        tmp_path,
        (
            "base_position = [0.0, 0.0, 0.0]\nbase_rpy = [0.0, 0.0, 0.0]\nhome",
            "base_position = [0.1, -0.2, 0.05]\nbase_rpy = [0.0, 0.0, 0.5]\nhome",
        ),
    )
    w = World(load_task(path))
    try:
        pos, quat = w.link_pose(w.robot, -1)
        np.testing.assert_allclose(pos, [0.1, -0.2, 0.05], atol=1e-6)
        np.testing.assert_allclose(quat, [0.0, 0.0, np.sin(0.25), np.cos(0.25)], atol=1e-6)
        com = pb.getBasePositionAndOrientation(w.robot, physicsClientId=w.client)[0]
        assert np.linalg.norm(np.subtract(com, pos)) > 0.05  # the COM frame is elsewhere: a real check
    finally:
        w.close()


def _applied_torques(world) -> np.ndarray:
    return np.array([s[3] for s in pb.getJointStates(world.robot, world.arm_joints, physicsClientId=world.client)])


def test_velocity_motors_apply_at_most_the_effort_limits():
    """The simulator's motors are the task's ``robot.effort_limits`` (the iiwa 7 R800 datasheet in the
    built-in tasks, not the URDF's 300 N·m): a command far beyond what the arm can follow saturates
    them at exactly those torques, and an arm too weak for its own weight sags."""
    task = load_task("drawer")
    iiwa = np.array([176.0, 176.0, 110.0, 110.0, 110.0, 40.0, 40.0])
    w = World(task)
    try:
        np.testing.assert_array_equal(w.effort, iiwa)
        peak = np.zeros(7)
        for _ in range(60):  # 0.25 s of a hard acceleration on joints 2, 4 and 6
            w.command_velocity(np.array([0.0, 1.7, 0.0, -2.2, 0.0, 3.0, 0.0]))
            w.step(1)
            peak = np.maximum(peak, np.abs(_applied_torques(w)))
        assert np.all(peak <= iiwa * (1 + 1e-9)), peak
        np.testing.assert_allclose(peak[[1, 3, 5]], iiwa[[1, 3, 5]], rtol=1e-6)  # saturated at the limit
        w.reset()
        for _ in range(120):  # held still for 0.5 s: it holds its own weight
            w.command_velocity(np.zeros(7))
            w.step(1)
        assert np.max(np.abs(w.robot_q() - HOME)) < 2e-3
    finally:
        w.close()
    import dataclasses

    weak = dataclasses.replace(task, robot=dataclasses.replace(task.robot, effort_limits=(5.0,) * 7))
    w = World(weak)
    try:
        for _ in range(120):
            w.command_velocity(np.zeros(7))
            w.step(1)
        assert np.all(np.abs(_applied_torques(w)) <= 5.0 * (1 + 1e-9))
        assert np.max(np.abs(w.robot_q() - HOME)) > 0.2  # measured 0.66 rad in 0.5 s
    finally:
        w.close()


# ------------------------------------------------------------------ the episodic env (sim.episode)


def test_an_episode_returns_its_rewards_success_and_left_rest_together(engine):
    """PlanbootEnv is an EpisodicEnv: run_velocities / run_trajectory return the episode whole, its
    success judged at its end (task_success on the last state), the same numbers as stepping it."""
    from planboot.sim.env import task_success
    from planboot.sim.episode import EpisodicEnv, run_policy

    with PlanbootEnv("drawer", engine=engine) as env:
        assert isinstance(env, EpisodicEnv)
        v = _random_actions(env.max_steps, seed=5, scale=0.2)
        tr = env.run_velocities(v)
        stepped = run_policy(env, lambda obs, i: v[i])
        for key in ("obs", "actions", "rewards", "q_object"):
            np.testing.assert_array_equal(getattr(tr, key), getattr(stepped, key))
        assert tr.success is task_success(env.engine, env.task, float(tr.q_object[-1])) is False
        assert tr.left_rest is None and tr.fault is None and tr.n_valid == env.max_steps
        # a trajectory to track: the desired one is the drawer's goal reached in the first step
        home = np.asarray(env.task.robot.home)
        y = np.tile(home, (env.max_steps, 1))
        done = env.run_trajectory(y, np.zeros_like(y), env.task.sim.tracking_gain, start={"q_object": 0.3})
        assert done.success is True and abs(done.q_object[-1] - 0.3) < 0.03


def test_every_step_says_whether_the_episode_would_succeed_there():
    with PlanbootEnv("drawer") as env:
        env.reset(options={"q_object": 0.29})
        assert env.step(np.zeros(7))[4]["success"] is True
        env.reset()
        assert env.step(np.zeros(7))[4]["success"] is False


def test_the_actions_recorded_are_the_policys_and_the_reward_is_on_the_clipped_ones():
    """Trajectory.actions holds what the policy gave (a policy gradient needs it); the env applies
    and rewards the clipped velocity, which RecordingEnv records as ``sent``."""
    from planboot.sim.env import RecordingEnv
    from planboot.sim.episode import run_policy

    big = 10.0 * LIMITS * np.array([1, -1, 1, -1, 1, -1, 1])
    with RecordingEnv("drawer") as env:
        tr = run_policy(env, lambda obs, i: big, n=3)
        rec = env.recordings.pop()
    np.testing.assert_array_equal(tr.actions, np.tile(big, (3, 1)))
    np.testing.assert_array_equal(np.array(rec.sent), np.tile(LIMITS * np.sign(big), (3, 1)))
    np.testing.assert_array_equal(np.array(rec.rewards), tr.rewards)
    for i in range(3):
        assert abs(tr.rewards[i] - _reward(tr.q_object[i], rec.sent[i])) < 1e-12
    # the recording: the arm after reset and after each step, the object likewise
    np.testing.assert_array_equal(np.array(rec.positions[:3]), tr.obs[:, :7])
    np.testing.assert_array_equal(np.array(rec.q_object[1:]), tr.q_object)


def test_the_fault_penalty_is_one_rule_in_three_shapes():
    from planboot.sim.episode import FaultPenalty, idle_reward

    task = load_task("drawer")
    p = FaultPenalty(idle_reward(task))
    assert p.step_reward == -60.0 * 0.30**2  # -c (q_O* - q_O,start)^2
    r = np.arange(1.0, 7.0)
    p.score(r, 3)  # failed at step 2: it and every step after it score the idle reward
    np.testing.assert_array_equal(r, [1.0, 2.0] + [p.step_reward] * 4)
    np.testing.assert_array_equal(FaultPenalty.fold(r, 3), [1.0, 2.0, 4 * p.step_reward])
    refused = np.empty(4)
    p.score(refused, 0)  # nothing executed
    np.testing.assert_array_equal(refused, p.step_reward)

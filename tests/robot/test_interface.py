"""The robot interface: the simulator behind it gives the simulator's numbers, a stand-in adds a
tracker's effects as documented, the safety check stops what breaks a limit before it is sent, and
the ZeroMQ transport delivers whole episodes through lost replies and a restarted server."""

from __future__ import annotations

import dataclasses
import pickle
import threading

import numpy as np
import pytest

pytest.importorskip("zmq")

from planboot.errors import PlanbootError  # noqa: E402
from planboot.experiments.rollouts import idle_return, track  # noqa: E402
from planboot.robot.export import JointTrajectory, check_limits  # noqa: E402
from planboot.robot.interface import Command, HardwareEffects, RobotEnv, RobotError, SimRobot, StandInRobot, tracked  # noqa: E402
from planboot.robot.network import RemoteRobot, RobotServer, parse_address  # noqa: E402
from planboot.robot.safety import SafetyLimits, SafetyViolation  # noqa: E402
from planboot.sim.env import PlanbootEnv  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402


@pytest.fixture(scope="module")
def task():
    return load_task("drawer")


@pytest.fixture(scope="module")
def demo_trajectory(task):
    """The planner's demo of the drawer (Algorithm 2) at the control rate: it opens the drawer."""
    from planboot.experiments.ppb import collect_demos
    from planboot.planning.ompl_planner import quiet_ompl

    quiet_ompl()
    demo = collect_demos(task, log=lambda *a: None).demos[0]
    return demo.sample(np.arange(task.n_steps) * task.control_dt)


def smooth_trajectory(task, amplitude=0.3, rate=2.0):
    """A desired joint trajectory from home, at rest at t = 0, within every limit."""
    n, d = task.n_steps, len(task.robot.home)
    t = np.arange(n) * task.control_dt
    y = np.asarray(task.robot.home) + amplitude * 0.5 * (1 - np.cos(rate * t))[:, None] * np.ones(d)
    yd = amplitude * 0.5 * rate * np.sin(rate * t)[:, None] * np.ones(d)
    return y, yd


def test_the_simulator_behind_the_interface_gives_the_simulators_numbers(task, demo_trajectory):
    y, yd = demo_trajectory
    env = PlanbootEnv(task)
    robot_env = RobotEnv(SimRobot(task), task)
    try:
        direct, through = track(env, y, yd, task.sim.tracking_gain), track(robot_env, y, yd, task.sim.tracking_gain)
        for key in ("obs", "actions", "rewards", "q_object"):
            assert np.array_equal(getattr(direct, key), getattr(through, key)), key
        assert direct.q_object[-1] > 0.25  # the arm opened the drawer (goal 0.3 m): a non-trivial episode
        assert idle_return(env) == idle_return(robot_env)
        assert robot_env.stats.episodes == 2 and robot_env.stats.refused == 0
    finally:
        env.close()
        robot_env.close()


def test_a_trackers_delay_noise_and_moving_average():
    q = np.linspace(0.0, 1.0, 11)
    delayed = tracked(q, HardwareEffects(object_delay=3), np.random.default_rng(0))
    assert np.array_equal(delayed, np.r_[[0.0] * 3, q[:8]])
    smooth = tracked(q, HardwareEffects(object_window=3), np.random.default_rng(0))
    assert np.allclose(smooth[2:], q[1:-1])  # a 3-sample trailing mean of a ramp lags it by one sample
    assert np.isclose(smooth[0], q[0]) and np.isclose(smooth[1], q[:2].mean())
    flat = np.zeros(20000)
    noisy = tracked(flat, HardwareEffects(object_noise=0.01), np.random.default_rng(1))
    averaged = tracked(flat, HardwareEffects(object_noise=0.01, object_window=4), np.random.default_rng(1))
    assert abs(noisy.std() - 0.01) < 0.0005
    assert abs(averaged[4:].std() - 0.01 / 2) < 0.0005  # the mean of 4 independent samples: sigma / 2


@pytest.fixture(scope="module")
def exact_task():
    """The drawer with PyBullet's solver run to all its iterations: every episode a function of its
    start and actions alone (``sim.bullet.solver_residual_threshold = 0``)."""
    return load_task("drawer", ["sim.bullet.solver_residual_threshold=0"])


def test_an_episode_repeats_bit_for_bit_with_the_full_solver(exact_task, demo_trajectory):
    """The planner's drawer demo, executed three times in one world and once in a fresh one: the same
    numbers every time (at PyBullet's default threshold the solver stops early and the second
    execution can differ from the first by ~1e-6 rad, measured on this demo; not on every CPU, so
    that the setting reaches PyBullet is checked apart, in tests/sim/test_engine_seam.py)."""
    y, yd = demo_trajectory
    robot, fresh = SimRobot(exact_task), SimRobot(exact_task)
    try:
        cmd = Command(yd, y, exact_task.sim.tracking_gain)
        eps = [robot.execute(cmd) for _ in range(3)] + [fresh.execute(cmd)]
        assert eps[0].q_object[-1] > 0.25  # the demo opens the drawer (its limit is 0.3)
        for e in eps[1:]:
            np.testing.assert_array_equal(e.q_robot, eps[0].q_robot)
            np.testing.assert_array_equal(e.q_object, eps[0].q_object)
    finally:
        robot.close()
        fresh.close()


def test_a_stand_ins_noise_is_the_same_for_the_same_command(exact_task, demo_trajectory):
    task = exact_task  # exactly repeatable physics: what differs between two executions is the tracker's
    y, yd = demo_trajectory
    effects = HardwareEffects(object_noise=0.002, object_window=5, object_delay=2, seed=7)
    robot = StandInRobot(task, effects=effects)
    clean = SimRobot(task)
    try:
        cmd = Command(yd, y, task.sim.tracking_gain)
        a, b, truth = robot.execute(cmd), robot.execute(cmd), clean.execute(cmd)
        assert np.array_equal(a.q_object, b.q_object)  # drawn from (seed, the command): a retry measures the same
        assert np.array_equal(a.q_robot, truth.q_robot)  # the tracker's effects are on q_O only
        err = a.q_object - tracked(truth.q_object, HardwareEffects(object_delay=2, object_window=5), None)
        assert 0 < np.std(err) < 0.002  # noise, averaged over 5 samples
        other = robot.execute(Command(yd, y, task.sim.tracking_gain * 0.5))
        assert not np.array_equal(
            other.q_object - clean.execute(Command(yd, y, task.sim.tracking_gain * 0.5)).q_object,
            a.q_object - truth.q_object,
        )
    finally:
        robot.close()
        clean.close()


class CountingRobot:
    """A robot that records what it was sent (and executes nothing)."""

    def __init__(self, task):
        self.sim = SimRobot(task)
        self.sent = 0

    def info(self):
        return self.sim.info()

    def execute(self, command):
        self.sent += 1
        return self.sim.execute(command)

    def close(self):
        self.sim.close()


@pytest.mark.parametrize("limit", ["position", "velocity", "acceleration", "workspace"])
def test_a_command_that_breaks_a_limit_is_not_sent(task, limit, caplog):
    y, yd = smooth_trajectory(task)
    j = 3
    if limit == "position":
        _, hi = SafetyLimits.from_task(task).lower, SafetyLimits.from_task(task).upper
        y = y.copy()
        y[100:, j] = hi[j] + 0.05
        expect = "joint 3 (lbr_iiwa_joint_4) position"
    elif limit == "velocity":
        yd = yd.copy()
        yd[120, j] = 10.0  # rad/s, far beyond 2 x 2.27
        expect = "joint 3 (lbr_iiwa_joint_4) velocity 10.0000 rad/s at t = 2.000 s exceeds its limit 4.5400"
    elif limit == "acceleration":
        yd = yd.copy()
        yd[60:, j] += 0.5  # a step of 0.5 rad/s in one 1/60 s step: about 30 rad/s²
        expect = (
            "acceleration 29.7595 rad/s² at t = 1.000 s exceeds its limit 10.0000 rad/s² ([safety] acceleration_limits)"
        )
    else:
        task = load_task("drawer", ["safety.workspace_min=[-2,-2,0]", "safety.workspace_max=[2,2,0.6]"])
        expect = "the end effector's z"
    robot = CountingRobot(task)
    env = RobotEnv(robot, task)
    try:
        with caplog.at_level("WARNING", logger="planboot"):
            tr = track(env, y, yd, task.sim.tracking_gain)
        if limit == "workspace":  # the iiwa's flange at home is 0.645 m up: a 0.6 m ceiling is broken from t = 0
            assert (
                "z 0.6451 m at t = 0.000 s is outside the workspace box (workspace_max z = 0.6000 m, [safety])"
                in tr.fault
            )
        assert expect in tr.fault, tr.fault
        assert robot.sent == 0 and env.stats.refused == 1
        assert np.all(tr.rewards == env.idle_reward) and tr.n_valid == 0  # scored as doing nothing
        assert "the episode was not sent" in caplog.text and "\n" not in tr.fault
        # the same stream within the limits is sent
        ok = track(env, *smooth_trajectory(task), task.sim.tracking_gain) if limit != "workspace" else None
        if ok is not None:
            assert robot.sent == 1 and ok.fault is None
    finally:
        env.close()


def test_one_check_finds_every_violation_and_both_callers_report_from_it(task):
    """SafetyLimits.violations is the one check: it lists every point beyond every limit (kind,
    joint, step, time, value, limit, ratio); the robot refuses a stream with the first record, the
    export with its worst, for the same limit; a stream it passes passes both; a joint whose URDF
    bounds are lower = upper (a continuous joint's 0, 0) bounds no position in either."""

    limits = SafetyLimits.from_task(task)
    y, yd = smooth_trajectory(task)
    times = np.arange(len(y)) * task.control_dt
    assert limits.violations(yd, y) == []
    check_limits(JointTrajectory(limits.joint_names, times, y, yd), limits)  # passes too
    # every point beyond a velocity limit is listed, with its ratio, in step order
    fast = yd * 20
    found = [v for v in limits.violations(fast, y) if v.kind == "velocity"]
    ratio = np.abs(fast) / limits.velocity
    assert [(v.step, v.joint) for v in found] == [tuple(ij) for ij in np.argwhere(ratio > 1 + 1e-9)]
    v = found[0]
    i, j = v.step, v.joint
    assert (v.name, v.time, v.value, v.limit) == (limits.joint_names[j], times[i], fast[i, j], limits.velocity[j])
    assert v.ratio == pytest.approx(ratio[i, j], rel=1e-15) and v.excess == pytest.approx(abs(fast[i, j]) - v.limit)
    for kind, change in (
        ("position", lambda y, v: (y + np.r_[0, 0, 0, 3.0, 0, 0, 0], v)),
        ("velocity", lambda y, v: (y, v * 20)),
        ("acceleration", lambda y, v: (y, v + np.where(np.arange(len(v)) >= 60, 0.5, 0.0)[:, None])),
    ):
        y2, v2 = change(y, yd)
        found = limits.violations(v2, y2)
        assert found and found[0].kind == kind and kind in str(found[0]), (kind, found[:1])
        with pytest.raises(SafetyViolation, match=kind) as e:
            check_limits(JointTrajectory(limits.joint_names, times, y2, v2), limits)
        assert e.value.violations == found  # the same records
        again = pickle.loads(pickle.dumps(e.value))  # whole from a worker process
        assert str(again) == str(e.value) and again.violations == found
    # a non-finite command comes first, whatever else the stream breaks
    nan = yd * 20
    nan[7, 2] = np.nan
    first = limits.violations(nan, y)[0]
    assert (first.kind, first.step, first.joint) == ("finite", 7, 2) and str(first) == (
        f"safety: joint 2 ({limits.joint_names[2]}) has a non-finite command at t = {7 * task.control_dt:.3f} s"
    )
    with pytest.raises(SafetyViolation, match=r"export: safety: joint 2 .* has a non-finite command"):
        check_limits(JointTrajectory(limits.joint_names, times, y, nan), limits)
    # joint 3 made continuous (0, 0 bounds): a position far from 0 is no violation in either
    free = dataclasses.replace(
        limits,
        lower=np.where(np.arange(7) == 3, 0.0, limits.lower),
        upper=np.where(np.arange(7) == 3, 0.0, limits.upper),
    )
    y3 = y + np.r_[0, 0, 0, 3.0, 0, 0, 0]
    assert limits.violations(yd, y3) and free.violations(yd, y3) == []
    check_limits(JointTrajectory(limits.joint_names, times, y3, yd), free)
    # at a limit exactly (a clipped goal): rounding is absorbed, one step beyond is not
    at = y.copy()
    at[:, 0] = limits.upper[0]
    assert limits.violations(yd, at) == []
    at[5, 0] = limits.upper[0] + 1e-6
    assert [(v.kind, v.step, v.joint) for v in limits.violations(yd, at)] == [("position", 5, 0)]
    assert "above its upper limit" in str(limits.violations(yd, at)[0])
    # a stream of another shape than the arm's is a caller's error
    with pytest.raises(ValueError, match=r"expected \(N, 7\)"):
        limits.violations(yd[:, :6], y[:, :6])


def test_the_safety_limits_come_from_the_task_file(task):
    s = SafetyLimits.from_task(task)
    assert np.allclose(s.velocity, 2.0 * np.asarray(task.robot.velocity_limits))  # margin 2 by default
    assert np.allclose(s.acceleration, 2.0 * np.asarray(task.robot.acceleration_limits))
    own = SafetyLimits.from_task(load_task("drawer", ["safety.acceleration_limits=[1,1,1,1,1,1,1]"]))
    assert np.allclose(own.acceleration, 1.0) and np.allclose(own.velocity, s.velocity)
    with pytest.raises(PlanbootError, match=r"safety.velocity_limits: got \[1.0, 1.0\]; expected 7 numbers"):
        SafetyLimits.from_task(load_task("drawer", ["safety.velocity_limits=[1,1]"]))
    with pytest.raises(PlanbootError, match="safety.margin: got -1.0"):
        load_task("drawer", ["safety.margin=-1"])
    # the one shape check: limits built in code are checked as the task's are
    with pytest.raises(
        PlanbootError,
        match=r"safety.acceleration_limits: got \[1.0, 2.0\]; expected 7 numbers, one "
        r"per arm joint \(lbr_iiwa_joint_1, ",
    ):
        dataclasses.replace(s, acceleration=[1, 2])
    assert dataclasses.replace(s, velocity=[1] * 7).velocity.dtype == float


# ------------------------------------------------------------------------------------------------
# over the network
# ------------------------------------------------------------------------------------------------


class Serving:
    """A RobotServer on a free port in a thread."""

    def __init__(self, robot, effects=HardwareEffects(), limits=None):
        self.server = RobotServer(robot, "tcp://127.0.0.1:0", effects, limits)
        self.endpoint = self.server.bind()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.serve, args=(self.stop, 20), daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.server.close()


def test_an_episode_over_the_network_is_the_robots_episode(task, demo_trajectory):
    y, yd = demo_trajectory
    local = SimRobot(task)
    serving = Serving(SimRobot(task))
    remote = RemoteRobot(serving.endpoint)
    try:
        assert remote.info() == local.info()
        cmd = Command(yd, y, task.sim.tracking_gain, np.asarray(task.robot.home))
        a, b = remote.execute(cmd), local.execute(cmd)
        for key in ("q_robot", "q_object", "actions"):
            assert np.array_equal(getattr(a, key), getattr(b, key)), key
        assert (a.n_valid, a.fault, a.left_rest) == (b.n_valid, b.fault, b.left_rest)
        assert a.q_object[-1] > 0.25
        with pytest.raises(RobotError, match=r"refused 'execute': command arrays \[\('velocities', \[5, 3\]\)\]"):
            remote.execute(Command(np.zeros((5, 3))))
    finally:
        remote.close()
        serving.close()
        local.close()


def test_lost_replies_are_retried_and_the_episode_is_whole(task, caplog):
    y, yd = smooth_trajectory(task)
    cmd = Command(yd, y, task.sim.tracking_gain)
    sim = SimRobot(task)
    truth = sim.execute(cmd)
    robot = CountingRobot(task)
    serving = Serving(robot, HardwareEffects(drop=0.6, seed=3))
    remote = RemoteRobot(serving.endpoint + "?timeout=0.3&retries=30")
    try:
        with caplog.at_level("WARNING", logger="planboot"):
            episodes = [remote.execute(cmd) for _ in range(2)]
        # every lost reply cost a reconnect (and a reply slower than 0.3 s on a loaded machine one more)
        assert serving.server.dropped >= 1 and remote.reconnects >= serving.server.dropped
        assert "reconnecting and sending it again" in caplog.text
        for ep in episodes:
            assert np.array_equal(ep.q_object, truth.q_object) and np.array_equal(ep.q_robot, truth.q_robot)
        assert robot.sent == 2  # a retried request was answered from the reply the robot had: run once each
    finally:
        remote.close()
        serving.close()
        sim.close()


def test_an_unreachable_robot_is_one_line():
    remote = RemoteRobot("tcp://127.0.0.1:9?timeout=0.2&retries=1&handshake=0.2&handshake_retries=1")
    try:
        with pytest.raises(RobotError) as e:
            remote.info()
        assert str(e.value) == (
            "robot tcp://127.0.0.1:9: no answer to the connection handshake after 2 attempts of 0.2 s each; "
            "check that planboot robot-server is running on that host and port (its --host and --port) and "
            "that this machine reaches it (the address, a firewall)"
        )
    finally:
        remote.close()


def test_a_robot_serving_another_task_is_refused(task):
    serving = Serving(SimRobot(load_task("microwave")))
    try:
        with pytest.raises(RobotError, match="robot: serves task 'microwave' .* expected 'drawer'"):
            RobotEnv(RemoteRobot(serving.endpoint), task)
    finally:
        serving.close()


@pytest.mark.parametrize(
    "text", ["http://h:1", "tcp://h", "tcp://h:1/x", "tcp://h:1?timeout=0", "tcp://h:1?x=1", "tcp://h:99999"]
)
def test_bad_addresses_name_the_option(text):
    with pytest.raises(PlanbootError, match=r"^--robot: got .*; expected tcp://HOST:PORT"):
        parse_address(text)


def test_the_server_checks_the_safety_limits_again(task):
    """A client that sends a violating stream anyway (its own limits looser, or none) is refused by
    the robot's side before the robot moves."""
    robot = CountingRobot(task)
    serving = Serving(robot, limits=SafetyLimits.from_task(task))
    remote = RemoteRobot(serving.endpoint)
    try:
        y, yd = smooth_trajectory(task)
        yd = yd.copy()
        yd[120, 3] = 10.0
        with pytest.raises(
            RobotError, match=r"refused 'execute': safety: joint 3 \(lbr_iiwa_joint_4\) velocity 10\.0000"
        ):
            remote.execute(Command(yd, y, task.sim.tracking_gain))
        assert robot.sent == 0
        remote.execute(Command(*smooth_trajectory(task)[::-1], task.sim.tracking_gain))
        assert robot.sent == 1
    finally:
        remote.close()
        serving.close()


def test_a_real_time_stand_in_takes_the_episodes_time_and_measures_the_same():
    """--real-time paces an episode to its reset plus its duration on the wall clock (a lower bound:
    sleeping is all it adds), and changes no number."""
    task = load_task("drawer", ["horizon=0.5"])
    y, yd = smooth_trajectory(task)
    cmd = Command(yd, y, task.sim.tracking_gain)
    paced = StandInRobot(task, effects=HardwareEffects(reset_seconds=0.1, real_time=True))
    plain = SimRobot(task)
    try:
        a, b = paced.execute(cmd), plain.execute(cmd)
        assert a.seconds >= 0.1 + 0.5 and np.array_equal(a.q_robot, b.q_robot)
        assert np.array_equal(a.q_object, b.q_object)
    finally:
        paced.close()
        plain.close()


def test_a_workspace_violation_is_timed_by_the_streams_own_times():
    """The box is broken from the 51st position on: at 50 control steps (0.833 s), or at the time the
    caller gives that point (an export slowed down 2x: 1.667 s)."""
    task = load_task("drawer", ["safety.workspace_min=[-2,-2,0]", "safety.workspace_max=[2,2,1.0]"])
    limits = SafetyLimits.from_task(task)
    y = np.tile(np.asarray(task.robot.home, float), (60, 1))
    y[50:, [1, 3, 5]] = 0.0  # the arm straight up: the flange 1.26 m high
    v = np.zeros_like(y)
    found = limits.violations(v, y)
    assert found and {f.kind for f in found} == {"workspace"} and {f.step for f in found} == set(range(50, 60))
    assert "at t = 0.833 s is outside the workspace box" in str(found[0])
    assert "at t = 1.667 s" in str(limits.violations(v, y, times=2 * np.arange(60) * task.control_dt)[0])
    assert limits.violations(v[:50], y[:50]) == []


def test_a_robots_episode_returns_its_success_judged_on_what_was_measured(task, demo_trajectory):
    """RobotEnv is an EpisodicEnv: an episode's Trajectory carries its success, the simulator's
    through SimRobot; a robot without a criterion of its own is judged by planboot's on the q_O it
    measured (a tracker that lags the whole episode reports the drawer shut: no success)."""
    from planboot.sim.episode import EpisodicEnv

    y, yd = demo_trajectory
    k = task.sim.tracking_gain
    with PlanbootEnv(task) as env:
        direct = env.run_trajectory(y, yd, k)
    assert direct.success is True
    for robot, success in (
        (SimRobot(task), True),
        (StandInRobot(task, effects=HardwareEffects(object_delay=task.n_steps + 1)), False),
    ):
        robot_env = RobotEnv(robot, task)
        try:
            assert isinstance(robot_env, EpisodicEnv)
            through = robot_env.run_trajectory(y, yd, k)
            assert through.success is success and through.left_rest is None and through.fault is None
        finally:
            robot_env.close()


def test_the_simulator_robot_measures_a_failed_episode_from_the_envs_recording(task, monkeypatch):
    """SimRobot's Episode after a fault at step 40: q_R and q_O repeat the last sane state from
    there on, the velocities sent are 0 after the failed step, the failure is named; before it, the
    measurements are the simulated episode's."""
    from planboot._bullet import pybullet as p
    from planboot.sim.bullet import World

    calls = [0]
    original = World.step

    def step(self, n=1):
        calls[0] += 1
        original(self, n)
        if calls[0] == 41:
            p.resetJointState(self.robot, self.arm_joints[1], float("nan"), 0.0, physicsClientId=self.client)

    y, yd = smooth_trajectory(task)
    with PlanbootEnv(task) as env:
        direct = env.run_trajectory(y, yd, task.sim.tracking_gain)
    monkeypatch.setattr(World, "step", step)
    robot = SimRobot(task)
    try:
        ep = robot.execute(Command(yd, y, task.sim.tracking_gain))
    finally:
        robot.close()
    n = task.n_steps
    assert ep.n_valid == 41 and "non-finite" in ep.fault
    assert ep.q_robot.shape == (n + 1, 7) and ep.q_object.shape == (n + 1,) and ep.actions.shape == (n, 7)
    np.testing.assert_array_equal(ep.q_robot[:41], direct.obs[:41, :7])
    np.testing.assert_array_equal(ep.q_robot[41:], np.tile(ep.q_robot[40], (n - 40, 1)))
    np.testing.assert_array_equal(ep.q_object[41:], ep.q_object[40])
    np.testing.assert_array_equal(ep.actions[:41], direct.actions[:41])  # the controller clips: what was sent
    assert np.all(ep.actions[41:] == 0.0)

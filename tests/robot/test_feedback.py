"""Feedback policies on a robot: the ONNX export acts as the torch policy on states the policy
visited, the robot runs it in its own control loop with the learner's noise (the rows of a stepped
episode's draws), a stand-in's tracker effects reach the policy's observations, and a robot-server
that lost the policy (restarted) is sent it again."""

from __future__ import annotations

import threading

import numpy as np
import pytest

pytest.importorskip("zmq")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

import torch  # noqa: E402

from planboot import suites  # noqa: E402
from planboot.experiments.learners import MLPLearner  # noqa: E402
from planboot.robot.feedback import (  # noqa: E402
    FORMAT,
    ExportedPolicy,
    MLPFeedback,
    OnnxActor,
    export_policy,
    run_feedback,
)
from planboot.robot.interface import (  # noqa: E402
    HardwareEffects,
    RobotEnv,
    RobotError,
    SimRobot,
    StandInRobot,
    feedback_digest,
    tracked,
)
from planboot.robot.network import RemoteRobot, RobotServer  # noqa: E402
from planboot.robot.safety import SafetyLimits  # noqa: E402
from planboot.sim.episode import run_policy  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402


@pytest.fixture(scope="module")
def task():
    return load_task("microwave")


@pytest.fixture(scope="module")
def env(task):
    e = suites.make_env(task)
    yield e
    e.close()


@pytest.fixture(scope="module")
def policy(task, env):
    """The microwave's random-init MLP, its output layer scaled up so that it moves the arm (the
    initial one acts at 1 % of its scale) and its normalisation set to a range of the arm."""
    learner = MLPLearner(task, env)
    learner.init_policy("random", None, 0)
    p = learner.policy
    with torch.no_grad():
        p.weights[-1].mul_(60.0)
        p.biases[-1].add_(0.05)
    d = env.n_joints
    p.set_normalization(
        np.r_[np.asarray(task.robot.home), task.object.start],
        np.full(d + 1, 0.4),
        np.zeros(d),
        0.5 * env.velocity_limits,
    )
    return p


@pytest.fixture(scope="module")
def exported(policy, task):
    return export_policy(MLPFeedback(policy), task)


def recorded_states(env, act, n=1000, starts=1):
    """``n`` observations the policy visited: its own episodes in the env, one after the other."""
    states = []
    k = 0
    while len(states) < n:
        start = None if starts == 1 else {"q_robot": np.asarray(env.task.robot.home) + 0.1 * np.sin(np.arange(7) + k)}
        tr = run_policy(env, act, start)
        states.extend(tr.obs[: tr.n_valid])
        k += 1
    return np.array(states[:n])


def test_the_onnx_mlp_acts_as_torch_on_1000_recorded_states(policy, exported, env, task):
    rng = np.random.default_rng(7)
    states = recorded_states(env, MLPFeedback(policy).act(rng))
    assert states.shape == (1000, 8) and np.ptp(states[:, :7], axis=0).min() > 0.05  # the arm moved
    import onnxruntime as ort

    session = ort.InferenceSession(exported.onnx, providers=["CPUExecutionProvider"])
    got = session.run(None, {"obs": states})[0]  # a batch: the graph's batch is dynamic
    want = policy.mean_action(states)
    assert got.dtype == np.float64 and got.shape == (1000, 7)
    assert np.abs(got - want).max() <= 1e-5 and np.abs(want).max() > 0.1
    one = OnnxActor(exported, 8, 7)  # one state at a time, as the robot's loop runs it
    actor = policy.rollout_actor()
    assert max(np.abs(one.mean(s) - actor.mean_action(s)).max() for s in states) <= 1e-5
    doc = exported.doc
    limits = SafetyLimits.from_task(task)
    assert doc["format"] == FORMAT and doc["policy"] == "mlp" and doc["observation"]["names"][-1] == "door_hinge"
    assert doc["rate_limiter"]["velocity_limits"] == limits.velocity.tolist()
    assert doc["rate_limiter"]["acceleration_limits"] == limits.acceleration.tolist()
    assert doc["velocity_clip"]["limits"] == list(task.robot.velocity_limits)
    assert doc["exploration"]["std"] == np.exp(policy.clamped_log_std().detach().numpy()).tolist()
    assert doc["control"] == {"control_hz": 60.0, "dt": 1 / 60, "steps": 300}


def test_an_sb3_actor_as_onnx_acts_as_its_evaluation(task, env):
    pytest.importorskip("stable_baselines3")
    from planboot.experiments.sb3 import SB3Learner

    learner = SB3Learner(task, env, "ppo")
    learner.init_policy("ppo", None, 0)
    pol = learner.model.policy
    with torch.no_grad():
        pol.action_net.weight.mul_(100.0)  # SB3 initialises it at gain 0.01
    rms = learner.venv.obs_rms
    rms.mean = np.r_[np.asarray(task.robot.home), task.object.start] + 0.05
    rms.var = np.full(8, 0.09)
    fp = learner.feedback_policy()
    act = fp.act(None)
    states = recorded_states(env, act, starts=4)
    assert np.ptp(states[:, :7], axis=0).min() > 0.05
    out = OnnxActor(export_policy(fp, task), 8, 7)
    got = np.array([out.mean(s) for s in states])
    want = np.array([act(s, 0) for s in states])
    assert np.abs(got - want).max() <= 1e-5 and np.abs(want).max() > 0.5
    assert fp.std is None


def test_the_robot_runs_the_policy_with_the_learners_noise(policy, env, task):
    """Through the interface the episode is the stepped one's, the generator left where the stepped
    episode leaves it; the actions agree to onnxruntime's rounding."""
    renv = RobotEnv(SimRobot(task), task)
    try:
        a_rng, b_rng = np.random.default_rng(3), np.random.default_rng(3)
        a = run_feedback(env, MLPFeedback(policy), a_rng)
        b = run_feedback(renv, MLPFeedback(policy), b_rng)
        assert a_rng.random() == b_rng.random()  # the same draws
        assert np.abs(a.actions - b.actions).max() < 1e-9 and np.abs(a.obs - b.obs).max() < 1e-6
        assert np.ptp(b.obs[:, :7], axis=0).min() > 0.05
        assert b.n_valid == 300 and renv.stats.episodes == 1
        mean = run_feedback(renv, MLPFeedback(policy))  # the mean: no noise sent, the same export
        assert np.abs(mean.actions - policy.mean_action(mean.obs)).max() < 1e-9
    finally:
        renv.close()


def test_a_short_episode_leaves_the_generator_where_its_steps_leave_it(policy, task, monkeypatch):
    renv = RobotEnv(SimRobot(task), task)
    real = SimRobot.run_feedback

    def failing(self, *args, **kw):  # the simulation fails after 40 steps
        ep = real(self, *args, **kw)
        ep.n_valid, ep.fault = 40, "step 39: a test's fault"
        return ep

    monkeypatch.setattr(SimRobot, "run_feedback", failing)
    try:
        rng, ref = np.random.default_rng(5), np.random.default_rng(5)
        tr = run_feedback(renv, MLPFeedback(policy), rng)
        ref.standard_normal((40, 7))
        assert tr.n_valid == 40 and rng.random() == ref.random()
    finally:
        renv.close()


def test_the_stand_ins_tracker_reaches_the_policys_observations(exported, task):
    """A tracker's lag, noise and smoothing are what the policy acts on: the observations differ
    from the true state by exactly the tracker's effect, and each action is the policy's on them."""
    effects = HardwareEffects(object_delay=3, object_noise=0.02, object_window=2, seed=1)
    true = SimRobot(task)
    stand_in = StandInRobot(task, effects=effects)
    actor = OnnxActor(exported, 8, 7)
    try:
        truth = true.run_feedback(exported)
        seen = stand_in.run_feedback(exported)
        obs = np.column_stack([seen.q_robot[:300], seen.q_object[:300]])
        assert np.abs(seen.policy_actions - np.array([actor.mean(o) for o in obs])).max() == 0.0
        assert not np.array_equal(seen.policy_actions, truth.policy_actions)  # it acted on other numbers
        # the observed q_O is the tracker's of the true q_O of the same episode
        key = feedback_digest(exported.digest, None, None)
        rerun = SimRobot(task)
        try:
            q_true = rerun_true_q(rerun, exported, effects, key, task)
        finally:
            rerun.close()
        assert np.array_equal(seen.q_object, tracked(q_true, effects, effects.rng_of(key, 0)))
        assert np.abs(seen.q_object - q_true).max() > 0.01  # and differs from it by the effect
        again = stand_in.run_feedback(exported)  # the same request, the same noise
        assert np.array_equal(again.q_object, seen.q_object)
    finally:
        true.close()
        stand_in.close()


def rerun_true_q(robot, exported, effects, key, task):
    """The true q_O of the stand-in's episode: the same control loop, shown the tracker's values."""
    truth: list[float] = []

    def observe(obs, i):
        truth.append(float(obs[7]))
        s = obs.copy()
        s[7] = tracked(np.array(truth), effects, effects.rng_of(key, 0))[-1]
        return s

    ep = robot.run_feedback(exported, None, None, observe)
    return ep.q_object  # (SimRobot reports the true q_O)


class Serving:
    """A RobotServer on ``endpoint`` in a thread."""

    def __init__(self, robot, endpoint="tcp://127.0.0.1:0"):
        self.server = RobotServer(robot, endpoint)
        self.endpoint = self.server.bind()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.server.serve, args=(self.stop, 20), daemon=True)
        self.thread.start()

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.server.close()


def test_a_restarted_server_is_sent_the_policy_again(exported, task):
    local = SimRobot(task)
    robot = SimRobot(task)
    first = Serving(robot)
    remote = RemoteRobot(first.endpoint + "?timeout=5&retries=3")
    noise = np.random.default_rng(0).standard_normal((300, 7))
    try:
        a = remote.run_feedback(exported, noise)
        b = local.run_feedback(exported, noise)
        for k in ("q_robot", "q_object", "actions", "policy_actions"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), k
        assert first.server.episodes == 1 and len(first.server._policies) == 1
        first.close()
        second = Serving(robot, first.endpoint)  # a new server on the same port: it holds no policy
        try:
            c = remote.run_feedback(exported, noise)
            assert second.server.episodes == 1 and exported.digest in second.server._policies
            assert np.array_equal(c.policy_actions, b.policy_actions) and np.array_equal(c.q_object, b.q_object)
        finally:
            second.close()
    finally:
        remote.close()
        robot.close()
        local.close()


def test_a_robot_refuses_a_policy_of_another_task(exported, task):
    drawer = SimRobot(load_task("drawer"))
    try:
        with pytest.raises(RobotError, match="a policy exported for task digest .* this robot serves 'drawer'"):
            drawer.run_feedback(exported)
    finally:
        drawer.close()
    bad = ExportedPolicy(b"not onnx", exported.doc)
    robot = SimRobot(task)
    try:
        with pytest.raises(Exception, match="the policy's ONNX graph does not load"):
            robot.run_feedback(bad)
    finally:
        robot.close()


def test_a_feedback_arm_without_the_onnx_packages_is_refused_before_it_runs(monkeypatch):
    from planboot.errors import ConfigError
    from planboot.experiments import run_config

    real = run_config.find_spec
    monkeypatch.setattr(run_config, "find_spec", lambda m: None if m == "onnxruntime" else real(m))
    with pytest.raises(ConfigError, match=r"--robot: got 'sim'; expected onnxruntime installed for policy mlp"):
        run_config.check_robot_arms(load_task("microwave"), ["planner"], "sim")
    run_config.check_robot_arms(load_task("drawer"), ["planner"], "sim")  # a DMP needs none of them

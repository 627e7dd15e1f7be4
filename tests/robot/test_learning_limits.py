"""``[safety] learning = true`` (docs/robot.md, "Learning within the limits"): a DMP's τ stretched to
the smallest factor whose stream passes ``[safety]`` (the shape kept), the rate limiter every
simulated command goes through (exact bounds, the identity on a feasible stream), and a tiny
drawer run whose rollouts are all executed and whose final policy ``planboot export`` accepts at
margin 1 with no ``--time-scale``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planboot.cli import main
from planboot.experiments.export import export_run
from planboot.experiments.learners import DMPLearner
from planboot.io import jsonable
from planboot.policies.dmp import DMP, DMPConfig
from planboot.robot.safety import HEADROOM, STRETCH_TOLERANCE, RateLimiter, SafetyLimits, accelerations, stretch
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import load_task, task_from_dict, upgrade_task_dict

LEARNING = ["safety.learning=true", "safety.margin=1"]


@pytest.fixture(scope="module")
def task():
    return load_task("drawer", LEARNING)


@pytest.fixture(scope="module")
def learner(task):
    """A DMP learner of the drawer (its limits: the task's, margin 1) with a fast DMP: a 0.8 s reach
    from home, well over the acceleration limit (5 rad/s²) at its own speed."""
    lrn = DMPLearner(task, env=None)
    home = np.asarray(task.robot.home, float)
    cfg = DMPConfig(n_basis=8)
    w = np.random.default_rng(0).normal(0.0, 30.0, (7, 8))
    lrn.dmp = DMP(cfg, home, home + np.linspace(0.3, -0.3, 7), 0.8, w, np.ones(7))
    return lrn


def _stream(lrn, theta):
    y, yd, _ = lrn.dmp.rollout_params(theta[None, :], lrn.dt, lrn.n_steps)
    return y[0], yd[0]


def test_the_stretched_stream_passes_and_keeps_the_shape_and_one_percent_faster_fails(learner):
    theta = learner.dmp.get_params()
    lim = learner.limits.scaled(HEADROOM)  # the stretch keeps 10 % below [safety]'s limits, as the rate limiter
    assert lim.violations(*_stream(learner, theta)[::-1])  # too fast at its own τ
    (executed,), (s,), (left,) = learner.within_limits(theta)
    assert left == [] and 1.5 < s < 10.0
    assert executed[-1] == pytest.approx(theta[-1] * s, rel=1e-15)
    assert np.array_equal(executed[:-1], theta[:-1])  # only τ changes
    y, yd = _stream(learner, executed)
    assert lim.violations(yd, y) == []
    # the shape: the stretched stream at t_i is the unscaled one at t_i / s (the same phase)
    y0, _, _ = learner.dmp.rollout(learner.dt / s, learner.n_steps, tau=theta[-1], substeps=40)
    y1, _, _ = learner.dmp.rollout(learner.dt, learner.n_steps, tau=executed[-1], substeps=40)
    assert np.max(np.abs(y1 - y0)) < 1e-9
    # the smallest: 1 % less τ fails (the search's tolerance is 0.1 %)
    assert STRETCH_TOLERANCE < 0.01
    faster = executed.copy()
    faster[-1] *= 0.99
    y, yd = _stream(learner, faster)
    kinds = {v.kind for v in lim.violations(yd, y)}
    assert kinds and kinds <= {"velocity", "acceleration"}


def test_a_feasible_stream_is_not_stretched_and_an_unfixable_one_is_refused(learner):
    slow = learner.dmp.get_params()
    slow[-1] *= 20.0  # 16 s: within every limit
    (executed,), (s,), (left,) = learner.within_limits(slow)
    assert s == 1.0 and left == [] and np.array_equal(executed, slow)
    lim = learner.limits
    # a goal beyond a joint's limit is reached by every stretch up to the largest: refused, and why
    out = learner.dmp.get_params()
    out[-8] = lim.upper[0] + 0.5  # goal of joint 0
    out[-1] = 1.0
    (_,), (s,), (left,) = learner.within_limits(out)
    assert s == 10.0 and left and left[0].kind == "position" and left[0].joint == 0


def test_stretch_is_a_search_on_the_one_check():
    # a stream whose velocity is exactly 2 x the limit at factor 1 passes from factor 2 on (v ∝ 1/s)
    lim = SafetyLimits(("a",), np.array([-10.0]), np.array([10.0]), np.array([1.0]), np.array([1e9]), 0.01)

    def stream(scales):
        t = np.arange(100)[None, :] * 0.01
        v = np.full((len(scales), 100, 1), 2.0) / scales[:, None, None]
        return np.cumsum(v, axis=1) * 0.01 + 0 * t[..., None], v

    s, left = stretch(lim, stream)
    assert left == [] and 2.0 <= s <= 2.0 * (1 + STRETCH_TOLERANCE)


def test_the_rate_limiter_bounds_velocity_and_acceleration_exactly_and_passes_a_feasible_stream():
    v_lim, a_lim, dt = np.array([1.0, 2.0]), np.array([5.0, 3.0]), 1 / 60
    lim = SafetyLimits(("a", "b"), np.array([-1e3] * 2), np.array([1e3] * 2), v_lim, a_lim, dt)
    rl = RateLimiter(v_lim, a_lim, dt)
    raw = np.random.default_rng(1).normal(0.0, 3.0, (300, 2))
    out = np.array([rl(a) for a in raw])
    assert np.all(np.abs(out) <= v_lim)
    acc = np.abs(accelerations(out, np.arange(300) * dt))
    assert np.all(acc <= a_lim * (1 + 1e-12))
    assert np.max(acc / a_lim) == pytest.approx(1.0, rel=1e-9)  # it bounds at the limit, not below it
    assert not [v for v in lim.violations(out, start=np.zeros(2)) if v.kind in ("velocity", "acceleration")]
    assert rl.take_counts()["safety_limited"] == 1
    # a feasible stream goes through unchanged, bit for bit, and is not counted
    t = np.arange(300) * dt
    smooth = np.column_stack([0.5 * np.sin(2 * t), 0.4 * (1 - np.cos(t))])
    assert lim.violations(smooth, start=np.zeros(2)) == []
    rl.reset()
    assert np.array_equal(np.array([rl(a) for a in smooth]), smooth)
    assert rl.take_counts() == {"safety_limited": 0, "safety_limited_steps": 0}


def test_the_env_sends_what_the_limiter_lets_through_only_when_learning(task):
    with PlanbootEnv(task) as env:
        env.reset()
        _, _, _, _, info = env.step(np.full(7, 100.0))
        assert np.allclose(info["action"], HEADROOM * 5.0 / 60.0)  # from rest: one step of the acceleration limit
    with PlanbootEnv(load_task("drawer")) as env:
        assert env.limiter is None
        env.reset()
        _, _, _, _, info = env.step(np.full(7, 100.0))
        assert np.array_equal(info["action"], env.velocity_limits)


def test_the_key_defaults_to_false_and_a_stored_task_without_it_reads_as_false():
    assert load_task("drawer").safety.learning is False
    d = json.loads(json.dumps(load_task("drawer").to_dict(), default=jsonable))  # as config.json stores it
    del d["safety"]["learning"]
    assert upgrade_task_dict(d)["safety"]["learning"] is False
    assert task_from_dict(d).safety.learning is False


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("learning") / "run"
    args = ["run", "drawer", "--init", "planner", "--seeds", "1", "--iterations", "3", "--rollouts", "4"]
    assert main([*args, *sum((["--set", s] for s in LEARNING), []), "--out", str(out)]) == 0
    return out


def test_a_tiny_learning_run_executes_every_rollout_and_its_final_policy_exports_at_margin_1(tiny, tmp_path):
    lines = [json.loads(x) for x in (tiny / "updates" / "planner_seed0.jsonl").read_text().splitlines()]
    assert len(lines) == 3
    assert [d["safety_refused"] for d in lines] == [0, 0, 0]  # no rollout refused
    assert sum(d["safety_scaled"] for d in lines) > 0  # the fitted DMP is too fast at margin 1: stretched
    assert all(
        d["safety_peak_acceleration"] <= HEADROOM + 1e-9 and d["safety_peak_velocity"] <= HEADROOM for d in lines
    )
    paths, what = export_run(tiny, fmt="json", out=tmp_path / "p.json")  # no --time-scale: passes
    assert "iteration 3" in what and len(paths) == 2
    doc = json.loads(paths[1].read_text())
    assert doc["time_scale"] == 1.0


@pytest.mark.slow
def test_through_the_robot_interface_nothing_is_refused_and_the_rows_are_the_simulated_ones(tiny, tmp_path):
    out = tmp_path / "robot"
    args = ["run", "drawer", "--init", "planner", "--seeds", "1", "--iterations", "3", "--rollouts", "4"]
    assert main([*args, *sum((["--set", s] for s in LEARNING), []), "--robot", "sim", "--out", str(out)]) == 0
    lines = [json.loads(x) for x in (out / "updates" / "planner_seed0.jsonl").read_text().splitlines()]
    assert [d["robot_refused"] for d in lines] == [0, 0, 0] and all(d["robot_episodes"] > 0 for d in lines)
    rows = [(r.split(",")[:8]) for r in (out / "results.csv").read_text().splitlines()]
    assert rows == [(r.split(",")[:8]) for r in (tiny / "results.csv").read_text().splitlines()]


def _boxed(lrn, x_max):
    """``lrn``'s limits with a workspace box whose x is at most ``x_max`` (a toy forward kinematics:
    the first three joints' positions are the end effector's x, y, z)."""
    lim = lrn.limits
    big = np.full(3, 1e3)
    return SafetyLimits(
        lim.joint_names, lim.lower, lim.upper, lim.velocity, lim.acceleration, lim.dt,
        -big, np.array([x_max, 1e3, 1e3]), lambda q: np.asarray(q[:3], float),
    )  # fmt: skip


def test_a_dmp_path_out_of_the_workspace_box_is_refused_before_it_runs(learner, monkeypatch):
    slow = learner.dmp.get_params()
    slow[-1] *= 20.0  # within every velocity and acceleration limit
    y, _ = _stream(learner, slow)
    monkeypatch.setattr(learner, "limits", _boxed(learner, float(y[5, 0])))  # joint 0 leaves it after step 5
    (_,), (s,), (left,) = learner.within_limits(slow)
    assert s == 10.0 and left and left[0].kind == "workspace" and left[0].name == "x"


def test_a_motion_out_of_the_workspace_box_is_stopped_by_the_reflex_where_it_leaves(learner, task):
    from planboot.experiments.learners import reflex
    from planboot.sim.episode import FaultPenalty, Trajectory

    n, d = 60, 7
    q = np.zeros((n, d))
    q[:, 0] = np.linspace(0.0, 0.05, n)  # slow: within every limit; x passes 0.03 at step 36
    tr = Trajectory(np.column_stack([q, np.zeros(n)]), np.zeros((n, d)), np.full(n, -1.0), np.linspace(0, 0.1, n))
    tr.q_robot_final = q[-1]
    assert reflex(tr, _boxed(learner, 0.03), task, FaultPenalty(-7.0))
    first = int(np.argmax(q[:, 0] > 0.03))
    assert tr.n_valid == first + 1 and "workspace" in tr.fault
    assert np.all(tr.rewards[:first] == -1.0) and np.all(tr.rewards[first:] == -7.0)
    assert np.all(tr.q_object[first:] == tr.q_object[first])


def test_with_a_horizon_the_limiter_brings_the_arm_to_rest_by_the_end():
    v_lim, a_lim, dt, n = np.array([1.0]), np.array([5.0]), 1 / 60, 120
    lim = SafetyLimits(("a",), np.array([-1e3]), np.array([1e3]), v_lim, a_lim, dt)
    rl = RateLimiter(v_lim, a_lim, dt, horizon=n)
    out = np.array([rl(a) for a in np.full((n, 1), 10.0)])  # full speed to the end
    assert out[-1, 0] == 0.0 and out[-2, 0] == pytest.approx(5.0 / 60)  # at rest at the end
    assert lim.violations(out, start=np.zeros(1)) == []
    # as export writes the motion (central differences, then a point at rest): within the limit too
    mid = np.vstack([(out[:1]) / 2, (out[1:] + out[:-1]) / 2, np.zeros((1, 1))])
    assert lim.violations(mid, start=np.zeros(1)) == []
    # a stream that stops within the limits already goes through unchanged
    t = np.arange(n) * dt
    smooth = (0.5 * np.sin(np.pi * t / t[-1]) ** 2)[:, None]
    smooth[-1] = 0.0  # at rest at its last command
    assert lim.violations(smooth, start=np.zeros(1)) == []
    rl.reset()
    assert np.array_equal(np.array([rl(a) for a in smooth]), smooth)

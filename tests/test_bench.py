"""planboot bench: the table it prints and its argument checks (speed itself is measured by the
benchmark job, never asserted by a test)."""

import math
import subprocess
import sys

import pytest

from planboot import benchmarks
from planboot.benchmarks import format_table

FIGURES = {
    "engine_steps_per_s": 16699.4,
    "env_physics_steps_per_s": 13211.4,
    "env_ratio": 0.7911,
    "rollout_speedup_2_workers": 1.66,
    "plan_seconds": {"drawer": 0.44, "microwave": 1.17, "tball": 1.43},
    "learning_overhead_fraction": {"drawer": 0.173, "microwave": 0.578, "tball": 0.266},
    "dmp_vs_movement_primitives": None,
    "mujoco_engine_steps_per_s": {"mesh": 69026.0, "primitive": 68569.0},
    "mujoco_vs_bullet_engine": {"mesh": 2.43, "primitive": 2.43},
    "mujoco_vs_bullet_env": {"drawer": {"mesh": 2.39, "primitive": 2.51}, "tball": {"mesh": 1.79, "primitive": 1.72}},
    "mujoco_env_ratio": {"drawer": {"mesh": 0.88, "primitive": 0.69}, "tball": {"mesh": 0.9, "primitive": 0.9}},
    "robot_local_vs_direct": 0.9975,
    "robot_tcp_vs_local": 1.0677,
}


def test_table_compares_each_figure_with_its_target():
    lines = format_table(FIGURES).splitlines()
    row = {line.split()[0]: line.split()[1:] for line in lines}
    assert row["env_ratio"] == ["0.79", ">=", "0.7", "meets"]
    assert row["rollout_speedup_2_workers"] == ["1.66", ">=", "1.7", "misses"]
    assert row["plan_seconds[drawer]"][-1] == "meets" and row["plan_seconds[tball]"][-1] == "misses"
    assert row["learning_overhead_fraction[microwave]"] == ["0.578", "(MLP)"]
    assert row["dmp_vs_movement_primitives"] == ["n/a", ">=", "5", "n/a"]
    assert row["mujoco_engine_steps_per_s[mesh]"] == ["69026"]
    assert row["mujoco_vs_bullet_engine[primitive]"] == ["2.43"]
    assert row["mujoco_vs_bullet_env[drawer,mesh]"] == ["2.39", ">=", "2.5", "misses"]
    assert row["mujoco_vs_bullet_env[drawer,primitive]"] == ["2.51", ">=", "2.5", "meets"]
    assert row["mujoco_env_ratio[drawer,primitive]"] == ["0.69", ">=", "0.7", "misses"]
    assert row["mujoco_env_ratio[tball,mesh]"] == ["0.90", ">=", "0.7", "meets"]
    assert row["robot_local_vs_direct"] == ["0.998"] and row["robot_tcp_vs_local"] == ["1.068"]


def test_table_says_n_a_without_mujoco():
    r = dict(FIGURES, **{key: None for key in benchmarks.MUJOCO_KEYS})
    row = {line.split()[0]: line.split()[1:] for line in format_table(r).splitlines()}
    assert row["mujoco_vs_bullet_env"] == ["n/a", ">=", "2.5", "n/a"]
    assert row["mujoco_engine_steps_per_s"] == ["n/a"]


def test_mujoco_keys_are_none_with_a_note_without_mujoco(monkeypatch):
    monkeypatch.setattr(benchmarks, "mujoco_unavailable", lambda: "sim.engine: 'mujoco' is not installed")
    r = benchmarks.mujoco_vs_bullet(quick=True)
    assert all(r[key] is None for key in benchmarks.MUJOCO_KEYS)
    assert "not installed" in r["mujoco_note"]


def _numbers(v):
    return [x for per in v.values() for x in _numbers(per)] if isinstance(v, dict) else [v]


def test_mujoco_keys_measured_side_by_side(monkeypatch):
    """The MuJoCo keys of ``planboot bench --quick`` (the part that measures them), on one rollout
    measured once: each one there, per collision kind (and task), and each the relation of the
    measured times it stands for (their size is the benchmark's business). The engine's step runs
    inside the env's and the env's inside the rollout, so their rates are in that order on any
    machine."""
    pytest.importorskip("mujoco")
    from planboot.tasks.spec import load_task

    measure = benchmarks.side_by_side
    monkeypatch.setattr(benchmarks, "side_by_side", lambda name, rollouts, repeats: measure(name, 1, 1))
    r = benchmarks.mujoco_vs_bullet(quick=True)
    for key in benchmarks.MUJOCO_KEYS:
        v = r[key]
        per = v if key in ("mujoco_engine_steps_per_s", "mujoco_vs_bullet_engine") else v["drawer"]
        assert set(per) == set(benchmarks.COLLISIONS), key
        if key in ("mujoco_vs_bullet_env", "mujoco_env_ratio"):
            assert set(v) == set(benchmarks.MUJOCO_TASKS), key
        assert all(math.isfinite(x) and x > 0 for x in _numbers(v)), (key, v)
    for name, detail in r["mujoco_side_by_side"].items():
        task = load_task(name)
        assert detail["rollouts"] == 1 and detail["physics_steps"] == task.n_steps * task.substeps
        bullet = detail["bullet"]
        for label in ("bullet", *benchmarks.COLLISIONS):
            d = detail[label]
            assert d["engine_steps_per_s"] >= d["env_physics_steps_per_s"] >= d["rollout_physics_steps_per_s"], label
            assert d["env_ratio"] == pytest.approx(d["env_physics_steps_per_s"] / d["engine_steps_per_s"])
        for c in benchmarks.COLLISIONS:  # one repeat: the ratio of the two engines' rates
            assert r["mujoco_env_ratio"][name][c] == detail[c]["env_ratio"]
            assert r["mujoco_vs_bullet_env"][name][c] == pytest.approx(
                detail[c]["env_physics_steps_per_s"] / bullet["env_physics_steps_per_s"]
            )
    for c in benchmarks.COLLISIONS:
        drawer = r["mujoco_side_by_side"]["drawer"]
        assert r["mujoco_engine_steps_per_s"][c] == drawer[c]["engine_steps_per_s"]
        assert r["mujoco_vs_bullet_engine"][c] == pytest.approx(
            drawer[c]["engine_steps_per_s"] / drawer["bullet"]["engine_steps_per_s"]
        )
    b = r["mujoco_breakdown"]["tball"]
    assert b["constraint_rows_per_step"] > 0 and b["solver_iterations_per_step"] > 0
    assert b["us_per_step"]["mj_step"] > 0 and b["us_per_step"]["constraint solver"] > 0


def test_bench_json_must_be_a_json_file(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "bench", "--json", str(tmp_path / "b.txt")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "--json" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "b.txt").exists()


def test_kitchen_wrapper_measured_against_the_bare_suite_env():
    from planboot.benchmarks import kitchen_env

    r = kitchen_env(quick=True)
    # both rates positive and finite, and the ratio is theirs (its size is the benchmark's business)
    assert math.isfinite(r["kitchen_env_steps_per_s"]) and r["kitchen_env_steps_per_s"] > 0
    assert math.isfinite(r["kitchen_suite_steps_per_s"]) and r["kitchen_suite_steps_per_s"] > 0
    assert r["kitchen_env_ratio"] == pytest.approx(r["kitchen_env_steps_per_s"] / r["kitchen_suite_steps_per_s"])


def test_metaworld_wrapper_measured_against_the_bare_suite_env():
    pytest.importorskip("metaworld")
    from planboot.benchmarks import metaworld_env

    r = metaworld_env(quick=True)
    assert math.isfinite(r["metaworld_env_steps_per_s"]) and r["metaworld_env_steps_per_s"] > 0
    assert math.isfinite(r["metaworld_suite_steps_per_s"]) and r["metaworld_suite_steps_per_s"] > 0
    assert r["metaworld_env_ratio"] == pytest.approx(r["metaworld_env_steps_per_s"] / r["metaworld_suite_steps_per_s"])


class _Env:
    def __init__(self, task, closed):
        self.closed = closed

    def close(self):
        self.closed.append(True)


class _FailingFit:
    def __init__(self, task, env):
        pass

    def init_policy(self, init, demos, seed):
        raise RuntimeError("the fit failed")


def test_the_shared_set_up_closes_its_env_whatever_happens(monkeypatch):
    """planner_learner (every rollout figure's set-up) closes the env when the fit fails, when the
    measurement fails, and when it ends."""
    closed = []
    monkeypatch.setattr(benchmarks, "PlanbootEnv", lambda task: _Env(task, closed))
    with pytest.raises(RuntimeError, match="the fit failed"):
        with benchmarks.planner_learner("task", demos=[], make=_FailingFit):
            pass
    assert closed == [True]

    class Fit(_FailingFit):
        def init_policy(self, init, demos, seed):
            assert (init, demos, seed) == ("planner", ["d"], 0)

    with pytest.raises(ZeroDivisionError):
        with benchmarks.planner_learner("task", demos=["d"], make=Fit) as (learner, env):
            assert isinstance(learner, Fit) and env.closed is closed and closed == [True]
            raise ZeroDivisionError("the measurement failed")
    assert closed == [True, True]
    with benchmarks.planner_learner("task", demos=["d"], make=Fit):
        pass
    assert closed == [True, True, True]

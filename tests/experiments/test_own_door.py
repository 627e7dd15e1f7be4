"""A door whose handle frame nobody rotated (identity frame, no <inertial>), pushed shut by the KUKA,
the Panda and the xArm6 from task files written with ``approach = "auto"`` and the default free roll:
it plans and learns, and a demo longer than the horizon is said to be so."""

from __future__ import annotations

import own_objects as oo
import pytest

from planboot.experiments.ppb import collect_demos
from planboot.experiments.runner import demo_lines, format_summary, make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task, with_engine


@pytest.fixture(scope="module")
def door(tmp_path_factory):
    return oo.write(tmp_path_factory.mktemp("door"), "cupboard.urdf", oo.door_urdf())


# ------------------------------------------------------------------------------------------------
# The horizon
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def short(door):
    """The KUKA's door task with a 4 s horizon: its demo (measured 5.38 s) does not fit."""
    return load_task(oo.write(door.parent, "short.toml", oo.task_text(door, horizon=4.0)))


def test_a_demo_longer_than_the_horizon_is_recorded_and_said_in_one_line(short):
    ds = collect_demos(short, log=lambda *a: None)
    rep = ds.report
    assert rep["horizon"] == 4.0
    assert [e["demo"] for e in rep["longer_than_horizon"]] == [0]
    duration = rep["longer_than_horizon"][0]["duration"]
    assert duration == ds.demos[0].duration > 4.0 and rep["executed"][0]["duration"] == duration
    warn = [line for line in demo_lines(ds) if "horizon" in line]
    assert len(warn) == 1
    assert f"longer than the task's horizon (4.00 s): demo 0 {duration:.2f} s" in warn[0]
    assert f"first {100 * 4.0 / duration:.0f}%" in warn[0] and "lengthen horizon" in warn[0]


def test_a_demo_that_fits_says_nothing(door):
    task = load_task(oo.write(door.parent, "long.toml", oo.task_text(door, horizon=8.0)))
    ds = collect_demos(task, log=lambda *a: None)
    assert ds.report["longer_than_horizon"] == [] and not any("horizon" in line for line in demo_lines(ds))


def test_plan_and_run_say_so(short, tmp_path):
    import sys

    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parents[1]))
    from test_cli import run_cli

    r = run_cli("plan", str(short.path), "--out", str(tmp_path / "plan"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stdout.splitlines() if "horizon" in line]
    assert len(lines) == 1 and "(4.00 s): demo 0 5." in lines[0], r.stdout
    assert "approach (auto): +x" in r.stdout  # and which direction it chose, and why the others lost
    assert "b3Warning" not in r.stdout + r.stderr  # the frame-only grasp link: nothing from PyBullet's C code
    exp = make_experiment(short, ["planner"], seeds=1, iterations=1, rollouts=2)
    res = run_experiment(exp, tmp_path / "run", workers=1, log=lambda *a: None)
    text = format_summary(res["summary"])
    lines = [line for line in text.splitlines() if "horizon" in line]
    assert len(lines) == 1 and "(4.00 s): demo 0 of seed 0 5." in lines[0], text
    assert res["summary"][f"{short.name}/planner"]["bootstrap"]["longer_than_horizon"][0]["duration"] > 4.0


# ------------------------------------------------------------------------------------------------
# Three arms
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("arm", sorted(oo.ARMS))
def test_three_arms_plan_the_door_with_auto_and_free_roll_and_the_planner_is_ahead(door, arm, engine, tmp_path):
    task = with_engine(load_task(oo.write(tmp_path, f"{arm}.toml", oo.task_text(door, arm=arm, horizon=6.0))), engine)
    assert task.object.approach == "auto" and task.object.grasp_roll == "free"
    exp = make_experiment(task, ["planner", "random"], seeds=1, iterations=2, rollouts=4)
    run_experiment(exp, tmp_path / "run", workers=1, log=lambda *a: None)
    import json

    report = json.loads((tmp_path / "run" / "demos" / "seed_0" / "report.json").read_text())
    assert report["longer_than_horizon"] == [] and report["executed"][0]["executed_progress"] > 0.5
    rows = RunStore(tmp_path / "run").rows()
    p = {r["iteration"]: r["normalized_return"] for r in rows if r["init"] == "planner"}
    q = {r["iteration"]: r["normalized_return"] for r in rows if r["init"] == "random"}
    # measured (planner / random at iteration 0, seed 0): PyBullet KUKA 0.350 / 0.000, Panda 0.490 / 0.000,
    # xArm6 0.513 / 0.000; MuJoCo 0.350 / 0.000, 0.485 / 0.000, 0.507 / 0.000
    assert p[0] > q[0] + 0.2

"""Doors and drawers whose handle is a plain link (a solid bar, the identity frame at its centre, no
hand-made grasp frame), written as a new user writes them, for the KUKA (bare flange), the Panda
(fingers held shut: they push) and the xArm6 (bare flange): with ``approach = "auto"`` and the default
``grasp_point = "surface"`` they plan, and the planner's policy is ahead of random at iteration 0
(issue 33). Tiny budgets: one seed, one update of two rollouts; the task files coarsen the object
plan (2 cm or 0.02 rad between waypoints) and the IK restarts (3), as a user short of time would."""

from __future__ import annotations

import json

import own_objects as oo
import pytest

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task, with_engine

AXES = {"+x", "-x", "+y", "-y", "+z", "-z"}


def bar_task(tmp, arm: str, kind: str):
    task = load_task(oo.bar_task_file(tmp, arm, kind, extra=oo.FAST_PLANNING))
    assert task.object.approach == "auto" and task.object.grasp_point == "surface"
    return task


def learn(task, tmp):
    exp = make_experiment(task, ["planner", "random"], seeds=1, iterations=1, rollouts=2)
    run_experiment(exp, tmp / "run", workers=1, log=lambda *a: None)
    demo = json.loads((tmp / "run" / "demos" / "seed_0" / "demo_0.json").read_text())
    rows = RunStore(tmp / "run").rows()
    p0 = next(r["normalized_return"] for r in rows if r["init"] == "planner" and r["iteration"] == 0)
    r0 = next(r["normalized_return"] for r in rows if r["init"] == "random" and r["iteration"] == 0)
    return demo, p0, r0


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["door", "drawer"])
def test_the_kuka_plans_a_plain_bar_handle_and_the_planner_is_ahead(kind, engine, tmp_path):
    demo, p0, r0 = learn(with_engine(bar_task(tmp_path, "kuka", kind), engine), tmp_path)
    grasp = demo["stages"]["estimate_grasp"]
    assert grasp["grasp_point"]["rule"] == "pushed face"
    if kind == "door":
        # the shut door is pushed on the bar's outer face (-x), and the best approach lies between the
        # axes (+x-z: down onto the bar's face at 45°, its pre-grasp nearer the start than +x's)
        assert grasp["grasp_point"]["face_normal"] == pytest.approx([-1.0, 0.0, 0.0], abs=1e-6)
        assert grasp["approach_label"] not in AXES
    else:
        # the drawer is pulled by the bar's inner face (+x), from above into the hook's gap
        assert grasp["grasp_point"]["face_normal"] == pytest.approx([1.0, 0.0, 0.0], abs=1e-6)
        assert grasp["approach_label"] == "-z" and demo["reached_fraction"] == 1.0
    assert p0 > r0 + 0.1


@pytest.mark.slow
@pytest.mark.parametrize("arm", ["panda", "xarm6"])
@pytest.mark.parametrize("kind", ["door", "drawer"])
def test_the_panda_and_the_xarm6_plan_a_plain_bar_handle_and_the_planner_is_ahead(arm, kind, tmp_path):
    demo, p0, r0 = learn(bar_task(tmp_path, arm, kind), tmp_path)
    assert demo["stages"]["estimate_grasp"]["grasp_point"]["rule"] == "pushed face"
    assert demo["reached_fraction"] > 0.5
    assert p0 > r0 + 0.1

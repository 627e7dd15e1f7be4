"""The ``[variation]`` table (tasks.variation): contexts drawn reproducibly and in range, the
evaluation set's prefix property, ``in_range``, ``task_at`` (the object and its fixtures moved as one
rigid scene), and the table's one-line errors."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from planboot.errors import TaskError
from planboot.tasks import variation
from planboot.tasks.spec import load_task

DRAWER = load_task("drawer-varied")
V = DRAWER.variation
WIDE = variation.VariationSpec(
    object_position=((-0.06, 0.02), (-0.10, 0.10), (0.0, 0.0)),
    object_yaw=(-0.15, 0.35),
    robot_home=(0.05,) * 7,
    object_start=(0.0, 0.05),
)


def test_the_built_in_varied_tasks_have_the_issues_ranges():
    assert V.object_position == ((-0.06, 0.02), (-0.10, 0.10), (0.0, 0.0))
    assert V.object_yaw == (-0.15, 0.35)  # not -0.35: the arm-configuration flip (docs/varied.md)
    assert variation.feature_names(V) == ["object_position.x", "object_position.y", "object_yaw"]
    mw = load_task("microwave-varied").variation
    assert mw.object_position[:2] == ((-0.08, 0.08), (-0.08, 0.08)) and mw.object_yaw == (-0.25, 0.25)
    tb = load_task("tball-varied").variation
    assert tb.object_position[:2] == ((-0.08, 0.08), (-0.08, 0.08)) and not tb.object_yaw
    assert not load_task("drawer").variation.varied


def test_draws_are_reproducible_and_in_range():
    a = variation.draw_many(WIDE, np.random.default_rng(7), 200)
    b = variation.draw_many(WIDE, np.random.default_rng(7), 200)
    c = variation.draw_many(WIDE, np.random.default_rng(8), 200)
    assert a == b
    assert a != c
    assert all(variation.in_range(WIDE, ctx) for ctx in a)
    pos = np.array([ctx["object_position"] for ctx in a])
    yaw = np.array([ctx["object_yaw"] for ctx in a])
    home = np.array([ctx["robot_home"] for ctx in a])
    start = np.array([ctx["object_start"] for ctx in a])
    assert pos[:, 0].min() >= -0.06 and pos[:, 0].max() <= 0.02
    assert pos[:, 1].min() >= -0.10 and pos[:, 1].max() <= 0.10
    assert np.all(pos[:, 2] == 0.0)  # a range of a point draws the point
    assert yaw.min() >= -0.15 and yaw.max() <= 0.35
    assert np.abs(home).max() <= 0.05 and start.min() >= 0.0 and start.max() <= 0.05
    # uniform, not stuck in a corner: 200 draws spread over most of each range
    assert np.ptp(pos[:, 1]) > 0.18 and np.ptp(yaw) > 0.45
    # features: the varied values in feature_slots' order (z is a point: not a feature)
    f = variation.features(WIDE, a[0])
    assert f.shape == (3 + 1 + 7,)
    assert f[:3].tolist() == [a[0]["object_position"][0], a[0]["object_position"][1], a[0]["object_yaw"]]
    assert f[3] == a[0]["object_start"] and f[4:].tolist() == a[0]["robot_home"]


def test_the_same_generator_gives_the_same_draws_whatever_the_widths():
    """Every key takes its draws whatever its width, so narrowing one range leaves the others' draws."""
    narrow = variation.VariationSpec(object_position=((0.0, 0.0), (-0.10, 0.10), (0.0, 0.0)), object_yaw=(-0.15, 0.35))
    a = variation.draw_many(V, np.random.default_rng(3), 20)
    b = variation.draw_many(narrow, np.random.default_rng(3), 20)
    assert [x["object_yaw"] for x in a] == [x["object_yaw"] for x in b]
    assert [x["object_position"][1] for x in a] == [x["object_position"][1] for x in b]
    assert all(x["object_position"][0] == 0.0 for x in b)


def test_evaluation_contexts_first_k_are_the_same_for_any_n():
    e5 = variation.evaluation_contexts(V, 5, 0)
    e50 = variation.evaluation_contexts(V, 50, 0)
    assert e50[:5] == e5
    assert variation.evaluation_contexts(V, 50, 0) == e50
    other = variation.evaluation_contexts(V, 5, 1)
    assert other != e5  # another evaluation seed, other scenes
    assert all(variation.in_range(V, c) for c in e50)
    # none is the nominal scene or a training scene (those are drawn from other generator keys)
    from planboot.experiments.ppb import training_contexts

    train = training_contexts(DRAWER)
    assert len(train) == DRAWER.demos.contexts == 8
    assert train[0] == variation.nominal(V, DRAWER)
    assert not any(c in e50 for c in train)


def test_in_range_flags_a_context_outside_the_ranges():
    assert variation.in_range(V, {"object_position": [0.02, -0.10, 0.0], "object_yaw": 0.35})  # corners: in
    assert not variation.in_range(V, {"object_position": [0.03, 0.0, 0.0]})  # x beyond +0.02
    assert not variation.in_range(V, {"object_position": [0.0, 0.0, 0.01]})  # z is not varied: only 0 is in
    assert not variation.in_range(V, {"object_yaw": -0.35})  # below -0.15
    assert not variation.in_range(V, {"robot_home": [0.01] + [0.0] * 6})  # home not varied
    assert variation.in_range(V, {})  # the nominal scene


def test_task_at_the_nominal_context_is_the_task_itself():
    for name in ("drawer-varied", "microwave-varied", "tball-varied"):
        task = load_task(name)
        assert variation.task_at(task, variation.nominal(task.variation, task)) == task


def test_task_at_moves_the_object_and_the_robot():
    ctx = {"object_position": [0.01, -0.07, 0.0], "object_yaw": 0.2, "robot_home": [0.03] * 7, "object_start": 0.04}
    t = variation.task_at(DRAWER, ctx)
    assert t.object.base_position == pytest.approx((0.86, -0.07, 0.0), abs=1e-12)  # turned about its own base
    assert t.object.base_rpy == pytest.approx((0.0, 0.0, 0.2), abs=1e-12)
    assert t.robot.home == pytest.approx(tuple(q + 0.03 for q in DRAWER.robot.home), abs=1e-15)
    assert t.object.start == 0.04
    assert (t.robot.base_position, t.object.goal, t.object.urdf) == (
        DRAWER.robot.base_position,
        DRAWER.object.goal,
        DRAWER.object.urdf,
    )


def test_task_at_moves_the_tee_with_its_ball():
    """The t-ball's tee (a fixture) moves and turns with the ball: after a yaw about the ball's base
    the tee-to-ball offset is the old one turned by the yaw (here the tee is right under the ball, so
    the horizontal offset stays zero), and after a shift both move by it."""
    task = load_task("tball-varied")
    tee0, ball0 = np.array(task.fixtures[0].base_position), np.array(task.object.base_position)
    shift = np.array([0.05, -0.03, 0.0])
    t = variation.task_at(task, {"object_position": shift.tolist(), "object_yaw": 0.7})
    tee, ball = np.array(t.fixtures[0].base_position), np.array(t.object.base_position)
    np.testing.assert_allclose(ball - ball0, shift, atol=1e-12)
    np.testing.assert_allclose(tee - ball, tee0 - ball0, atol=1e-12)
    assert t.fixtures[0].base_rpy[2] == pytest.approx(task.fixtures[0].base_rpy[2] + 0.7, abs=1e-12)
    # a fixture off the vertical through the object's base turns about it: the offset turns by the yaw
    import dataclasses

    off = dataclasses.replace(task.fixtures[0], base_position=(0.85, -0.2, 0.0))  # 0.1 m in +x of the ball
    t2 = variation.task_at(dataclasses.replace(task, fixtures=(off,)), {"object_yaw": math.pi / 2})
    rel = np.array(t2.fixtures[0].base_position) - np.array(t2.object.base_position)
    np.testing.assert_allclose(rel, [0.0, 0.1, -0.45], atol=1e-12)


# ------------------------------------------------------------------------------------------------
# One-line errors
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("variation.object_yaw=[0.3, -0.3]", r"^variation\.object_yaw: got \[0\.3, -0\.3\]; expected low <= high"),
        (
            "variation.object_position=[[0.02, -0.06], [0.0, 0.0], [0.0, 0.0]]",
            r"^variation\.object_position\.x: got \[0\.02, -0\.06\]; expected low <= high \(the range is reversed\)",
        ),
        (
            "variation.object_position=[[-0.06, 0.02], [-0.1, 0.1]]",
            r"^variation\.object_position: got 2 ranges; expected 3",
        ),
        (
            "variation.robot_home=[0.05, 0.05, 0.05, 0.05, 0.05, 0.05]",
            r"^variation\.robot_home: got 6 values; expected 7",
        ),
        ("variation.object_start=[0.1]", r"^variation\.object_start: got \[0\.1\]; expected \[low, high\]"),
        (
            "variation.object_position=[[-0.7, 0.0], [0.0, 0.0], [0.0, 0.0]]",
            r"^variation\.object_position: the corner \(-0\.7, \+0\) m puts the object's base 0\.150 m from the "
            r"robot's base",
        ),
    ],
)
def test_a_bad_variation_table_is_one_line(override, message):
    with pytest.raises(TaskError, match=message) as e:
        load_task("drawer", [override])
    assert "\n" not in str(e.value)


def test_a_range_inside_the_robot_stops_run_in_one_line_exit_2(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "run",
            "drawer",
            "--out",
            str(out),
            "--set",
            "variation.object_position=[[-0.8, 0.0], [0.0, 0.0], [0.0, 0.0]]",
        ],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "variation.object_position" in lines[0] and "outside the robot" in lines[0]
    assert "Traceback" not in r.stderr
    assert not out.exists()

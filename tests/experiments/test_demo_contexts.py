"""Recorded demonstrations of a varied task carry their scenes (demo files' context columns):
``variation.context_of`` inverts ``variation.features``; the planner's demos of drawer-varied in 4
training scenes, exported with ``plan --export`` and fed back with ``--init demo:FILE``, are
executed each in its own scene and fit the same contextual DMP as the planner arm; a file without
context columns is every demo in the task file's scene.

Planning the 4 scenes takes about 2 s; the run (2 arms, 1 update of 3 rollouts) a few more."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planboot import api
from planboot.experiments import ppb
from planboot.experiments.learners import ContextualDMPLearner
from planboot.experiments.ppb import recorded_demos
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.planning.demo_file import read_demo_file, write_demo_file
from planboot.robot.bags import read_demos
from planboot.sim.env import PlanbootEnv
from planboot.tasks import variation
from planboot.tasks.spec import load_task

M = 4  # training scenes: n_features + 1 for x, y, yaw, the map interpolates them (test_varied)
OVERRIDES = [f"demos.contexts={M}", "variation.curve_contexts=2", "search.rollouts=3"]
TASK = load_task("drawer-varied", OVERRIDES)
QUIET = lambda *a: None  # noqa: E731

DRAWER = load_task("drawer")
SPECS = [
    TASK.variation,
    variation.VariationSpec(  # every key, some of them a point (not a feature)
        object_position=((-0.06, 0.02), (0.0, 0.0), (-0.01, 0.01)),
        object_yaw=(-0.15, 0.35),
        robot_home=(0.05, 0.0, 0.05, 0.0, 0.0, 0.1, 0.05),
        object_start=(0.0, 0.05),
    ),
    variation.VariationSpec(object_start=(0.01, 0.05)),
    variation.VariationSpec(robot_home=(0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0)),
]


@pytest.mark.parametrize("v", SPECS, ids=["drawer-varied", "every-key", "object_start", "one-joint"])
def test_context_of_inverts_features(v):
    """features(v, context_of(v, task, features(v, ctx))) == features(v, ctx) for drawn contexts;
    context_of of the nominal features is the nominal context, and the values not varied stay the
    task file's."""
    task = dataclasses.replace(DRAWER, variation=v)
    for ctx in variation.draw_many(v, np.random.default_rng(11), 20):
        f = variation.features(v, ctx)
        back = variation.context_of(v, task, f)
        assert np.array_equal(variation.features(v, back), f)
        assert set(back) == set(variation.nominal(v, task))
        assert variation.in_range(v, back) or v is SPECS[2]  # object_start (0.01, 0.05): nominal 0 out of it
    nominal = variation.nominal(v, task)
    assert variation.context_of(v, task, variation.features(v, nominal)) == nominal
    if v is SPECS[1]:  # y is a point: stays 0; z is varied: set
        ctx = variation.context_of(v, task, variation.features(v, {"object_position": [0.01, 0.5, -0.005]}))
        assert ctx["object_position"] == [0.01, 0.0, -0.005]
    with pytest.raises(ValueError, match="expected"):
        variation.context_of(v, task, np.zeros(len(variation.feature_slots(v)) + 1))


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``planboot plan drawer-varied --set demos.contexts=4 --export FILE.csv`` (the API), and the
    planner arm's DemoSet it exported (``collect_demos``, what a run's planner arm fits)."""
    root = tmp_path_factory.mktemp("democtx")
    sets = []
    real = ppb.collect_demos

    def spy(*a, **k):
        sets.append(real(*a, **k))
        return sets[-1]

    ppb.collect_demos = spy
    try:
        res = api.plan_demo("drawer-varied", overrides=OVERRIDES, out=root / "plan", export=root / "demos.csv")
    finally:
        ppb.collect_demos = real
    (planner,) = sets
    assert res.exported == planner.demos
    return root / "demos.csv", planner


def test_an_exported_varied_demo_file_carries_each_scene(exported):
    path, planner = exported
    assert len(planner.demos) == M and planner.report["kept"] == list(range(M))
    header = path.read_text().splitlines()[0].split(",")
    assert header[-3:] == ["object_position.x", "object_position.y", "object_yaw"]
    back = read_demos(path, TASK)
    assert [d.report["context"] for d in back] == [d.report["context"] for d in planner.demos]
    assert [d.report["context"] for d in back] == ppb.training_contexts(TASK)
    assert [d.report["context_index"] for d in back] == list(range(M))


def test_recorded_demos_execute_in_their_scenes_and_fit_the_planner_arms_map(exported, tmp_path):
    """Executed each in its scene: the same state-action pairs and progress as the planner's
    execution; the contextual DMP fitted to them is the planner arm's (the map's weights to 1e-9,
    in fact exactly); the report says each execution's scene, and in_context selects a scene."""
    path, planner = exported
    rec = recorded_demos(TASK, read_demos(path, TASK), log=QUIET)
    assert np.array_equal(rec.obs, planner.obs) and np.array_equal(rec.actions, planner.actions)
    assert np.array_equal(rec.episode, planner.episode)
    assert [e["context_index"] for e in rec.report["executed"]] == list(range(M))
    assert rec.report["contexts"] == planner.report["contexts"]
    got = [e["executed_progress"] for e in rec.report["executed"]]
    assert got == [e["executed_progress"] for e in planner.report["executed"]]
    assert min(got) >= 0.9  # each opened the drawer of its own scene
    one = rec.in_context(1)
    assert [d.report["context_index"] for d in one.demos] == [1] and one.report["kept"] == [1]
    assert [e["demo"] for e in one.report["executed"]] == [1] and len(one.obs) == TASK.n_steps

    maps = {}
    for init, demos in (("planner", planner), ("demo", rec)):
        with PlanbootEnv(TASK) as env:
            learner = ContextualDMPLearner(TASK, env)
            learner.init_policy(init, demos, 0)
            maps[init] = (learner.search.map, learner.dmp.get_params())
    (a, a0), (b, b0) = maps["planner"], maps["demo"]
    np.testing.assert_allclose(b.weights, a.weights, rtol=0, atol=1e-9)
    assert np.array_equal(b.center, a.center) and np.array_equal(b.scale, a.scale) and np.array_equal(a0, b0)
    assert np.abs(a.weights[:, 1:]).max() > 1.0  # not the trivial map: the scenes' fits differ

    # the same file without its context columns: every demo is of the task file's scene (as before)
    flat = write_demo_file(tmp_path / "flat.csv", read_demos(path, TASK))
    nominal = variation.nominal(TASK.variation, TASK)
    plain = read_demo_file(flat, TASK)
    assert [d.report["context"] for d in plain] == [nominal] * M
    rec0 = recorded_demos(TASK, plain, log=QUIET)
    assert rec0.report["contexts"] == [nominal]
    assert [e["context_index"] for e in rec0.report["executed"]] == [0] * M
    n = TASK.n_steps
    assert np.array_equal(rec0.obs[:n], planner.obs[:n])  # scene 0 is the nominal one
    assert not np.allclose(rec0.obs[n : 2 * n], planner.obs[n : 2 * n])  # scene 1 executed in scene 0


def test_init_demo_file_of_a_varied_task_reproduces_the_planner_arm(exported, tmp_path):
    """``--init planner,demo:FILE`` on drawer-varied: the demo arm, fitted to the exported file,
    has the planner arm's rows and checkpoints (common random numbers: they differ only in where
    the demonstrations came from)."""
    path, _ = exported
    exp = make_experiment(TASK, ["planner", f"demo:{path}"], seeds=1, iterations=1, rollouts=3)
    run_experiment(exp, tmp_path / "run", workers=1, log=QUIET)
    rows = {(r["init"], r["iteration"]): r for r in RunStore(tmp_path / "run").rows()}
    for it in (0, 1):
        a, b = dict(rows[("planner", it)]), dict(rows[("demo", it)])
        assert a.pop("init") == "planner" and b.pop("init") == "demo"
        assert a == b
    assert rows[("demo", 0)]["success"] > 0  # measured: 1 of the 2 curve scenes (normalised return 0.51)
    for it in (0, 1):
        ca = np.load(tmp_path / "run" / "checkpoints" / "planner_seed0" / f"iter_{it:04d}.npz")
        cb = np.load(tmp_path / "run" / "checkpoints" / "demo_seed0" / f"iter_{it:04d}.npz")
        assert "context_weights" in ca.files
        for k in ca.files:
            if ca[k].dtype.kind == "f":
                np.testing.assert_allclose(cb[k], ca[k], rtol=0, atol=1e-9, err_msg=k)

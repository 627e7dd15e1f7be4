"""Noise on the planner's estimated kinematic model: the documented size of each error, seeded,
and the simulator untouched."""

import dataclasses

import numpy as np
import pytest

from planboot._bullet import pybullet as pb
from planboot.experiments.rollouts import replay_demo
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.demos import initial_mp_demo
from planboot.planning.scene import PlanningScene
from planboot.sim.bullet import World
from planboot.tasks.spec import NoiseSpec, load_task


@pytest.fixture(scope="module")
def task():
    return load_task("drawer")


def _noisy(task, **kw):
    return dataclasses.replace(task, noise=NoiseSpec(**kw))


def test_no_noise_is_the_truth_and_the_default(task):
    assert task.noise == NoiseSpec()
    a, b = ObjectModel.from_task(task), ObjectModel.estimated(task)
    for f in ("axis", "T_world_joint", "T_joint_grasp"):
        assert np.array_equal(getattr(a, f), getattr(b, f))
    assert (a.lower, a.upper, a.start, a.goal) == (b.lower, b.upper, b.start, b.goal)


def test_each_error_has_its_documented_size(task):
    truth = ObjectModel.from_task(task)
    rng = np.random.default_rng(0)
    n, s = 3000, 0.02
    models = [truth.perturbed(rng, axis_std=s, origin_std=s, grasp_std=s, limits_std=s) for _ in range(n)]
    origin = np.array([m.T_world_joint[:3, 3] - truth.T_world_joint[:3, 3] for m in models])
    grasp = np.array([m.T_joint_grasp[:3, 3] - truth.T_joint_grasp[:3, 3] for m in models])
    angle = np.array([np.arccos(np.clip(m.axis @ truth.axis, -1, 1)) for m in models])
    lower = np.array([m.lower - truth.lower for m in models])
    for x in (origin.ravel(), grasp.ravel(), lower):
        assert x.std() == pytest.approx(s, rel=0.06) and abs(x.mean()) < 3 * s / np.sqrt(len(x)) + 1e-4
    # the rotation vector's component along the axis does not move it: RMS angle is s·√2
    assert np.sqrt(np.mean(angle**2)) == pytest.approx(s * np.sqrt(2), rel=0.06)
    assert all(np.linalg.norm(m.axis) == pytest.approx(1.0, abs=1e-12) for m in models[:50])
    # start and goal stay inside the limits the planner believes
    assert all(m.lower <= m.start <= m.upper and m.lower <= m.goal <= m.upper for m in models)


def test_noise_is_seeded_and_each_term_keeps_its_draw(task):
    a = ObjectModel.estimated(_noisy(task, origin_std=0.01, seed=3))
    b = ObjectModel.estimated(_noisy(task, origin_std=0.01, seed=3))
    c = ObjectModel.estimated(_noisy(task, origin_std=0.01, seed=4))
    assert np.array_equal(a.T_world_joint, b.T_world_joint) and not np.array_equal(a.T_world_joint, c.T_world_joint)
    # adding grasp noise leaves the origin's draw where it was
    d = ObjectModel.estimated(_noisy(task, origin_std=0.01, grasp_std=0.01, seed=3))
    assert np.array_equal(a.T_world_joint, d.T_world_joint) and not np.array_equal(a.T_joint_grasp, d.T_joint_grasp)


def test_planner_plans_on_the_estimate_and_the_simulator_keeps_the_truth(task):
    noisy = _noisy(task, origin_std=0.01, seed=1)
    est = ObjectModel.estimated(noisy)
    offset = est.T_world_joint[:3, 3] - ObjectModel.from_task(task).T_world_joint[:3, 3]
    demo, clean = initial_mp_demo(noisy), initial_mp_demo(task)
    # the planned grasp path is shifted by exactly the origin error (a pure translation of the model)
    got = np.subtract(
        demo.report["stages"]["grasp_path"]["start_position"], clean.report["stages"]["grasp_path"]["start_position"]
    )
    np.testing.assert_allclose(got, offset, atol=1e-12)
    assert np.linalg.norm(offset) > 0.005
    # the planner's collision scene puts the handle where the estimate says; the simulator does not
    with PlanningScene(noisy, est) as scene, World(noisy) as world:
        got_scene = np.asarray(
            pb.getLinkState(
                scene.object, world.grasp_link, computeForwardKinematics=True, physicsClientId=scene.client
            )[4]
        )
        truth = world.link_pose(world.object, world.grasp_link)[0]
        np.testing.assert_allclose(got_scene - truth, offset, atol=1e-6)
        np.testing.assert_allclose(truth, ObjectModel.from_task(task).fk(task.object.start)[0][0], atol=1e-5)
    # executed in the true simulator, the hook's slack absorbs a 1 cm error: it still opens the drawer
    r_noisy, r_clean = replay_demo(noisy, demo), replay_demo(task, clean)
    assert r_clean["fraction_of_goal"] > 0.9 and r_noisy["fraction_of_goal"] > 0.5


def test_negative_noise_is_refused(tmp_path):
    from planboot.errors import TaskError
    from planboot.tasks.spec import TASK_DIR

    text = (TASK_DIR / "drawer.toml").read_text().replace('"assets/', f'"{(TASK_DIR / "assets").as_posix()}/')
    (tmp_path / "t.toml").write_text(text + "\n[noise]\norigin_std = -0.01\n")
    with pytest.raises(TaskError, match="noise.origin_std"):
        load_task(tmp_path / "t.toml")

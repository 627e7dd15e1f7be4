"""A varied task's env (sim.env): a context given at reset really moves the object in both engines
(the grasp link's world pose, read from the engine), its features end every observation, and the
gymnasium env draws its contexts from ``reset(seed=)`` reproducibly."""

from __future__ import annotations

import math

import numpy as np
import pytest

import planboot.sim.mujoco  # noqa: F401  (imports mujoco with its headless GL back end)
from planboot._bullet import pybullet as p
from planboot.sim.env import PlanbootEnv, StandardEnv
from planboot.tasks import variation
from planboot.tasks.spec import load_task, with_engine

pytest.importorskip("mujoco")

CTX = {"object_position": [-0.05, 0.08, 0.0], "object_yaw": 0.3}


def grasp_position(e) -> np.ndarray:
    """World position of the object's grasp link's frame, from the engine (as tests/sim/test_place.py)."""
    t = e.task
    if t.sim.engine == "bullet":
        s = p.getLinkState(e.object, e.grasp_link, computeForwardKinematics=True, physicsClientId=e.client)
        return np.array(s[0])
    return np.array(e.data.xpos[e.model.body("object/" + t.object.grasp_link).id])


def expected(task, before: np.ndarray, ctx) -> np.ndarray:
    """Where a point at ``before`` goes when the scene turns by the yaw about the object's base and moves."""
    base = np.asarray(task.object.base_position, dtype=float)
    r = before - base
    c, s = math.cos(ctx["object_yaw"]), math.sin(ctx["object_yaw"])
    return base + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]]) + np.asarray(ctx["object_position"])


@pytest.mark.parametrize("engine", ["bullet", "mujoco"])
def test_reset_with_a_context_moves_the_grasp_link_and_observes_the_features(engine):
    task = with_engine(load_task("drawer-varied"), engine)
    with PlanbootEnv(task) as env:
        assert env.n_context == 3 and env.observation_space.shape == (7 + 1 + 3,)
        obs, _ = env.reset()
        before = grasp_position(env.engine)
        np.testing.assert_array_equal(obs[-3:], [0.0, 0.0, 0.0])  # the nominal scene
        obs, _ = env.reset(options={"context": CTX})
        after = grasp_position(env.engine)
        np.testing.assert_allclose(after, expected(task, before, CTX), rtol=0, atol=1e-6)
        assert np.linalg.norm(after - before) > 0.06  # it moved (0.069 m: the offset and the turn)
        np.testing.assert_array_equal(obs[-3:], [-0.05, 0.08, 0.3])
        assert env.context == CTX and env.scene == variation.task_at(task, CTX)
        obs2, _, _, _, _ = env.step(np.zeros(7))
        np.testing.assert_array_equal(obs2[-3:], [-0.05, 0.08, 0.3])  # every step's observation ends with them
        assert obs2[7] == pytest.approx(0.0, abs=1e-6)  # the drawer starts closed in the moved scene too
        # and back to the nominal scene
        env.reset()
        np.testing.assert_allclose(grasp_position(env.engine), before, rtol=0, atol=1e-9)


def test_the_gym_env_draws_contexts_at_reset_seed_reproducibly():
    task = load_task("drawer-varied")

    def sequence(seed):
        env = StandardEnv(PlanbootEnv(task))
        try:
            out = []
            obs, info = env.reset(seed=seed)
            out.append((info["context"], obs[-3:].copy()))
            for _ in range(2):
                obs, info = env.reset()
                out.append((info["context"], obs[-3:].copy()))
            return out
        finally:
            env.close()

    a, b, c = sequence(5), sequence(5), sequence(6)
    assert [x[0] for x in a] == [x[0] for x in b]
    assert [x[0] for x in a] != [x[0] for x in c]
    assert len({str(x[0]) for x in a}) == 3  # a fresh scene every episode
    for ctx, feats in a:
        assert variation.in_range(task.variation, ctx)
        # the float32 observation ends with the context's features
        np.testing.assert_allclose(feats, variation.features(task.variation, ctx).astype(np.float32), rtol=0, atol=0)
    # an explicit context is the one used
    env = StandardEnv(PlanbootEnv(task))
    try:
        _, info = env.reset(seed=5, options={"context": CTX})
        assert info["context"] == CTX
    finally:
        env.close()

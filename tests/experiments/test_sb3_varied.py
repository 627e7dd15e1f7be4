"""The SB3 arms on a varied task (issue 34): the scene observed, rows on the curve scenes, the budget
grid of the planner arm's count, and a resumed run equal to an uninterrupted one."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from planboot.experiments import sb3 as sb3mod  # noqa: E402
from planboot.experiments.ppb import curve_contexts  # noqa: E402
from planboot.experiments.runner import make_experiment, run_experiment  # noqa: E402
from planboot.experiments.store import RunStore  # noqa: E402
from planboot.sim.env import PlanbootEnv  # noqa: E402
from planboot.tasks import variation  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402

QUIET = dict(log=lambda *a: None)
# two curve scenes a row (default 5): a smaller run, the same mechanics
SMALL = ["variation.curve_contexts=2"]


def _sorted(rows):
    return sorted(rows, key=lambda r: (r["init"], r["seed"], r["iteration"]))


def test_budget_grid_counts_the_planner_arms_episodes_on_a_varied_task():
    task = load_task("drawer-varied", SMALL)  # 300 steps an episode, 1 demo in each of 8 scenes, 10 rollouts
    with PlanbootEnv(task) as env:
        ppo, sac = (sb3mod.SB3Learner(task, env, i) for i in ("ppo", "sac"))
        for learner in (ppo, sac):
            learner._boot = learner.bootstrap_episodes(None)
    # B = 8 demos planned (one per training scene), V = 2 evaluation episodes a row (run_ppb's count)
    assert sac.bootstrap_episodes(None) == task.demos.n * task.demos.contexts == 8
    assert sac.evaluations_per_row == len(curve_contexts(task)) == 2
    # E(i) = 8 + 12 i + 2 episodes of 300 steps
    assert [sac.budget(i) for i in range(3)] == [3000, 6600, 10200]
    assert [ppo.budget(i) for i in range(3)] == [2100, 6300, 8400]  # whole rollouts of 2100 within it


def test_the_policy_trains_on_the_features_of_the_drawn_scenes_and_rows_use_the_curve_scenes():
    task = load_task("drawer-varied", SMALL)
    hp = {**sb3mod.hyperparameters(task, "sac"), "learning_starts": 100_000, "buffer_size": 20_000}
    with PlanbootEnv(task) as env:
        learner = sb3mod.SB3Learner(task, env, "sac", hp)
        learner.init_policy("sac", None, seed=3)
        learner.update(3, "sac", 0)  # trains to row 1's budget: 22 episodes of random actions
        rb, t = learner.model.replay_buffer, task.n_steps
        n_eps = learner.model.num_timesteps // t
        assert n_eps == 22 and rb.pos == n_eps * t
        # the scenes drawn: the training env's np_random, seeded at SB3's first reset from the arm's
        # seed (itself from the run seed), one scene per episode
        rng = np.random.default_rng(learner.model.seed)
        drawn = [variation.draw(task.variation, rng) for _ in range(n_eps)]
        k = len(variation.features(task.variation, drawn[0]))
        feats = rb.observations[: n_eps * t, 0, -k:].reshape(n_eps, t, k)
        for e, ctx in enumerate(drawn):
            want = np.asarray(variation.features(task.variation, ctx), dtype=np.float32)
            assert np.array_equal(feats[e], np.broadcast_to(want, (t, k))), e
        assert len({tuple(f[0]) for f in feats}) == n_eps  # a new scene every episode
        # the next episode's scene (under way) and the generator are in the checkpoint
        ckpt = learner.state_dict()
        under_way = json.loads(json.dumps(variation.draw(task.variation, rng)))
        assert sb3mod._unjson(ckpt["train_env"])["context"] == under_way

        # a row: one deterministic episode in each curve scene, in the evaluation env
        curve = curve_contexts(task)
        scenes = []
        ev = learner.evaluate(on_step=lambda i: scenes.append(env.context) if i == 0 else None, contexts=curve)
        assert scenes == curve and len(ev.returns) == len(ev.success) == len(ev.object_final) == 2
        assert learner.model.num_timesteps == n_eps * t  # evaluation never trains

        # resumed from the checkpoint: the episode under way restored in its scene (SB3's last
        # observation is checked against the env's reset), and the generator of the next scenes
        with PlanbootEnv(task) as env2:
            resumed = sb3mod.SB3Learner(task, env2, "sac", hp)
            resumed.init_policy("sac", None, seed=3)
            resumed.load_state_dict(ckpt)
            env_a, env_b = learner.training_env(), resumed.training_env()
            assert env_b.env.context == env_a.env.context == under_way
            assert env_b.np_random.bit_generator.state == env_a.np_random.bit_generator.state
            assert np.array_equal(resumed.model._last_obs, learner.model._last_obs)
            nxt = [variation.draw(task.variation, e.np_random) for e in (env_a, env_b)]
            assert nxt[0] == nxt[1] == variation.draw(task.variation, rng)


@pytest.mark.slow
def test_a_resumed_varied_ppo_run_equals_an_uninterrupted_one(tmp_path):
    task = load_task("drawer-varied", SMALL)
    exp = make_experiment(task, ["ppo"], seeds=1, iterations=2, rollouts=2, overrides=SMALL)
    full = tmp_path / "full"
    res = run_experiment(exp, full, **QUIET)
    assert res["failures"] == []
    rows = _sorted(RunStore(full).rows())
    # the planner arm's episodes: 8 demos, then 2 rollouts + 2 curve scenes per update
    assert [r["episodes"] for r in rows] == [10, 14, 18]
    assert all(0.0 <= r["success"] <= 1.0 and np.isfinite(r["normalized_return"]) for r in rows)
    ups = RunStore(full).updates("ppo", 0)
    assert [u["timesteps"] for u in ups] == [4200, 4200]  # whole rollouts of 2100 within 14 x 300, 18 x 300

    # killed after iteration 0's row (its checkpoint: mid-training, an episode in a drawn scene under way)
    part = tmp_path / "part"
    shutil.copytree(full, part)
    store = RunStore(part)
    lines = store.results.read_text().splitlines(keepends=True)
    store.results.write_text("".join([lines[0]] + [ln for ln in lines[1:] if ln.split(",")[3] == "0"]))
    for ckpt in (part / "checkpoints").rglob("*.npz"):
        if ckpt.name != "iter_0000.npz":
            ckpt.unlink()
    run_experiment(make_experiment(task, ["ppo"], seeds=1, iterations=2, rollouts=2, overrides=SMALL), part, **QUIET)
    assert store.results.read_text() == (full / "results.csv").read_text()
    assert store.updates("ppo", 0) == ups

"""The rollout actor (GaussianMLP.rollout_actor): bit for bit the module's forward pass, and never
acting with parameters older than the policy's.

Bit-identity is asserted with array_equal, not a tolerance: the experiments' rows are compared
digit for digit with stored ones (tests/sim/test_reference_rows.py), and one different last bit in
one action changes every digit after a few hundred steps of contact dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from planboot.experiments.learners import MLPLearner
from planboot.experiments.rollouts import EXPLORATION, generator
from planboot.policies.mlp import GaussianMLP, RolloutActor, behaviour_clone
from planboot.search.npg import NPG, NPGConfig


def tg(seed):
    return torch.Generator().manual_seed(seed)


def trained_like(obs_dim=8, act_dim=7, hidden=(32, 32), seed=0, log_std=None):
    """A policy with weights, biases and normalisation away from their initial values."""
    pol = GaussianMLP(obs_dim, act_dim, hidden, init_log_std=-0.7, generator=tg(seed))
    rng = np.random.default_rng(seed + 100)
    flat = rng.normal(size=pol.n_params) * 0.5
    flat[-act_dim:] = rng.uniform(-3.5, 0.5, act_dim) if log_std is None else log_std  # some below the floor
    pol.set_flat_params(flat)
    pol.set_normalization(
        rng.normal(size=obs_dim),
        rng.uniform(0.1, 3.0, obs_dim),
        rng.normal(size=act_dim),
        rng.uniform(0.1, 3.0, act_dim),
    )
    return pol


def observations(obs_dim, n=500, seed=1):
    """Observations of several scales (tanh saturated and not), one at a time."""
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, obs_dim)) * rng.choice([0.01, 1.0, 10.0], size=(n, 1))


def torch_mean(pol, obs):
    """The module's own forward pass of one observation (what sample() ran before the actor)."""
    with torch.no_grad():
        return pol(obs)[0].numpy()[0].copy()


def torch_sample(pol, obs, rng):
    """sample() of one observation as it was before the actor: torch forward, numpy noise."""
    with torch.no_grad():
        mean, log_std = pol(obs)
    m = mean.numpy()
    return (m + np.exp(log_std.numpy()) * rng.standard_normal(m.shape))[0]


@pytest.mark.parametrize(
    "obs_dim,act_dim,hidden", [(8, 7, (32, 32)), (4, 2, (16,)), (11, 3, (64, 64, 64)), (1, 1, (5, 6))]
)
def test_actor_mean_and_sample_are_the_forward_pass_bit_for_bit(obs_dim, act_dim, hidden):
    pol = trained_like(obs_dim, act_dim, hidden)
    actor = pol.rollout_actor()
    assert isinstance(actor, RolloutActor)
    rng_a, rng_t = np.random.default_rng(7), np.random.default_rng(7)
    for o in observations(obs_dim):
        assert np.array_equal(actor.mean_action(o), torch_mean(pol, o))
        assert np.array_equal(pol.mean_action(o), torch_mean(pol, o))
        a = actor.sample(o, rng_a)
        assert a.shape == (act_dim,) and a.dtype == np.float64
        assert np.array_equal(a, torch_sample(pol, o, rng_t))
    # the noise came from the same stream, consumed as far
    assert rng_a.bit_generator.state == rng_t.bit_generator.state


def test_actor_accepts_what_forward_accepts_and_returns_new_arrays():
    pol = trained_like()
    actor = pol.rollout_actor()
    o = observations(8, n=1)[0]
    a1 = actor.mean_action(o)
    a2 = actor.mean_action(o)
    assert a1 is not a2 and np.array_equal(a1, a2)  # a caller may keep (or write into) what it got
    a1[:] = 0.0
    assert np.array_equal(actor.mean_action(o), a2)
    assert np.array_equal(actor.mean_action(o.astype(np.float32)), torch_mean(pol, o.astype(np.float32)))
    assert np.array_equal(actor.mean_action(list(o)), a2)
    with pytest.raises(ValueError):
        actor.mean_action(np.zeros(7))
    with pytest.raises(ValueError):
        actor.mean_action(np.zeros((2, 8)))


def test_batches_still_go_through_the_module():
    pol = trained_like()
    obs = observations(8, n=20)
    with torch.no_grad():
        np.testing.assert_array_equal(pol.mean_action(obs), pol(obs)[0].numpy())
    assert pol.sample(obs, np.random.default_rng(0)).shape == (20, 7)


# ------------------------------------------------------------------------------ cache invalidation


def assert_acts_like(actor, pol, seed=3):
    for o in observations(pol.obs_dim, n=50, seed=seed):
        assert np.array_equal(actor.mean_action(o), torch_mean(pol, o))
    rng_a, rng_t = np.random.default_rng(seed), np.random.default_rng(seed)
    o = observations(pol.obs_dim, n=1, seed=seed)[0]
    assert np.array_equal(actor.sample(o, rng_a), torch_sample(pol, o, rng_t))


def acts_differently(actor, pol):
    o = observations(pol.obs_dim, n=1, seed=9)[0]
    rng_a, rng_t = np.random.default_rng(0), np.random.default_rng(0)
    return not np.array_equal(actor.sample(o, rng_a), torch_sample(pol, o, rng_t))


def test_actor_is_cached_while_nothing_changes():
    pol = trained_like()
    a = pol.rollout_actor()
    assert pol.rollout_actor() is a
    o = observations(8, n=1)[0]
    pol.mean_action(o), pol.sample(o, np.random.default_rng(0)), torch_mean(pol, o), pol.get_flat_params()
    assert pol.rollout_actor() is a  # reading the parameters changes nothing


CHANGES = {
    "set_flat_params": lambda pol: pol.set_flat_params(pol.get_flat_params() * 1.1),
    "one weight in place": lambda pol: torch.no_grad()(lambda: pol.weights[1].add_(1e-9))(),
    "one bias in place": lambda pol: torch.no_grad()(lambda: pol.biases[2].mul_(1.5))(),
    "log_std only": lambda pol: torch.no_grad()(lambda: pol.log_std.fill_(0.25))(),
    "project_log_std": lambda pol: pol.project_log_std(0.4),
    "set_normalization": lambda pol: pol.set_normalization(np.ones(8), np.full(8, 2.0), np.ones(7), np.full(7, 0.5)),
    "load_state_dict": lambda pol: pol.load_state_dict(trained_like(seed=5).state_dict()),
    "a new parameter object": lambda pol: setattr(pol, "log_std", torch.nn.Parameter(pol.log_std.detach() + 0.3)),
    "a .data swap": lambda pol: setattr(pol.weights[0], "data", pol.weights[0].detach() * 0.5),
    "an optimiser step": lambda pol: adam_step(pol),
}


def adam_step(pol):
    opt = torch.optim.Adam(pol.parameters(), lr=1e-2)
    loss = pol.log_prob(observations(8, n=10), np.zeros((10, 7))).mean()
    loss.backward()
    opt.step()


@pytest.mark.parametrize("change", list(CHANGES))
def test_a_change_of_the_parameters_makes_a_new_actor(change):
    pol = trained_like()
    old = pol.rollout_actor()
    CHANGES[change](pol)
    new = pol.rollout_actor()
    assert new is not old
    assert_acts_like(new, pol)
    o = observations(8, n=1)[0]
    assert np.array_equal(pol.mean_action(o), torch_mean(pol, o))
    assert acts_differently(old, pol)  # the change mattered, and the old actor is the old policy
    assert pol.rollout_actor() is new


def test_invalidate_after_a_change_through_data():
    """An in-place change through ``.data`` bypasses torch's version counter: the documented
    remedy is invalidate_rollout_actor()."""
    pol = trained_like()
    old = pol.rollout_actor()
    pol.biases[0].data.add_(0.5)
    pol.invalidate_rollout_actor()
    new = pol.rollout_actor()
    assert new is not old
    assert_acts_like(new, pol)


def test_behaviour_cloning_and_npg_updates_reach_the_actor():
    rng = np.random.default_rng(0)
    pol = GaussianMLP(8, 7, (32, 32), generator=tg(0))
    before = pol.rollout_actor()
    obs, acts = rng.normal(size=(300, 8)), rng.normal(size=(300, 7))
    behaviour_clone(pol, obs, acts, epochs=2, generator=tg(1))
    cloned = pol.rollout_actor()
    assert cloned is not before
    assert_acts_like(cloned, pol)
    npg = NPG(pol, NPGConfig(value_hidden=(16,), value_epochs=1), value_generator=tg(2))
    paths = []
    for _ in range(4):
        o = rng.normal(size=(30, 8))
        a = np.array([cloned.sample(x, rng) for x in o])
        paths.append({"observations": o, "actions": a, "rewards": -np.sum(a * a, axis=1)})
    stats = npg.update(paths)
    assert not stats["skipped"]
    stepped = pol.rollout_actor()
    assert stepped is not cloned
    assert_acts_like(stepped, pol)
    assert acts_differently(cloned, pol)
    # a checkpoint restored into the search reaches the actor too
    sd = npg.state_dict()
    npg.update(paths)
    moved = pol.rollout_actor()
    npg.load_state_dict(sd)
    restored = pol.rollout_actor()
    assert restored is not moved
    assert_acts_like(restored, pol)
    assert np.array_equal(restored.mean_action(obs[0]), stepped.mean_action(obs[0]))


# ---------------------------------------------------------------- the learner's rollouts, end to end


class LinearEnv:
    """A tiny deterministic stand-in for PlanbootEnv: s' = s + 0.01 [a, mean(a)], reward -|a|^2."""

    n_joints = 7
    max_steps = 12
    idle_reward = -1.0
    limiter = None

    class engine:
        @staticmethod
        def object_left_rest():
            return None

    def __init__(self):
        self.sent = []

    def reset(self, options=None):
        self.s = np.linspace(-0.5, 0.5, 8)
        return self.s.copy(), {}

    def step(self, a):
        a = np.asarray(a, dtype=float)
        self.sent.append(a.copy())
        self.s = self.s + 0.01 * np.r_[a, a.mean()]
        return self.s.copy(), float(-a @ a), False, False, {}


def test_each_update_rolls_out_the_policy_the_previous_update_left():
    """MLPLearner.update: every action of update k+1 is what the module's forward pass gives with
    the parameters after update k, with the exploration noise of update k+1's generator."""
    env = LinearEnv()
    learner = MLPLearner.__new__(MLPLearner)
    learner.env, learner.rollouts_per_update = env, 3
    learner.policy = trained_like(log_std=np.full(7, -1.0))
    learner.search = NPG(learner.policy, NPGConfig(value_hidden=(8,), value_epochs=1), value_generator=tg(0))
    for it in range(3):
        ref = GaussianMLP(8, 7, (32, 32), generator=tg(0))
        ref.load_state_dict(learner.policy.state_dict())  # the parameters this update must act with
        env.sent.clear()
        stats = learner.update(0, "planner", it)
        assert not stats["skipped"]
        rng = generator(0, "planner", EXPLORATION, it)
        sent = iter(env.sent)
        for _ in range(learner.rollouts_per_update):
            obs, _ = env.reset()
            for _ in range(env.max_steps):
                a = next(sent)
                assert np.array_equal(a, torch_sample(ref, obs, rng))
                obs = obs + 0.01 * np.r_[a, a.mean()]
        assert not torch.equal(ref.get_flat_params(), learner.policy.get_flat_params())  # it did move
    # evaluate() acts with the mean of the latest parameters
    env.sent.clear()
    learner.evaluate()
    obs, _ = env.reset()
    assert np.array_equal(env.sent[0], torch_mean(learner.policy, obs))


def test_copies_and_pickles_act_like_the_original():
    """A deep copy or pickle of the policy (its cache is dropped) or of an actor (its numpy views of
    the buffers are rebuilt, not copied into arrays of their own) acts like the original."""
    import copy
    import pickle

    pol = trained_like()
    actor = pol.rollout_actor()
    for clone in (copy.deepcopy(pol), pickle.loads(pickle.dumps(pol))):
        assert clone.__dict__["_actor"] is None
        assert_acts_like(clone.rollout_actor(), pol)
        assert_acts_like(clone.rollout_actor(), clone)
    for twin in (copy.deepcopy(actor), pickle.loads(pickle.dumps(actor))):
        assert_acts_like(twin, pol)
        assert np.shares_memory(twin._x_np, twin._x.numpy())

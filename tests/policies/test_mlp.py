"""Tests of planboot.policies.mlp (Gaussian MLP policy, behaviour cloning, the std guard)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planboot.errors import ConfigError
from planboot.policies.mlp import DTYPE, GaussianMLP, behaviour_clone, guard_std

OBS, ACT = 4, 2


def tg(seed):
    """A seeded torch.Generator."""
    return torch.Generator().manual_seed(seed)


def make_policy(seed=0, hidden=(16,), **kw):
    return GaussianMLP(OBS, ACT, hidden, generator=tg(seed), **kw)


def linear_expert_demos(n=400, noise=0.05, seed=0):
    """Demo pairs a = K s + c + noise with s ~ N(m, diag(sd^2)) (non-trivial normalisation)."""
    rng = np.random.default_rng(seed)
    K = rng.normal(size=(ACT, OBS))
    scale, shift = np.array([0.5, 2.0, 1.0, 3.0]), np.array([1.0, -2.0, 0.0, 5.0])
    obs = rng.normal(size=(n, OBS)) * scale + shift
    acts = obs @ K.T + np.array([0.3, -0.7]) + noise * rng.normal(size=(n, ACT))
    return obs, acts


# ----------------------------------------------------------------------------------- guard_std


def test_guard_std_replaces_degenerate_entries_only():
    """guard_std: non-finite or < 1e-6 max(1, |m|) entries become 1, the rest are unchanged."""
    std = np.array([0.0, 1e-7, 1e-5, np.nan, np.inf, 2.0, 0.5, 0.5, 1.5])
    mean = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1e6, -1e6, 1e6])
    out = guard_std(std, mean)
    # 0.5 < 1e-6 * 1e6 = 1 is degenerate relative to a mean of 1e6; 1.5 is not
    np.testing.assert_array_equal(out, [1.0, 1.0, 1e-5, 1.0, 1.0, 2.0, 1.0, 1.0, 1.5])
    assert out.dtype == np.float64
    assert np.isnan(std[3]) and std[0] == 0.0  # input not modified
    # a non-finite mean counts as |m| = 0 (absolute threshold 1e-6)
    np.testing.assert_array_equal(guard_std([1e-5, 1e-7], [np.nan, np.inf]), [1e-5, 1.0])
    with pytest.raises(ValueError):
        guard_std(np.ones(3), np.zeros(2))


# ------------------------------------------------------------------------------------ the policy


def test_forward_log_prob_and_distribution_match_the_equations():
    """mean = m_a + c_a f((s - m_s)/c_s), sigma = exp(max(l, l_min)); log_prob is the diagonal
    Gaussian log-density summed over action dimensions."""
    pol = make_policy(3, hidden=(5, 6), min_log_std=-1.5)
    rng = np.random.default_rng(0)
    pol.set_flat_params(rng.normal(size=pol.n_params))  # away from the tiny initial output layer
    with torch.no_grad():
        pol.log_std.copy_(torch.tensor([0.3, -4.0], dtype=DTYPE))  # second entry below the floor
    om, os_ = rng.normal(size=OBS), rng.uniform(0.5, 2, OBS)
    am, as_ = rng.normal(size=ACT), [0.2, 3.0]
    pol.set_normalization(om, os_, am, as_)
    s = rng.normal(size=(7, OBS))
    a = rng.normal(size=(7, ACT))

    W = [w.detach().numpy() for w in pol.weights]
    b = [x.detach().numpy() for x in pol.biases]
    h = (s - om) / os_
    h = np.tanh(h @ W[0].T + b[0])
    h = np.tanh(h @ W[1].T + b[1])
    mu = am + np.asarray(as_) * (h @ W[2].T + b[2])
    ls = np.array([0.3, -1.5])

    mean, log_std = pol(s)
    np.testing.assert_allclose(mean.detach().numpy(), mu, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(log_std.detach().numpy(), np.tile(ls, (7, 1)))
    np.testing.assert_allclose(pol.mean_action(s), mu, rtol=1e-13, atol=1e-13)
    assert pol.mean_action(s[0]).shape == (ACT,)
    lp = -0.5 * ((a - mu) / np.exp(ls)) ** 2 - ls - 0.5 * math.log(2 * math.pi)
    np.testing.assert_allclose(pol.log_prob(s, a).detach().numpy(), lp.sum(axis=1), rtol=1e-12)
    ref = torch.distributions.Normal(torch.as_tensor(mu), torch.as_tensor(np.exp(ls))).log_prob(torch.as_tensor(a))
    np.testing.assert_allclose(pol.log_prob(s, a).detach().numpy(), ref.sum(-1).numpy(), rtol=1e-12)
    scale = pol.distribution(s).scale.detach().numpy()
    np.testing.assert_allclose(scale, np.tile(np.exp(ls), (7, 1)), rtol=1e-15)


def test_flat_params_round_trip_and_refuses_non_finite():
    """get/set_flat_params round-trip in the order W0, b0, ..., log_std; NaN is refused."""
    pol = make_policy(0, hidden=(3,))
    assert pol.n_params == OBS * 3 + 3 + 3 * ACT + ACT + ACT
    flat = torch.arange(pol.n_params, dtype=DTYPE)
    pol.set_flat_params(flat)
    assert torch.equal(pol.get_flat_params(), flat)
    assert torch.equal(pol.weights[0].detach().reshape(-1), flat[: OBS * 3])
    assert torch.equal(pol.log_std.detach(), flat[-ACT:])
    bad = flat.clone()
    bad[5] = float("nan")
    with pytest.raises(ValueError):
        pol.set_flat_params(bad)
    assert torch.equal(pol.get_flat_params(), flat)  # unchanged
    with pytest.raises(ValueError):
        pol.set_flat_params(flat[:-1])


def test_constructor_validation():
    """Bad constructor arguments raise ConfigError (no silent defaults, no global RNG)."""
    g = tg(0)
    for kw in ({"obs_dim": 0}, {"act_dim": 1.5}, {"hidden": (4, 0)}, {"min_log_std": math.inf}):
        args = {"obs_dim": OBS, "act_dim": ACT, "hidden": (4,), "generator": g, **kw}
        with pytest.raises(ConfigError):
            GaussianMLP(**args)
    with pytest.raises(ConfigError):
        GaussianMLP(OBS, ACT, (4,), generator=np.random.default_rng(0))
    # init_log_std below the floor starts at the floor
    p = GaussianMLP(OBS, ACT, (4,), init_log_std=-10.0, min_log_std=-2.0, generator=g)
    np.testing.assert_array_equal(p.log_std.detach().numpy(), [-2.0, -2.0])


# ----------------------------------------------------------------------------- behaviour cloning


def test_bc_mle_lowers_demo_nll():
    """MLE behaviour cloning on linear-expert demos lowers the demo NLL by a wide margin and
    reports nll_before/nll_after consistent with the policy."""
    obs, acts = linear_expert_demos()
    pol = make_policy(0)
    rep = behaviour_clone(pol, obs, acts, epochs=30, lr=1e-2, generator=tg(1))
    # measured: nll_before 7.43 -> nll_after -0.50 (demo seeds 0-4: drops of 6.5 to 32)
    assert rep["nll_after"] < rep["nll_before"] - 2.0, rep
    assert len(rep["losses"]) == 30 and rep["losses"][-1] < rep["losses"][0]
    nll = float(-pol.log_prob(obs, acts).detach().mean())
    assert nll == pytest.approx(rep["nll_after"], rel=1e-12)
    # the normalisation was set from the demonstrations
    np.testing.assert_allclose(pol.obs_mean.numpy(), obs.mean(0), rtol=1e-15)
    np.testing.assert_allclose(pol.obs_std.numpy(), obs.std(0), rtol=1e-15)
    np.testing.assert_allclose(pol.act_mean.numpy(), acts.mean(0), rtol=1e-15)
    np.testing.assert_allclose(pol.act_scale.numpy(), acts.std(0), rtol=1e-15)
    # MLE trains log_std too: it left its initial value 0 (measured [-2.10, -0.52])
    assert np.all(pol.log_std.detach().numpy() < -0.3)


def test_bc_mse_fits_mean_and_sets_log_std_from_action_std():
    """loss="mse" lowers the mean-action MSE; log_std = max(log std(a), min_log_std) per dim
    (a constant action dimension gets the floor) and is not trained."""
    obs, acts = linear_expert_demos()
    acts = np.c_[acts[:, :1], np.full(len(acts), 0.25)]  # second action dimension constant
    ref = make_policy(0)
    ref.set_normalization(obs.mean(0), obs.std(0), acts.mean(0), acts.std(0))
    mse_before = float(np.mean((ref.mean_action(obs) - acts) ** 2))

    pol = make_policy(0)
    rep = behaviour_clone(pol, obs, acts, epochs=30, lr=1e-2, loss="mse", generator=tg(1))
    mse_after = float(np.mean((pol.mean_action(obs) - acts) ** 2))
    # measured: before 0.276 (~ the action variance: the initial mean is ~m_a), after 0.0030
    # (demo seeds 0-4: after/before 0.004-0.011)
    assert mse_after < 0.05 * mse_before, (mse_before, mse_after)
    assert rep["losses"][-1] < 0.1 * rep["losses"][0]
    ls = pol.log_std.detach().numpy()
    assert ls[0] == pytest.approx(math.log(acts[:, 0].std()), rel=1e-14) and ls[0] > -3.0
    assert ls[1] == -3.0
    assert math.isfinite(rep["nll_after"]) and rep["nll_after"] < rep["nll_before"]


def test_bc_mse_floors_log_std_of_small_action_spread():
    """A small but non-zero action std gives log_std = min_log_std, not log(std)."""
    obs, acts = linear_expert_demos(n=50)
    acts = np.c_[acts[:, :1], 1e-3 * acts[:, 1]]  # log std ~ -6.5 < -3
    pol = make_policy(0)
    behaviour_clone(pol, obs, acts, epochs=1, loss="mse", generator=tg(0))
    assert math.log(acts[:, 1].std()) < -5
    assert pol.log_std.detach().numpy()[1] == -3.0
    assert pol.log_std.detach().numpy()[0] == pytest.approx(math.log(acts[:, 0].std()), rel=1e-14)


def test_log_std_never_below_floor_after_mle_on_near_deterministic_demos():
    """MLE on near-deterministic demos wants sigma -> 0: the parameter is projected onto
    log_std >= min_log_std, the clamped log-std and the sample std respect exp(min_log_std)."""
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(200, OBS))
    acts = obs[:, :ACT] * 0.5 + 1e-4 * rng.normal(size=(200, ACT))
    pol = make_policy(0, min_log_std=-2.0)
    behaviour_clone(pol, obs, acts, epochs=40, lr=3e-2, generator=tg(0))
    ls = pol.log_std.detach().numpy()
    assert np.all(ls >= -2.0), ls
    assert np.any(ls == -2.0), ls  # the floor was actually hit (otherwise this test proves nothing)
    assert torch.all(pol.clamped_log_std() >= -2.0)
    # even a parameter written below the floor is clamped in every distribution
    with torch.no_grad():
        pol.log_std.fill_(-7.0)
    np.testing.assert_array_equal(pol.clamped_log_std().detach().numpy(), [-2.0, -2.0])
    scale = pol.distribution(obs[:3]).scale.detach().numpy()
    np.testing.assert_allclose(scale, math.exp(-2.0), rtol=1e-15)
    s = np.repeat(obs[:1], 20000, axis=0)
    noise = pol.sample(s, np.random.default_rng(1)) - pol.mean_action(s)
    # exp(-2) = 0.135; 20000 samples: relative std error of the std ~ 0.5 %
    np.testing.assert_allclose(noise.std(axis=0), math.exp(-2.0), rtol=0.03)
    pol.project_log_std()
    np.testing.assert_array_equal(pol.log_std.detach().numpy(), [-2.0, -2.0])
    pol.project_log_std(-1.0)  # a higher floor is honoured, a lower one is not
    np.testing.assert_array_equal(pol.log_std.detach().numpy(), [-1.0, -1.0])


def test_constant_observation_dimension_is_guarded():
    """A demo observation dimension that never moves gets obs_std 1 (shift only): BC and the
    policy outputs stay finite, and that dimension's value is irrelevant to the demos' fit."""
    obs, acts = linear_expert_demos(n=200)
    obs[:, 2] = 3.7
    assert obs[:, 2].std() < 1e-12
    pol = make_policy(0)
    rep = behaviour_clone(pol, obs, acts, epochs=5, lr=1e-2, generator=tg(0))
    assert pol.obs_std.numpy()[2] == 1.0
    assert pol.obs_mean.numpy()[2] == pytest.approx(3.7, abs=1e-14)
    np.testing.assert_allclose(pol.obs_std.numpy()[[0, 1, 3]], obs[:, [0, 1, 3]].std(0), rtol=1e-15)
    assert all(math.isfinite(x) for x in (rep["nll_before"], rep["nll_after"], *rep["losses"]))
    assert rep["nll_after"] < rep["nll_before"]
    assert bool(torch.isfinite(pol.get_flat_params()).all())
    off = obs.copy()
    off[:, 2] = 3.7 + 1e-3  # a state slightly off the demo value: output moves a little, no blow-up
    m0, m1 = pol.mean_action(obs), pol.mean_action(off)
    assert np.all(np.isfinite(m1)) and np.max(np.abs(m1 - m0)) < 0.1


def test_bc_rejects_bad_arguments():
    """Bad BC arguments raise ConfigError / ValueError before the policy is touched."""
    obs, acts = linear_expert_demos(n=20)
    pol = make_policy(0)
    before = pol.get_flat_params()
    g = tg(0)
    with pytest.raises(ConfigError):
        behaviour_clone(pol, obs, acts, loss="l1", generator=g)
    with pytest.raises(ConfigError):
        behaviour_clone(pol, obs, acts, lr=0.0, generator=g)
    with pytest.raises(ConfigError):
        behaviour_clone(pol, obs, acts, generator=np.random.default_rng(0))
    with pytest.raises(ValueError):
        behaviour_clone(pol, obs, acts[:-1], generator=g)
    bad = obs.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError):
        behaviour_clone(pol, bad, acts, generator=g)
    assert torch.equal(pol.get_flat_params(), before)


# ---------------------------------------------------------------------------------- determinism


def test_construction_and_bc_are_deterministic_and_ignore_the_global_rng():
    """Same generator seeds give bit-identical initial and cloned parameters whatever the global
    torch seed; the global torch and numpy RNG states are left untouched."""
    obs, acts = linear_expert_demos(n=150)

    def run(global_seed, loss):
        torch.manual_seed(global_seed)
        state, np_state = torch.get_rng_state(), np.random.get_state()
        pol = make_policy(7)
        init = pol.get_flat_params()
        rep = behaviour_clone(
            pol,
            obs,
            acts,
            epochs=3,
            batch_size=32,
            lr=1e-2,
            loss=loss,
            generator=tg(11),
        )
        assert torch.equal(torch.get_rng_state(), state)
        assert np.array_equal(np.random.get_state()[1], np_state[1])
        return init, pol.get_flat_params(), rep

    for loss in ("mle", "mse"):
        i1, p1, r1 = run(0, loss)
        i2, p2, r2 = run(12345, loss)
        assert torch.equal(i1, i2)
        assert torch.equal(p1, p2)
        assert r1 == r2
    # a different shuffling seed does change the result (the generator is really used)
    pol = make_policy(7)
    behaviour_clone(pol, obs, acts, epochs=3, batch_size=32, lr=1e-2, generator=tg(12))
    assert not torch.equal(pol.get_flat_params(), p1)
    assert not torch.equal(make_policy(8).get_flat_params(), i1)


def test_sample_uses_only_the_given_numpy_generator():
    """sample(): same np Generator seed -> identical actions, another seed -> different ones;
    noise is mean + std * rng.standard_normal; one observation gives an (act_dim,) action."""
    pol = make_policy(0, init_log_std=-0.5)
    obs = np.random.default_rng(3).normal(size=(5, OBS))
    np_state = np.random.get_state()
    torch.manual_seed(1)
    a1 = pol.sample(obs, np.random.default_rng(42))
    torch.manual_seed(2)
    a2 = pol.sample(obs, np.random.default_rng(42))
    np.testing.assert_array_equal(a1, a2)
    assert not np.array_equal(a1, pol.sample(obs, np.random.default_rng(43)))
    noise = np.random.default_rng(42).standard_normal((5, ACT))
    expected = pol.mean_action(obs) + math.exp(-0.5) * noise
    np.testing.assert_allclose(a1, expected, rtol=0, atol=1e-15)
    assert pol.sample(obs[0], np.random.default_rng(0)).shape == (ACT,)
    assert np.array_equal(np.random.get_state()[1], np_state[1])

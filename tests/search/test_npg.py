"""Tests of planboot.search.npg (natural policy gradient) and planboot.search.dapg (DAPG)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planboot.errors import ConfigError
from planboot.policies.mlp import DTYPE, GaussianMLP, behaviour_clone
from planboot.search.dapg import DAPG, DAPGConfig, demo_weight
from planboot.search.npg import (
    NPG,
    NPGConfig,
    ValueBaseline,
    compute_gae,
    conjugate_gradient,
    discounted_returns,
    fisher_vector_product,
    make_fvp,
    mean_kl,
    policy_dist_params,
    whiten,
)

OBS, ACT = 3, 2


def tg(seed):
    """A seeded torch.Generator."""
    return torch.Generator().manual_seed(seed)


def make_policy(seed=0, hidden=(8,), obs_dim=OBS, act_dim=ACT, **kw):
    return GaussianMLP(obs_dim, act_dim, hidden, generator=tg(seed), **kw)


def small_config(cls=NPGConfig, **kw):
    base = dict(value_hidden=(16,), value_epochs=3, value_batch_size=32)
    base.update(kw)
    return cls(**base)


def synthetic_paths(policy, n_paths=8, T=20, seed=0):
    """Random observations, actions sampled from ``policy`` with a seeded np Generator and the
    reward -||a - (0.5, -0.5)||^2 - 0.1 s_0 (depends on the actions: the policy gradient is
    not zero)."""
    rng = np.random.default_rng(seed)
    target = np.array([0.5, -0.5])[: policy.act_dim]
    paths = []
    for _ in range(n_paths):
        obs = rng.normal(size=(T, policy.obs_dim))
        acts = policy.sample(obs, rng)
        rew = -np.sum((acts - target) ** 2, axis=1) - 0.1 * obs[:, 0]
        tf = np.arange(T) / T
        paths.append({"observations": obs, "actions": acts, "rewards": rew, "t_frac": tf})
    return paths


def batch(paths):
    obs = np.concatenate([p["observations"] for p in paths])
    acts = np.concatenate([p["actions"] for p in paths])
    return obs, acts


def reference_kl(m0, s0, policy, obs):
    """Mean KL(old || new) from torch.distributions (independent of diag_gaussian_kl)."""
    with torch.no_grad():
        new = policy.distribution(obs)
    old = torch.distributions.Normal(m0, s0)
    return float(torch.distributions.kl_divergence(old, new).sum(-1).mean())


# ------------------------------------------------------------------------ returns and advantages


def test_discounted_returns_match_explicit_loop():
    """G_t = sum_l gamma^l r_{t+l} by a direct double loop; gamma = 1 is the reversed cumsum."""
    rng = np.random.default_rng(0)
    r = rng.normal(size=17)
    g = 0.9
    explicit = np.array([sum(g**l * r[t + l] for l in range(17 - t)) for t in range(17)])
    np.testing.assert_allclose(discounted_returns(r, g), explicit, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(discounted_returns(r, 1.0), np.cumsum(r[::-1])[::-1], rtol=1e-12)
    assert discounted_returns(np.array([2.5]), 0.3).tolist() == [2.5]


def test_gae_lambda_one_is_mc_return_minus_baseline_and_lambda_zero_is_td_residual():
    """GAE(lambda=1) = G_t - V_t (bootstrap 0) [+ gamma^(T-t) V_T with a bootstrap value];
    GAE(lambda=0) = r_t + gamma V_{t+1} - V_t; in between, the explicit (gamma lambda)^l sum."""
    rng = np.random.default_rng(1)
    T, gamma = 23, 0.97
    r = rng.normal(size=T)
    v = rng.normal(size=T)
    G = discounted_returns(r, gamma)
    np.testing.assert_allclose(compute_gae(r, v, gamma, 1.0), G - v, rtol=0, atol=1e-12)
    vb = np.r_[v, 1.7]
    boot = gamma ** (T - np.arange(T)) * 1.7
    np.testing.assert_allclose(compute_gae(r, vb, gamma, 1.0), G - v + boot, rtol=0, atol=1e-12)
    td = r + gamma * np.r_[v[1:], 0.0] - v
    np.testing.assert_allclose(compute_gae(r, v, gamma, 0.0), td, rtol=0, atol=1e-15)
    td_b = r + gamma * vb[1:] - vb[:-1]
    np.testing.assert_allclose(compute_gae(r, vb, gamma, 0.0), td_b, rtol=0, atol=1e-15)
    lam = 0.8
    gl = gamma * lam
    explicit = np.array([sum(gl**l * td[t + l] for l in range(T - t)) for t in range(T)])
    np.testing.assert_allclose(compute_gae(r, v, gamma, lam), explicit, rtol=0, atol=1e-12)
    with pytest.raises(ValueError):
        compute_gae(r, np.zeros(T + 2), gamma, lam)


def test_whiten_standardises_and_never_divides_by_zero():
    """whiten: mean 0 and std 1; a constant batch is only centred (zeros, no NaN)."""
    x = np.random.default_rng(2).normal(3.0, 5.0, size=101)
    w = whiten(x)
    assert abs(w.mean()) < 1e-14 and abs(w.std() - 1.0) < 1e-14
    np.testing.assert_allclose(w, (x - x.mean()) / x.std(), rtol=1e-13)
    for c in (np.full(9, 0.1), np.full(9, -1e6), np.array([4.2])):
        out = whiten(c)
        assert np.all(np.isfinite(out))
        np.testing.assert_allclose(out, 0.0, atol=1e-9 * max(1.0, abs(c[0])))
    tiny = 1.0 + 1e-12 * np.arange(5)  # std ~1.4e-12 < eps: centred, not blown up to unit std
    np.testing.assert_allclose(whiten(tiny), tiny - tiny.mean(), rtol=0, atol=0)


# --------------------------------------------------------------------------- conjugate gradient


def spd_matrix(n=20, cond=100.0, seed=0):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(n, n)))
    eig = np.geomspace(1.0, cond, n)
    return (q * eig) @ q.T


def test_conjugate_gradient_solves_spd_system():
    """CG on a 20x20 SPD matrix with condition number 100 reaches relative error < 1e-6; with
    numpy input it calls Avp with numpy arrays and returns numpy."""
    A = spd_matrix()
    assert np.linalg.cond(A) == pytest.approx(100.0, rel=1e-6)
    b = np.random.default_rng(1).normal(size=20)
    x_true = np.linalg.solve(A, b)
    At = torch.as_tensor(A)
    x = conjugate_gradient(lambda v: At @ v, torch.as_tensor(b), iters=100, residual_tol=1e-28)
    assert isinstance(x, torch.Tensor) and x.dtype == DTYPE
    rel = np.linalg.norm(x.numpy() - x_true) / np.linalg.norm(x_true)
    assert rel < 1e-6, rel

    seen = []

    def avp_np(v):
        seen.append(type(v))
        return A @ v

    xn = conjugate_gradient(avp_np, b, iters=100, residual_tol=1e-28)
    assert isinstance(xn, np.ndarray) and xn.dtype == np.float64
    assert seen and all(t is np.ndarray for t in seen)
    assert np.linalg.norm(xn - x_true) / np.linalg.norm(x_true) < 1e-6
    np.testing.assert_allclose(xn, x.numpy(), rtol=0, atol=1e-12)
    # a few iterations are not enough on this matrix (the early-exit check below is meaningful)
    x3 = conjugate_gradient(lambda v: At @ v, torch.as_tensor(b), iters=3)
    assert np.linalg.norm(x3.numpy() - x_true) / np.linalg.norm(x_true) > 1e-3


def test_conjugate_gradient_stops_at_residual_tol():
    """CG stops as soon as r^T r < residual_tol: fewer Avp calls than iters, the returned x has
    ||b - Ax||^2 < tol, and one iteration fewer would not have had; b with b^T b < tol gives 0."""
    A = spd_matrix()
    b = torch.as_tensor(np.random.default_rng(1).normal(size=20))
    At = torch.as_tensor(A)
    calls = []

    def avp(v):
        calls.append(1)
        return At @ v

    tol = 1e-6
    x = conjugate_gradient(avp, b, iters=100, residual_tol=tol)
    n = len(calls)
    assert 0 < n < 100
    assert float(torch.sum((b - At @ x) ** 2)) < tol * (1 + 1e-6)
    x_prev = conjugate_gradient(lambda v: At @ v, b, iters=n - 1, residual_tol=0.0)
    assert float(torch.sum((b - At @ x_prev) ** 2)) >= tol * (1 - 1e-6)
    calls.clear()
    z = conjugate_gradient(avp, 1e-4 * b, iters=10, residual_tol=float(b @ b))
    assert len(calls) == 0 and torch.equal(z, torch.zeros(20, dtype=DTYPE))
    # a matrix that is not positive definite stops at once (curvature check), returning 0
    x_neg = conjugate_gradient(lambda v: -v, b, iters=10)
    assert torch.equal(x_neg, torch.zeros(20, dtype=DTYPE))


# -------------------------------------------------------------------------- Fisher-vector product


def test_fisher_vector_product_matches_autograd_hessian_of_mean_kl():
    """make_fvp / fisher_vector_product with damping 0 equal H v, H the explicit Hessian (by
    torch.autograd.functional.hessian) of the mean KL(pi_old || pi_theta) at theta_old, to 1e-8
    relative; with damping d the result is exactly (H v) + d v."""
    pol = GaussianMLP(3, 2, (4,), generator=tg(0))
    rng = np.random.default_rng(0)
    pol.set_flat_params(0.7 * rng.normal(size=pol.n_params))  # generic point, log_std ~ N(0, .5)
    pol.set_normalization(rng.normal(size=3), [0.5, 1.0, 2.0], rng.normal(size=2), [0.3, 2.0])
    obs = torch.as_tensor(rng.normal(size=(16, 3)))
    m0, s0 = pol.distribution(obs).loc.detach(), pol.distribution(obs).scale.detach()
    name_of = {id(p): n for n, p in pol.named_parameters()}
    order = [name_of[id(p)] for p in pol.trainable_parameters()]  # the flat order
    assert order == ["weights.0", "biases.0", "weights.1", "biases.1", "log_std"]
    shapes = {n: p.shape for n, p in pol.named_parameters()}

    def kl_of_flat(flat):
        params, i = {}, 0
        for n in order:
            k = math.prod(shapes[n])
            params[n] = flat[i : i + k].reshape(shapes[n])
            i += k
        mean, log_std = torch.func.functional_call(pol, params, (obs,))
        new = torch.distributions.Normal(mean, torch.exp(log_std))
        old = torch.distributions.Normal(m0, s0)
        return torch.distributions.kl_divergence(old, new).sum(-1).mean()

    theta = pol.get_flat_params()
    assert float(kl_of_flat(theta)) == pytest.approx(0.0, abs=1e-15)
    H = torch.autograd.functional.hessian(kl_of_flat, theta)
    assert H.shape == (pol.n_params, pol.n_params) == (28, 28)
    assert torch.linalg.eigvalsh(H).min() > -1e-12  # the Fisher matrix is PSD
    fvp0 = make_fvp(pol, obs, damping=0.0)
    fvp_d = make_fvp(pol, obs, damping=0.3)
    for _ in range(4):
        v = torch.as_tensor(rng.normal(size=pol.n_params))
        hv = H @ v
        got = fvp0(v)
        rel = float(torch.linalg.vector_norm(got - hv) / torch.linalg.vector_norm(hv))
        assert rel < 1e-8, rel
        assert torch.equal(fvp_d(v), got + 0.3 * v)
        one_shot = fisher_vector_product(pol, obs, v.numpy(), damping=0.0)
        assert torch.equal(one_shot, got)
    # the closure leaves the policy unchanged
    assert torch.equal(pol.get_flat_params(), theta)


# ------------------------------------------------------------------------------ value baseline


def test_value_baseline_predicts_zero_before_fit_and_fit_lowers_loss():
    """ValueBaseline: zeros before the first fit; a fit on a learnable target (a smooth function
    of state and time) lowers the MSE, and later fits keep lowering it."""
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(400, OBS)) * 3.0 + 10.0
    t = rng.uniform(size=400)
    ret = 50.0 + 20.0 * np.sin(obs[:, 0] - 10.0) - 30.0 * t
    vb = ValueBaseline(OBS, (32,), lr=1e-2, epochs=20, batch_size=32, generator=tg(0))
    np.testing.assert_array_equal(vb.predict(obs, t), np.zeros(400))
    s1 = vb.fit(obs, t, ret)
    assert s1["ok"]
    assert s1["loss_before"] == pytest.approx(np.mean(ret**2), rel=1e-12)
    # better than the best constant (the variance, 283): measured 1504 -> 85 -> 59
    assert s1["loss_after"] < 0.5 * np.var(ret), s1
    s2 = vb.fit(obs, t, ret)
    assert s2["loss_before"] == pytest.approx(s1["loss_after"], rel=1e-12)
    assert s2["loss_after"] < s2["loss_before"]
    # the normalisation is fixed at the first fit
    np.testing.assert_allclose(vb.obs_mean.numpy(), obs.mean(0), rtol=1e-14)
    assert float(vb.ret_mean) == pytest.approx(ret.mean(), rel=1e-14)
    # a constant target on a single trajectory: guarded normalisation, finite predictions
    vc = ValueBaseline(OBS, (8,), generator=tg(1))
    sc = vc.fit(np.ones((5, OBS)), np.zeros(5), np.full(5, 3.0))
    assert sc["ok"] and np.all(np.isfinite(vc.predict(np.ones((5, OBS)), np.zeros(5))))


@pytest.mark.parametrize("weight_decay", [0.0, 1e-3, 0.5])
def test_the_fits_adam_is_torchs_adam_bit_for_bit(weight_decay):
    """npg._Adam (the value fit's optimiser) gives the parameters torch.optim.Adam gives, to the
    last bit, over many steps of a real fit's losses (first steps and late ones: the bias
    corrections change with the step)."""
    from planboot.search.npg import _Adam, _TanhMLP

    ref, ours = _TanhMLP((6, 16, 16, 1), tg(3)), _TanhMLP((6, 16, 16, 1), tg(3))
    torch_opt = torch.optim.Adam(ref.parameters(), lr=3e-3, weight_decay=weight_decay)
    our_opt = _Adam(list(ours.parameters()), lr=3e-3, weight_decay=weight_decay)
    rng = np.random.default_rng(0)
    for k in range(300):
        x = torch.as_tensor(rng.normal(size=(32, 6)), dtype=DTYPE)
        y = torch.as_tensor(np.sin(rng.normal(size=32)) * 5, dtype=DTYPE)
        loss = ((ref(x) - y) ** 2).mean()
        torch_opt.zero_grad(set_to_none=True)
        loss.backward()
        torch_opt.step()
        loss = ((_TanhMLP.run(ours.layers(), x) - y) ** 2).mean()
        our_opt.step(torch.autograd.grad(loss, list(ours.parameters())))
        for a, b in zip(ref.parameters(), ours.parameters()):
            assert torch.equal(a, b), k


def test_value_fit_is_the_module_and_optimiser_loop_bit_for_bit():
    """ValueBaseline.fit: the same weights as the plain loop it replaced (torch.optim.Adam, the
    module's forward, zero_grad / backward / step), and the same generator state after."""
    rng = np.random.default_rng(1)
    obs, t = rng.normal(size=(700, OBS)), rng.uniform(size=700)
    ret = 20.0 * np.sin(obs[:, 0]) - 30.0 * t + rng.normal(size=700)
    vb = ValueBaseline(OBS, (32, 32), epochs=3, batch_size=64, generator=tg(5))
    vb.fit(obs, t, ret)  # the first fit fixes the normalisation; compare the second
    ref = ValueBaseline(OBS, (32, 32), epochs=3, batch_size=64, generator=tg(99))
    ref.load_state_dict(vb.state_dict())
    vb.fit(obs, t, ret)

    feats = ref.features(obs, t)
    target = (torch.as_tensor(ret, dtype=DTYPE) - ref.ret_mean) / ref.ret_std
    opt = torch.optim.Adam(ref.net.parameters(), lr=ref.lr, weight_decay=ref.weight_decay)
    for _ in range(ref.epochs):
        perm = torch.randperm(700, generator=ref.generator)
        for start in range(0, 700, 64):
            idx = perm[start : start + 64]
            diff = ref.net(feats[idx]) - target[idx]
            loss = (diff * diff).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    for a, b in zip(ref.net.parameters(), vb.net.parameters()):
        assert torch.equal(a, b)
    assert torch.equal(ref.generator.get_state(), vb.generator.get_state())


# --------------------------------------------------------------------------------------- config


def test_config_validation():
    """Invalid NPG / DAPG hyper-parameters raise ConfigError naming the field."""
    for kw in (
        {"step_size": -1},
        {"step_size": float("nan")},
        {"gamma": 0.0},
        {"gae_lambda": 1.5},
        {"cg_iters": 0},
        {"cg_iters": 2.0},
        {"cg_damping": -1e-3},
        {"value_hidden": ()},
        {"value_hidden": [64]},
    ):
        with pytest.raises(ConfigError) as err:
            NPGConfig(**kw)
        assert err.value.field == next(iter(kw))
    for kw in ({"weighting": "x"}, {"lam0": -0.1}, {"lam1": 1.5}, {"step_size": 0}):
        with pytest.raises(ConfigError) as err:
            DAPGConfig(**kw)
        assert err.value.field == next(iter(kw))
    with pytest.raises(ConfigError):
        NPG(make_policy(), NPGConfig(), value_generator=None)
    with pytest.raises(ConfigError):
        DAPG(make_policy(), np.zeros((3, OBS)), np.zeros((3, ACT)), NPGConfig(), tg(0))


# ------------------------------------------------------------------------------------------ NPG


@pytest.mark.parametrize("delta", [0.05, 0.01])
def test_npg_step_realises_kl_near_half_delta(delta):
    """After one NPG step the mean KL(old || new) over the batch is within a factor 2 of delta/2
    (the quadratic model is exactly delta/2); stats["kl"] equals an independent recomputation."""
    pol = make_policy(0, hidden=(16,), obs_dim=4)
    paths = synthetic_paths(pol, n_paths=10, T=25, seed=3)
    obs, _ = batch(paths)
    obs_t = torch.as_tensor(obs)
    with torch.no_grad():
        d = pol.distribution(obs_t)
    m0, s0 = d.loc.clone(), d.scale.clone()
    theta_old = pol.get_flat_params()
    old = policy_dist_params(pol, obs_t)
    npg = NPG(pol, small_config(step_size=delta), value_generator=tg(0))
    stats = npg.update(paths)
    assert not stats["skipped"] and stats["reason"] is None
    assert stats["rl_grad_norm"] > 1e-3
    assert stats["alpha"] == pytest.approx(math.sqrt(delta / stats["gFg"]), rel=1e-15)
    kl = reference_kl(m0, s0, pol, obs_t)
    assert stats["kl"] == pytest.approx(kl, rel=1e-10)
    assert float(mean_kl(old, pol, obs_t).detach()) == pytest.approx(kl, rel=1e-10)
    # measured: kl / (delta/2) = 1.17 (delta 0.05) and 1.03 (delta 0.01); other policy / path
    # seeds 1-5: 1.06-1.33 and 1.01-1.11
    assert delta / 4 < kl < delta, kl
    assert stats["surrogate_after"] > stats["surrogate_before"]
    assert not torch.equal(pol.get_flat_params(), theta_old)
    assert npg.n_updates == 1 and npg.baseline.fitted
    assert stats["n_samples"] == 250


def test_npg_update_is_deterministic_and_ignores_global_rng():
    """Same policy / value generator seeds and same paths -> bit-identical parameters over two
    updates, whatever the global torch seed; the global RNG state is not consumed."""

    def run(global_seed):
        torch.manual_seed(global_seed)
        state = torch.get_rng_state()
        pol = make_policy(5)
        npg = NPG(pol, small_config(), value_generator=tg(9))
        paths = synthetic_paths(pol, seed=1)
        s1 = npg.update(paths)
        s2 = npg.update(synthetic_paths(pol, seed=2))
        assert torch.equal(torch.get_rng_state(), state)
        vals = torch.cat([p.detach().reshape(-1) for p in npg.baseline.net.parameters()])
        return pol.get_flat_params(), vals, s1, s2

    p1, v1, a1, b1 = run(0)
    p2, v2, a2, b2 = run(777)
    assert torch.equal(p1, p2) and torch.equal(v1, v2)
    assert a1 == a2 and b1 == b2
    pol = make_policy(5)
    NPG(pol, small_config(), value_generator=tg(9)).update(synthetic_paths(pol, seed=4))
    assert not torch.equal(pol.get_flat_params(), make_policy(5).get_flat_params())


def test_npg_state_dict_round_trip_continues_bit_identically():
    """An NPG restored from state_dict into a fresh NPG (other policy / generator seeds) and
    updated on the same paths gives bit-identical policy and baseline parameters and generator
    state to the original continuing."""
    pol_a = make_policy(1)
    npg_a = NPG(pol_a, small_config(), value_generator=tg(2))
    npg_a.update(synthetic_paths(pol_a, seed=10))  # the baseline is fitted before the snapshot
    sd = npg_a.state_dict()
    assert all(isinstance(v, torch.Tensor) for v in sd.values())

    pol_b = make_policy(99)
    npg_b = NPG(pol_b, small_config(), value_generator=tg(98))
    assert not torch.equal(pol_b.get_flat_params(), pol_a.get_flat_params())
    npg_b.load_state_dict(sd)
    assert npg_b.n_updates == 1 and npg_b.baseline.fitted
    assert torch.equal(pol_b.get_flat_params(), pol_a.get_flat_params())

    for seed in (11, 12):
        paths = synthetic_paths(pol_a, seed=seed)
        sa = npg_a.update(paths)
        sb = npg_b.update(paths)
        assert sa == sb
        assert not sa["skipped"]
    assert torch.equal(pol_a.get_flat_params(), pol_b.get_flat_params())
    for pa, pb in zip(npg_a.baseline.net.parameters(), npg_b.baseline.net.parameters()):
        assert torch.equal(pa, pb)
    assert torch.equal(npg_a.baseline.generator.get_state(), npg_b.baseline.generator.get_state())
    for k, v in npg_a.state_dict().items():
        assert torch.equal(v, npg_b.state_dict()[k]), k


def test_npg_skips_step_on_zero_gradient_and_projects_log_std():
    """Equal rewards and GAE lambda 0 (before any baseline fit: A = r = 1) -> whitened
    advantages 0 -> g = 0: the step is skipped and the policy is unchanged; otherwise log_std is
    projected onto the configured floor."""
    pol = make_policy(0)
    paths = synthetic_paths(pol, seed=0)
    for p in paths:
        p["rewards"] = np.ones_like(p["rewards"])
    theta = pol.get_flat_params()
    cfg = small_config(gae_lambda=0.0)
    stats = NPG(pol, cfg, value_generator=tg(0)).update(paths)
    assert stats["rl_grad_norm"] == 0.0
    assert stats["skipped"] and "not positive" in stats["reason"]
    assert stats["alpha"] == 0.0 and stats["kl"] == 0.0
    assert torch.equal(pol.get_flat_params(), theta)

    def log_std_after_big_step(floor):
        pol = make_policy(0, init_log_std=-0.9)
        cfg = small_config(min_log_std=floor, step_size=2.0)
        NPG(pol, cfg, value_generator=tg(0)).update(synthetic_paths(pol, seed=0))
        return pol.log_std.detach().numpy()

    free = log_std_after_big_step(-3.0)  # measured [-1.52, -1.05]: both below -1
    assert np.all(free < -1.0), free
    np.testing.assert_array_equal(log_std_after_big_step(-1.0), [-1.0, -1.0])


# ----------------------------------------------------------------------------------------- DAPG


def test_demo_weight_formulas():
    """'paper': lam0 lam1^k max(A); 'mjrl': lam0 lam1^k; a negative / empty / NaN max gives 0."""
    adv = np.array([-1.0, 0.5, 2.5, 0.0])
    paper = DAPGConfig(lam0=0.1, lam1=0.9)
    mjrl = DAPGConfig(lam0=0.1, lam1=0.9, weighting="mjrl")
    assert demo_weight(paper, 0, adv) == pytest.approx(0.25, rel=1e-15)
    assert demo_weight(paper, 3, adv) == pytest.approx(0.1 * 0.9**3 * 2.5, rel=1e-15)
    assert demo_weight(mjrl, 0, adv) == pytest.approx(0.1, rel=1e-15)
    assert demo_weight(mjrl, 3, adv) == pytest.approx(0.1 * 0.729, rel=1e-15)
    assert demo_weight(paper, 0, -np.abs(adv) - 1) == 0.0
    assert demo_weight(paper, 0, np.array([])) == 0.0
    assert demo_weight(paper, 0, np.array([np.nan, 1.0])) == 0.0
    assert demo_weight(DAPGConfig(lam0=0.0), 0, adv) == 0.0


def test_dapg_with_lam0_zero_is_exactly_npg_and_lam0_positive_differs():
    """DAPG(lam0=0) takes bit-identically the NPG step (two updates, baseline fit included);
    lam0 > 0 changes the step, reports w_0 = lam0 max(whitened A) and raises the demo
    likelihood."""
    rng = np.random.default_rng(5)
    demo_obs = rng.normal(size=(60, OBS))
    demo_acts = demo_obs[:, :ACT] + 0.1 * rng.normal(size=(60, ACT))
    batches = [synthetic_paths(make_policy(3), seed=s) for s in (20, 21)]  # the same for all runs

    def run(cls, cfg):
        pol = make_policy(3)
        gen = tg(4)
        algo = (
            NPG(pol, cfg, value_generator=gen)
            if cls is NPG
            else DAPG(pol, demo_obs, demo_acts, cfg, value_generator=gen)
        )
        nll0 = float(-pol.log_prob(demo_obs, demo_acts).detach().mean())
        stats = [algo.update(paths) for paths in batches]
        nll = float(-pol.log_prob(demo_obs, demo_acts).detach().mean())
        return pol.get_flat_params(), stats, nll0, nll

    p_npg, s_npg, nll0, nll_npg = run(NPG, small_config())
    p_zero, s_zero, _, _ = run(DAPG, small_config(DAPGConfig, lam0=0.0))
    assert torch.equal(p_npg, p_zero)
    assert s_zero[0]["demo_weight"] == 0.0 and s_zero[0]["kl"] == s_npg[0]["kl"]

    p_pos, s_pos, _, nll_pos = run(DAPG, small_config(DAPGConfig, lam0=1.0, weighting="mjrl"))
    assert not torch.equal(p_pos, p_npg)
    assert float(torch.linalg.vector_norm(p_pos - p_npg)) > 1e-3
    assert s_pos[0]["demo_weight"] == 1.0 and s_pos[1]["demo_weight"] == pytest.approx(0.95)
    assert s_pos[0]["demo_grad_norm"] > 0 and s_pos[0]["grad_norm"] != s_pos[0]["rl_grad_norm"]
    # the demo term pulls the policy towards the demonstrations (measured demo NLL: 2.75 before,
    # 2.85 after two NPG steps, 2.28 after two DAPG steps)
    assert nll_pos < nll_npg - 0.1 and nll_pos < nll0

    # 'paper' weighting at k = 0: w_0 = lam0 * max of the whitened on-policy advantages
    pol = make_policy(3)
    paths = batches[0]
    cfg = small_config(DAPGConfig, lam0=0.1)
    gae = [compute_gae(p["rewards"], np.zeros(20), cfg.gamma, cfg.gae_lambda) for p in paths]
    adv = whiten(np.concatenate(gae))
    st = DAPG(pol, demo_obs, demo_acts, cfg, value_generator=tg(0)).update(paths)
    assert st["demo_weight"] == pytest.approx(0.1 * adv.max(), rel=1e-12)


# ------------------------------------------------------- size of the demo term (dapg.py docstring)

SYS_OBS, SYS_ACT, SYS_T = 8, 3, 100


def linear_system(seed):
    """s' = A s + B a + 0.01 noise, A = 0.95 Q (Q orthogonal), B = 0.3 N(0, 1) (8x3); the expert
    a = K s, K = -0.5 pinv(B) A, halves the part of A s that B can reach (closed loop stable,
    spectral radius 0.83-0.92)."""
    rng = np.random.default_rng(1000 + seed)
    A = 0.95 * np.linalg.qr(rng.normal(size=(SYS_OBS, SYS_OBS)))[0]
    B = 0.3 * rng.normal(size=(SYS_OBS, SYS_ACT))
    K = -0.5 * np.linalg.pinv(B) @ A
    return A, B, K


def system_rollouts(act_fn, system, n, rng):
    """n parallel 100-step episodes from s0 ~ N(0, I); reward -||a - K s||^2 (expert tracking)."""
    A, B, K = system
    s = rng.normal(size=(n, SYS_OBS))
    O, U, R = [], [], []
    for _ in range(SYS_T):
        a = act_fn(s)
        O.append(s)
        U.append(a)
        R.append(-np.sum((a - s @ K.T) ** 2, axis=1))
        s = s @ A.T + a @ B.T + 0.01 * rng.normal(size=s.shape)
    O, U, R = np.stack(O, 1), np.stack(U, 1), np.stack(R, 1)
    tf = np.arange(SYS_T) / SYS_T
    return [{"observations": O[i], "actions": U[i], "rewards": R[i], "t_frac": tf} for i in range(n)]


class _MeasuringDAPG(DAPG):
    """Records sqrt(g^T F^-1 g) of the RL and the (unit-weight) demo term, with F^-1 g computed
    exactly as the update does (same Fisher on the RL samples, cg_iters, damping)."""

    def policy_gradient(self, paths, advantages, g):
        obs = torch.as_tensor(np.concatenate([p["observations"] for p in paths]))
        fvp = make_fvp(self.policy, obs, self.config.cg_damping)
        g_d = self.demo_gradient(len(advantages))

        def nat(v):
            return math.sqrt(float(v @ conjugate_gradient(fvp, v, self.config.cg_iters)))

        self.measured = {"rl": nat(g), "demo": nat(g_d), "max_adv": float(np.max(advantages))}
        return super().policy_gradient(paths, advantages, g)


def test_dapg_demo_term_relative_size():
    """Re-measures sqrt(g_D^T F^-1 g_D) / sqrt(g_rl^T F^-1 g_rl) per unit w at k = 0 in the
    setting of dapg.py's docstring: obs 8, act 3, (32, 32) policy behaviour-cloned (MLE, 10
    epochs, lr 1e-3) on 10 noisy (action noise 0.1) linear-expert demos of 100 steps, 200
    on-policy rollouts of 100 steps (N_D / N_rl = 0.05), default DAPGConfig (10 CG iterations,
    damping 1e-4), baseline not yet fitted (V = 0).

    Measured here, seeds 0-4: ratio 0.305-0.331, max whitened advantage 2.15-2.42 (exact F^-1 by
    200 CG iterations, seed 0: 0.263; 5 demos / 100 rollouts: 0.26-0.29; 2 demos / 40 rollouts:
    0.22-0.27). The demo term is almost entirely its log_std component: BC leaves sigma = 0.85
    >> the 0.1 demo noise, so each demo pair contributes d log pi / d log_std ~ -1 per action
    dimension, and with the Fisher 2 per log_std entry the term is (N_D/N_rl) sqrt(3/2) = 0.061.
    The docstring's 2.4 (range 1.4-3.7) and max A ~ 3.9 are NOT reproduced in this setting (8x
    smaller ratio); with a random expert gain whose closed loop is unstable (demo states far
    outside the on-policy states) the ratio ranged from 1 to 3e5 over 5 seeds, so the number
    depends strongly on the unstated details of the setting."""
    seed = 0
    system = linear_system(seed)
    rng = np.random.default_rng(seed)
    K = system[2]
    expert = lambda s: s @ K.T + 0.1 * rng.normal(size=(len(s), SYS_ACT))  # noqa: E731
    demos = system_rollouts(expert, system, 10, rng)
    demo_obs, demo_acts = batch(demos)
    pol = GaussianMLP(SYS_OBS, SYS_ACT, (32, 32), generator=tg(seed))
    rep = behaviour_clone(pol, demo_obs, demo_acts, epochs=10, generator=tg(seed))
    assert rep["nll_after"] < rep["nll_before"]
    paths = system_rollouts(lambda s: pol.sample(s, rng), system, 200, rng)
    n_rl = sum(len(p["rewards"]) for p in paths)
    assert len(demo_obs) / n_rl == 0.05

    algo = _MeasuringDAPG(pol, demo_obs, demo_acts, DAPGConfig(), value_generator=tg(0))
    stats = algo.update(paths)
    m = algo.measured
    ratio = m["demo"] / m["rl"]
    # measured (seed 0): rl 0.197, demo 0.0600, ratio 0.305, max A 2.27
    assert 0.15 < ratio < 0.6, m
    assert 1.5 < m["max_adv"] < 3.5, m
    # the log_std bound: |g_D| in the Fisher norm ~ (N_D/N_rl) sqrt(act_dim / 2) = 0.061
    assert m["demo"] == pytest.approx(0.05 * math.sqrt(SYS_ACT / 2), rel=0.15), m
    assert stats["demo_weight"] == pytest.approx(DAPGConfig().lam0 * m["max_adv"], rel=1e-12)
    assert not stats["skipped"]


# ------------------------------------------------------------------------- degenerate batches


@pytest.mark.parametrize("T", [1, 2])
def test_one_short_trajectory_leaves_every_parameter_finite(T):
    """One path of one or two steps: the value baseline is fit on it, advantages have no spread, and
    neither NPG nor DAPG (with a single demonstration pair) may put NaN into the parameters."""
    for make in ("npg", "dapg"):
        pol = make_policy(1)
        paths = synthetic_paths(pol, n_paths=1, T=T, seed=3)
        if make == "npg":
            search = NPG(pol, small_config(), value_generator=tg(0))
        else:
            demo_obs, demo_act = batch(synthetic_paths(pol, n_paths=1, T=1, seed=4))
            search = DAPG(pol, demo_obs, demo_act, small_config(DAPGConfig), value_generator=tg(0))
        for _ in range(3):
            stats = search.update(paths)
            assert math.isfinite(stats["kl"]) and math.isfinite(stats["alpha"])
        assert torch.all(torch.isfinite(pol.get_flat_params())), make
        assert all(torch.all(torch.isfinite(t)) for t in search.state_dict().values() if t.is_floating_point()), make
        # and the policy still acts
        assert np.all(np.isfinite(pol.mean_action(np.zeros(OBS))))


def test_value_baseline_fit_on_a_single_sample_is_finite():
    vb = ValueBaseline(OBS, (16,), epochs=3, batch_size=32, generator=tg(0))
    vb.fit(np.ones((1, OBS)), np.zeros(1), np.array([2.5]))  # no spread in obs or returns
    pred = vb.predict(np.ones((1, OBS)), np.zeros(1))
    assert np.all(np.isfinite(pred)) and vb.fitted
    assert all(torch.all(torch.isfinite(t)) for t in vb.state_dict().values() if t.is_floating_point())

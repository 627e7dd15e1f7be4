"""Tests of planboot.search.pi2cma (PI²-CMA, Stulp & Sigaud 2012)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planboot.errors import ConfigError
from planboot.search.pi2cma import (
    PI2CMA,
    Block,
    PI2CMAConfig,
    clamp_covariance,
    cost_to_go,
    pi2_probabilities,
    rollout_weights,
    sanitize_costs,
    time_weights,
    update_gaussian,
)

P = 10
K = 10


def one_block(n=P, per_step=True):
    return [Block("x", slice(0, n), per_step)]


def quadratic_run(seed, config, n_updates=100, n_steps=20, start_distance=3.0, record=False):
    """10-D quadratic ||theta - theta*||^2 charged at the last step, start 3 away, Sigma0 = I."""
    target = np.linspace(-1.0, 1.0, P)
    start = target + start_distance * np.ones(P) / np.sqrt(P)
    opt = PI2CMA(start, np.eye(P), one_block(), config)
    rng = np.random.default_rng(seed)
    history = []
    for _ in range(n_updates):
        x = opt.ask(rng)
        c = np.zeros((x.shape[0], n_steps))
        c[:, -1] = np.sum((x - target) ** 2, axis=1)
        opt.tell(x, c)
        if record:
            history.append(np.linalg.eigvalsh(opt.covariance()))
    return opt, target, history


# ----------------------------------------------------------------------------------- pure functions


def test_cost_to_go_hand_computed():
    c = np.array([[1.0, 2.0, 3.0], [4.0, 0.0, -1.0]])
    expected = np.array([[6.0, 5.0, 3.0], [3.0, -1.0, -1.0]])
    np.testing.assert_array_equal(cost_to_go(c), expected)


def test_pi2_probabilities_properties_and_values():
    rng = np.random.default_rng(0)
    s = cost_to_go(rng.uniform(0, 1, size=(7, 5)))
    p = pi2_probabilities(s, 10.0)
    np.testing.assert_allclose(p.sum(axis=0), 1.0, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(np.argmax(p, axis=0), np.argmin(s, axis=0))
    assert np.all(p > 0)
    # hand value: two rollouts, the worse one is exp(-h) times as likely
    p2 = pi2_probabilities(np.array([[0.0], [5.0]]), 10.0)
    e = math.exp(-10.0)
    np.testing.assert_allclose(p2[:, 0], [1 / (1 + e), e / (1 + e)], rtol=1e-15)
    # scale and shift invariance
    np.testing.assert_allclose(pi2_probabilities(3.0 * s + 7.0, 10.0), p, rtol=1e-12)
    # all equal at a step -> uniform there, no NaN
    s_eq = s.copy()
    s_eq[:, 2] = 4.2
    p_eq = pi2_probabilities(s_eq, 10.0)
    np.testing.assert_array_equal(p_eq[:, 2], np.full(7, 1 / 7))
    assert np.all(np.isfinite(p_eq))
    np.testing.assert_array_equal(pi2_probabilities(np.ones((4, 3))), np.full((4, 3), 0.25))
    # huge finite costs of both signs: span overflows, still finite
    p_big = pi2_probabilities(np.array([[-1.5e308], [1.5e308]]))
    np.testing.assert_allclose(p_big[:, 0], [1 / (1 + e), e / (1 + e)], rtol=1e-12)


def test_time_weights_and_rollout_weights():
    np.testing.assert_allclose(time_weights(3), [3 / 6, 2 / 6, 1 / 6], rtol=1e-15)
    assert time_weights(1).tolist() == [1.0]
    p = pi2_probabilities(cost_to_go(np.random.default_rng(1).uniform(size=(5, 4))))
    w = rollout_weights(p, per_step=True)
    np.testing.assert_allclose(w, p @ np.array([4, 3, 2, 1]) / 10, rtol=1e-14)
    np.testing.assert_allclose(rollout_weights(p, per_step=False), p[:, 0], rtol=1e-14)
    assert abs(w.sum() - 1) < 1e-15


def test_collapse_identity_matches_explicit_per_time_step_updates():
    """Averaging PI²'s per-step updates with T_i equals one update with w_k = sum_i T_i P_ki."""
    rng = np.random.default_rng(42)
    n_steps, n = 25, 6
    mean = rng.normal(size=n)
    cov0 = np.eye(n)
    blocks = [Block("shape", slice(0, 4), True), Block("goal", slice(4, 6), False)]
    cfg = PI2CMAConfig(covariance_floor=0.0, covariance_ceiling=1e6)
    opt = PI2CMA(mean, cov0, blocks, cfg)
    x = opt.ask(rng)
    costs = rng.exponential(size=(K, n_steps))

    s = cost_to_go(costs)
    p = pi2_probabilities(s, cfg.eliteness)
    t = time_weights(n_steps)
    # explicit PI²: one update per time step, then the T-weighted time average
    mean_steps = np.zeros((n_steps, n))
    cov_steps = np.zeros((n_steps, n, n))
    for i in range(n_steps):
        for k in range(K):
            mean_steps[i] += p[k, i] * x[k]
            e = x[k] - mean
            cov_steps[i] += p[k, i] * np.outer(e, e)
    mean_avg = np.einsum("i,ij->j", t, mean_steps)
    cov_avg = np.einsum("i,ijk->jk", t, cov_steps)

    opt.tell(x, costs)
    # per_step block: the time average
    np.testing.assert_allclose(opt.mean[:4], mean_avg[:4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(opt.block_covariance("shape"), cov_avg[:4, :4], rtol=0, atol=1e-12)
    # total-cost block: the update of step 0 only (PI^BB)
    np.testing.assert_allclose(opt.mean[4:], mean_steps[0, 4:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(opt.block_covariance("goal"), cov_steps[0, 4:, 4:], rtol=0, atol=1e-12)
    # and the pure function agrees too
    m, c = update_gaussian(x, rollout_weights(p, True), mean)
    np.testing.assert_allclose(m, mean_avg, rtol=0, atol=1e-12)
    np.testing.assert_allclose(c, cov_avg, rtol=0, atol=1e-12)


def test_clamp_covariance_bounds_eigenvalues_relative_to_initial_diagonal():
    rng = np.random.default_rng(3)
    d0 = np.array([1e-6, 1.0, 1e4, 0.0])
    a = rng.normal(size=(4, 4))
    c = a @ a.T * np.sqrt(np.outer(d0, d0))
    out = clamp_covariance(c, d0, 0.2, 0.5)
    act = d0 > 0
    s = np.sqrt(d0[act])
    lam = np.linalg.eigvalsh(out[np.ix_(act, act)] / np.outer(s, s))
    assert lam.min() >= 0.2 * (1 - 1e-12) and lam.max() <= 0.5 * (1 + 1e-12)
    assert np.all(out[3] == 0) and np.all(out[:, 3] == 0)
    np.testing.assert_array_equal(out, out.T)
    # a matrix already within bounds is unchanged (up to rounding)
    inside = np.diag(d0) * 0.3
    np.testing.assert_allclose(clamp_covariance(inside, d0, 0.2, 0.5), inside, rtol=1e-12, atol=0)


# ---------------------------------------------------------------------------------------- optimiser


def test_convergence_on_quadratic_and_reproducibility():
    # measured over 30 seeds: final distance <= 0.032 with lr 0.5 and floor 1e-4
    cfg = PI2CMAConfig(n_rollouts=K, covariance_floor=1e-4, covariance_learning_rate=0.5)
    opt, target, _ = quadratic_run(0, cfg)
    dist = np.linalg.norm(opt.mean - target)
    assert dist < 0.05, dist

    # Stulp & Sigaud's update (lr 1) with the default floor 0.01 (sigma >= 0.1) stalls at about
    # 1.5 sigma: measured 0.13-0.29 over 30 seeds.
    opt_default, _, _ = quadratic_run(0, PI2CMAConfig())
    assert np.linalg.norm(opt_default.mean - target) < 0.35

    again, _, _ = quadratic_run(0, cfg)
    np.testing.assert_array_equal(again.mean, opt.mean)
    np.testing.assert_array_equal(again.covariance(), opt.covariance())
    other, _, _ = quadratic_run(1, cfg)
    assert not np.array_equal(other.mean, opt.mean)


def test_ask_uses_only_the_given_generator():
    opt = PI2CMA(np.zeros(P), np.eye(P), one_block())
    state = np.random.get_state()
    a = opt.ask(np.random.default_rng(5))
    b = opt.ask(np.random.default_rng(5))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (K, P)
    after = np.random.get_state()
    assert state[0] == after[0] and np.array_equal(state[1], after[1])
    with pytest.raises(TypeError):
        opt.ask(5)
    # sample covariance matches Sigma (a correlated block)
    cov = np.array([[2.0, 0.6], [0.6, 0.5]])
    o2 = PI2CMA(np.array([1.0, -1.0]), cov, one_block(2))
    x = o2.ask(np.random.default_rng(0), n=200_000)
    np.testing.assert_allclose(np.cov(x.T), cov, atol=0.02)
    np.testing.assert_allclose(x.mean(axis=0), [1.0, -1.0], atol=0.01)


def test_covariance_shrinks_on_quadratic_but_not_below_floor():
    opt, _, hist = quadratic_run(0, PI2CMAConfig(), record=True)
    ratio = np.trace(opt.covariance()) / P
    assert ratio < 0.1, ratio  # near the optimum it shrinks, with no ceiling too
    assert min(h.min() for h in hist) >= 0.01 * (1 - 1e-9)

    cfg = PI2CMAConfig(covariance_ceiling=1.0)  # the optional ceiling: never above the initial
    opt, _, hist = quadratic_run(0, cfg, record=True)
    ratio = np.trace(opt.covariance()) / P
    assert ratio < 0.1, ratio  # measured 0.013-0.026 over 20 seeds
    assert min(h.min() for h in hist) >= 0.01 * (1 - 1e-9)
    assert max(h.max() for h in hist) <= 1.0 * (1 + 1e-9)

    opt02, _, hist02 = quadratic_run(0, PI2CMAConfig(covariance_floor=0.2), record=True)
    assert min(h.min() for h in hist02) >= 0.2 * (1 - 1e-9)

    # blocks with very different initial scales are each floored relative to their own start
    scales = np.array([1e-6] * 5 + [1e2] * 5)
    blocks = [Block("small", slice(0, 5), True), Block("big", slice(5, 10), False)]
    o = PI2CMA(np.ones(P), np.diag(scales), blocks, PI2CMAConfig(covariance_floor=0.2, covariance_ceiling=1.0))
    rng = np.random.default_rng(0)
    for _ in range(30):
        x = o.ask(rng)
        c = np.zeros((K, 3))
        c[:, -1] = np.sum((x / np.sqrt(scales)) ** 2, axis=1)
        o.tell(x, c)
        for b, sc in (("small", 1e-6), ("big", 1e2)):
            lam = np.linalg.eigvalsh(o.block_covariance(b))
            assert lam.min() >= 0.2 * sc * (1 - 1e-9) and lam.max() <= sc * (1 + 1e-9)


def test_covariance_grows_where_the_landscape_needs_it():
    """Far from the optimum with a tiny initial exploration (a random policy far from anything that
    pays), PI²-CMA's update widens the search: the weighted samples lie further out than Σ says.
    Capped at its initial size, the same search crawls."""
    sigma0 = 0.01

    def run(seed, ceiling):
        o = PI2CMA(
            np.zeros(P), np.eye(P) * sigma0**2, one_block(), PI2CMAConfig(n_rollouts=K, covariance_ceiling=ceiling)
        )
        rng = np.random.default_rng(seed)
        grown = 0.0
        for _ in range(30):
            x = o.ask(rng)
            c = np.zeros((K, 3))
            c[:, -1] = np.sum((x - 5.0) ** 2, axis=1)
            o.tell(x, c)
            grown = max(grown, np.trace(o.covariance()) / P / sigma0**2)
        return np.linalg.norm(np.full(P, 5.0)) - np.linalg.norm(o.mean - 5.0), grown

    free = [run(s, np.inf) for s in range(8)]
    capped = [run(s, 1.0) for s in range(8)]
    # measured (planboot.exact: Cholesky samples, BLAS-free clamp): the variance grew 250-7700x in every
    # seed, travel 0.20-4.3 against 0.16-0.28 capped (with LAPACK's eigh: 490-11000x, 0.28-4.2 against 0.18-0.23)
    assert min(g for _, g in free) > 100
    assert max(g for _, g in capped) <= 1.0 + 1e-9
    assert np.mean([t for t, _ in free]) > 3 * np.mean([t for t, _ in capped])


def test_fixed_exploration_keeps_covariance():
    opt, _, _ = quadratic_run(0, PI2CMAConfig(adapt_covariance=False), n_updates=10)
    np.testing.assert_array_equal(opt.covariance(), np.eye(P))


def test_all_equal_costs_give_uniform_weights_and_no_nan():
    blocks = [Block("a", slice(0, 4), True), Block("b", slice(4, P), False)]
    opt = PI2CMA(np.zeros(P), np.eye(P), blocks)
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = opt.ask(rng)
        m_old = opt.mean.copy()
        info = opt.tell(x, np.full((K, 5), 3.7))
        np.testing.assert_array_equal(info["weights_per_step"], np.full(K, 1 / K))
        np.testing.assert_array_equal(info["weights_total"], np.full(K, 1 / K))
        # uniform weights: the mean moves to the sample average (random walk, sigma/sqrt(K) a step)
        np.testing.assert_allclose(opt.mean, x.mean(axis=0), atol=1e-12)
        assert np.linalg.norm(opt.mean - m_old) < 3 * np.sqrt(P / K)
        assert np.all(np.isfinite(opt.mean)) and np.all(np.isfinite(opt.covariance()))
    # measured drift after 20 updates: 2.2 on average over 200 seeds (random walk: at most
    # sqrt(20 P / K) = 4.5 for fixed Sigma; adaptation shrinks Sigma, hence less)
    assert np.linalg.norm(opt.mean) < 2 * np.sqrt(20 * P / K)


def test_nan_and_inf_costs_get_near_zero_weight():
    rng = np.random.default_rng(0)
    blocks = [Block("a", slice(0, 5), True), Block("b", slice(5, P), False)]
    opt = PI2CMA(np.zeros(P), np.eye(P), blocks)
    x = opt.ask(rng)
    c = rng.uniform(size=(K, 8))
    c[3, 4] = np.nan
    c[7, -1] = np.inf
    info = opt.tell(x, c)
    assert info["n_invalid"] == 2 and info["updated"]
    for key in ("weights_per_step", "weights_total"):
        w = info[key]
        assert np.all(np.isfinite(w))
        assert w[3] <= math.exp(-10) * (1 + 1e-12) and w[7] <= math.exp(-10) * (1 + 1e-12)
        assert w[3] < 1e-3 * w.max()
    assert np.all(np.isfinite(opt.mean)) and np.all(np.isfinite(opt.covariance()))
    assert math.isfinite(info["cost_min"]) and math.isfinite(info["cost_mean"])

    # sanitize_costs: invalid rows take the worst finite cost of each column
    cc, valid = sanitize_costs(np.array([[1.0, 5.0], [np.nan, 0.0], [3.0, 2.0]]))
    np.testing.assert_array_equal(cc, [[1.0, 5.0], [3.0, 5.0], [3.0, 2.0]])
    np.testing.assert_array_equal(valid, [True, False, True])

    # every rollout failed: nothing changes
    mean, cov = opt.mean.copy(), opt.covariance()
    info = opt.tell(opt.ask(rng), np.full((K, 8), np.nan))
    assert not info["updated"] and info["n_invalid"] == K
    np.testing.assert_array_equal(opt.mean, mean)
    np.testing.assert_array_equal(opt.covariance(), cov)


def test_zero_variance_blocks_are_frozen():
    mean = np.arange(6.0)
    cov = [np.eye(3), np.zeros((2, 2)), np.zeros((1, 1))]
    blocks = [Block("w", slice(0, 3), True), Block("goal", slice(3, 5), False), Block("tau", slice(5, 6), False)]
    opt = PI2CMA(mean, cov, blocks)
    rng = np.random.default_rng(0)
    for _ in range(5):
        x = opt.ask(rng)
        assert np.all(x[:, 3:] == mean[3:])
        x[:, 3:] += 1.0  # even if the caller perturbs frozen entries, they are ignored
        opt.tell(x, rng.uniform(size=(K, 4)))
    np.testing.assert_array_equal(opt.mean[3:], mean[3:])
    assert np.all(opt.covariance()[3:] == 0)
    assert not np.array_equal(opt.mean[:3], mean[:3])
    assert opt.sigma_summary()["goal"] == 0.0 and math.isfinite(opt.entropy())
    # a single frozen parameter inside a block
    o = PI2CMA(np.zeros(3), np.diag([1.0, 0.0, 1.0]), one_block(3))
    for _ in range(3):
        x = o.ask(rng)
        o.tell(x, rng.uniform(size=K))
    assert o.mean[1] == 0.0 and np.all(o.covariance()[1] == 0)


def test_covariance_input_forms_agree():
    blocks = [Block("a", slice(0, 2), True), Block("b", slice(2, 3), False)]
    full = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.0], [0.0, 0.0, 4.0]])
    forms = [full, [full[:2, :2], np.array([[4.0]])], {"b": [4.0], "a": full[:2, :2]}]
    for f in forms:
        np.testing.assert_array_equal(PI2CMA(np.zeros(3), f, blocks).covariance(), full)
    d = np.diag(full)
    np.testing.assert_array_equal(PI2CMA(np.zeros(3), d, blocks).covariance(), np.diag(d))


def test_state_dict_round_trip_is_exact(tmp_path):
    blocks = [Block("w", slice(0, 6), True), Block("g", slice(6, P), False)]
    opt = PI2CMA(np.ones(P), np.eye(P), blocks)
    rng = np.random.default_rng(0)
    for _ in range(3):
        x = opt.ask(rng)
        opt.tell(x, rng.uniform(size=(K, 5)))
    np.savez(tmp_path / "ckpt.npz", **opt.state_dict())
    with np.load(tmp_path / "ckpt.npz", allow_pickle=False) as f:
        loaded = {k: f[k] for k in f.files}
    other = PI2CMA(np.zeros(P), 0.5 * np.eye(P), blocks)
    other.load_state_dict(loaded)
    assert other.n_updates == 3
    for k, v in opt.state_dict().items():
        np.testing.assert_array_equal(other.state_dict()[k], v)
    # continuing both gives identical numbers
    r1, r2 = np.random.default_rng(9), np.random.default_rng(9)
    for _ in range(3):
        x1, x2 = opt.ask(r1), other.ask(r2)
        np.testing.assert_array_equal(x1, x2)
        c = np.sum(x1**2, axis=1)
        opt.tell(x1, c)
        other.tell(x2, c)
    np.testing.assert_array_equal(opt.mean, other.mean)
    np.testing.assert_array_equal(opt.covariance(), other.covariance())
    # mismatching blocks are refused
    blocks5 = [Block("w", slice(0, 5), True), Block("g", slice(5, P), False)]
    wrong = PI2CMA(np.zeros(P), np.eye(P), blocks5)
    with pytest.raises(ValueError):
        wrong.load_state_dict(loaded)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"n_rollouts": 1}, "n_rollouts"),
        ({"n_rollouts": 3.0}, "n_rollouts"),
        ({"n_rollouts": True}, "n_rollouts"),
        ({"eliteness": 0.0}, "eliteness"),
        ({"eliteness": float("nan")}, "eliteness"),
        ({"covariance_floor": -0.1}, "covariance_floor"),
        ({"covariance_ceiling": 0.0}, "covariance_ceiling"),
        ({"covariance_floor": 0.5, "covariance_ceiling": 0.2}, "covariance_floor"),
        ({"adapt_covariance": 1}, "adapt_covariance"),
        ({"covariance_learning_rate": 0.0}, "covariance_learning_rate"),
        ({"covariance_learning_rate": 1.5}, "covariance_learning_rate"),
    ],
)
def test_config_validation(kwargs, field):
    with pytest.raises(ConfigError) as e:
        PI2CMAConfig(**kwargs)
    assert e.value.field == field
    with pytest.raises(TypeError):  # misspelt keywords are errors, not ignored
        PI2CMAConfig(n_rolouts=10)


def test_constructor_validation():
    ok = [Block("a", slice(0, 2), True), Block("b", slice(2, 4), False)]
    PI2CMA(np.zeros(4), np.eye(4), ok)
    # any order of blocks is fine as long as they tile
    PI2CMA(np.zeros(4), np.eye(4), ok[::-1])
    bad_blocks = [
        [Block("a", slice(0, 2), True)],  # gap at the end
        [Block("a", slice(0, 3), True), Block("b", slice(2, 4), True)],  # overlap
        [Block("a", slice(0, 2), True), Block("a", slice(2, 4), True)],  # duplicate name
        [Block("a", slice(0, 4, 2), True), Block("b", slice(1, 4, 2), True)],  # step
        [],
    ]
    for blocks in bad_blocks:
        with pytest.raises(ConfigError):
            PI2CMA(np.zeros(4), np.eye(4), blocks)
    bad_cov = [
        np.ones((4, 4)),  # entries between blocks
        np.eye(3),
        -np.eye(4),
        np.diag([1.0, 1.0, np.nan, 1.0]),
        [np.eye(2)],  # one matrix for two blocks
        [np.array([[1.0, 2.0], [2.0, 1.0]]), np.eye(2)],  # not PSD
        [np.array([[1.0, 0.5], [0.4, 1.0]]), np.eye(2)],  # not symmetric
        [np.array([[0.0, 0.1], [0.1, 1.0]]), np.eye(2)],  # correlation of a frozen parameter
        {"a": np.eye(2)},
    ]
    for cov in bad_cov:
        with pytest.raises(ConfigError):
            PI2CMA(np.zeros(4), cov, ok)
    with pytest.raises(ConfigError):
        PI2CMA(np.array([0.0, np.inf, 0.0, 0.0]), np.eye(4), ok)
    opt = PI2CMA(np.zeros(4), np.eye(4), ok)
    with pytest.raises(ValueError):
        opt.tell(np.zeros((K, 3)), np.zeros((K, 2)))
    with pytest.raises(ValueError):
        opt.tell(np.zeros((K, 4)), np.zeros((K + 1, 2)))


# ------------------------------------------------------------------------------------ DMP via point


def test_via_point_task_on_a_dmp():
    from planboot.policies.dmp import DMP, DMPConfig

    dmp = DMP.zeros(np.zeros(2), np.ones(2), 1.0, DMPConfig(n_basis=10))
    dt, n_steps, i_via = 0.01, 100, 50  # y(t = 0.5 s) is sample 50
    via = np.array([0.2, 0.8])

    def costs_and_distance(thetas):
        y, _, ydd = dmp.rollout_params(thetas, dt, n_steps)
        c = 1e-6 * np.sum(ydd**2, axis=2)
        c[:, i_via] += 1e3 * np.sum((y[:, i_via] - via) ** 2, axis=1)
        return c, np.linalg.norm(y[:, i_via] - via, axis=1)

    slices = dmp.param_blocks()
    blocks = [Block(name, s, per_step=name.startswith("weights")) for name, s in slices.items()]
    var = np.zeros(dmp.n_params)  # goal and tau held fixed by zero variance
    for d in range(2):
        var[slices[f"weights_{d}"]] = 100.0**2
    theta0 = dmp.get_params()
    opt = PI2CMA(theta0, var, blocks, PI2CMAConfig(n_rollouts=10))
    rng = np.random.default_rng(0)

    _, d0 = costs_and_distance(theta0[None])
    assert d0[0] > 0.2  # measured 0.81
    for _ in range(60):
        thetas = opt.ask(rng)
        c, _ = costs_and_distance(thetas)
        opt.tell(thetas, c)
    _, d_final = costs_and_distance(opt.mean[None])
    # measured over 10 seeds: 0.0015-0.0058 after 60 updates; < 0.02 first reached after 21-41
    assert d_final[0] < 0.02, d_final
    np.testing.assert_array_equal(opt.mean[slices["goal"]], theta0[slices["goal"]])
    np.testing.assert_array_equal(opt.mean[slices["tau"]], theta0[slices["tau"]])

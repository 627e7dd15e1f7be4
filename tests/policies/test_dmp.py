"""Numeric tests of planboot.policies.dmp (batched Ijspeert-2013 DMP)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from planboot.errors import ConfigError
from planboot.policies.dmp import (
    DMP,
    DMPConfig,
    _rk4_step,
    forcing_term,
    kernel_centres,
    kernel_widths,
    normalized_basis,
)

# ------------------------------------------------------------------------------------------------
# demonstrations
# ------------------------------------------------------------------------------------------------


def _min_jerk(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def seven_joint_demo(duration: float, hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Smooth 7-joint demo starting and ending at rest (zero velocity and acceleration):
    minimum-jerk reaches plus sin^2-windowed oscillations; joint 3 goes out and back (goal ==
    start) as 0.3 + 0.5 sin^4(pi t / T)."""
    t = np.arange(int(round(duration * hz)) + 1) / hz
    s = t / duration
    rng = np.random.default_rng(0)
    cols = []
    for d in range(7):
        start = rng.uniform(-1.0, 1.0)
        reach = rng.uniform(-1.0, 1.0)
        wiggle = rng.uniform(-0.4, 0.4)
        cols.append(
            start + reach * _min_jerk(s) + wiggle * np.sin(np.pi * s) ** 2 * np.sin(2 * np.pi * s * (d % 3 + 1))
        )
    cols[3] = 0.3 + 0.5 * np.sin(np.pi * s) ** 4
    return t, np.stack(cols, axis=1)


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def reproduce(t: np.ndarray, y: np.ndarray, config: DMPConfig = DMPConfig()):
    dmp = DMP.fit(t, y, config)
    y_hat, yd_hat, ydd_hat = dmp.rollout(t[1] - t[0], t.size)
    return dmp, y_hat[0], yd_hat[0], ydd_hat[0]


# ------------------------------------------------------------------------------------------------
# reproduction
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("duration, hz", [(3.0, 240.0), (2.0, 60.0)])
def test_fit_reproduces_seven_joint_demo(duration, hz):
    # Measured with the defaults (32 kernels, overlap 0.05, relative ridge 1e-6, quintic-spline
    # derivatives, RK4): RMSE 1.2e-4 rad, max error 6.3e-4 rad, at both 240 Hz / 3 s and 60 Hz / 2 s.
    # (Classic per-kernel LWR reaches 2.6e-3; ridge with wider kernels, overlap 0.5, reaches 4e-6.)
    t, y = seven_joint_demo(duration, hz)
    dmp, y_hat, _, _ = reproduce(t, y)
    assert y_hat.shape == y.shape
    np.testing.assert_array_equal(y_hat[0], y[0])
    assert rmse(y_hat, y) < 5e-3
    assert rmse(y_hat, y) < 1e-3  # regression guard on the figure above
    assert np.max(np.abs(y_hat - y)) < 3e-3
    np.testing.assert_allclose(dmp.goal, y[-1])
    assert dmp.tau == pytest.approx(duration)
    np.testing.assert_allclose(dmp.amplitude, np.ptp(y, axis=0))


def test_out_and_back_joint_is_reproduced():
    # A joint with goal == start: (g - y0) scaling would give it no forcing term at all (a flat
    # line, error 0.5 rad at the peak). Fixed demo-range amplitude: RMSE 7.7e-5 rad, max 1.4e-4.
    duration, hz = 2.5, 240.0
    t = np.arange(int(duration * hz) + 1) / hz
    y = (0.2 + 0.5 * np.sin(np.pi * t / duration) ** 2)[:, None]
    dmp, y_hat, _, _ = reproduce(t, y)
    assert dmp.goal[0] == pytest.approx(dmp.y0[0], abs=1e-12)
    assert dmp.amplitude[0] == pytest.approx(0.5)
    assert rmse(y_hat, y) < 5e-3
    assert rmse(y_hat, y) < 5e-4
    assert np.max(y_hat) == pytest.approx(0.7, abs=1e-3)
    # this demo ends with a non-zero acceleration (pi^2/T^2 * 0.5 * 2), so the forcing term is still
    # active at t = tau and the joint overshoots a little before settling back at the goal
    y_long = dmp.rollout(t[1], 6 * t.size)[0][0]
    assert abs(y_long[-1, 0] - 0.2) < 1e-4


def test_rollout_derivatives_are_consistent():
    t, y = seven_joint_demo(3.0, 240.0)
    _, y_hat, yd_hat, ydd_hat = reproduce(t, y)
    dt = t[1] - t[0]
    # yd, ydd returned by the integrator match finite differences of its own output
    np.testing.assert_allclose(np.gradient(y_hat, dt, axis=0)[1:-1], yd_hat[1:-1], atol=2e-3)
    np.testing.assert_allclose(np.gradient(yd_hat, dt, axis=0)[1:-1], ydd_hat[1:-1], atol=5e-2)
    # and the demo's own velocity (starts at rest)
    np.testing.assert_array_equal(yd_hat[0], 0.0)
    assert np.max(np.abs(yd_hat - np.gradient(y, dt, axis=0))) < 5e-2


def test_lwr_fit_method_also_reproduces():
    # Per-kernel LWR with narrow kernels: RMSE 2.6e-3 rad measured (coarser than ridge).
    t, y = seven_joint_demo(3.0, 240.0)
    _, y_hat, _, _ = reproduce(t, y, DMPConfig(fit_method="lwr"))
    assert rmse(y_hat, y) < 1e-2


def test_fit_with_gradient_derivatives():
    t, y = seven_joint_demo(3.0, 240.0)
    dmp = DMP.fit(t, y, derivatives="gradient")
    y_hat = dmp.rollout(t[1] - t[0], t.size)[0][0]
    assert rmse(y_hat, y) < 1e-3  # measured 1.2e-4


def test_fit_ignores_time_offset():
    t, y = seven_joint_demo(2.0, 60.0)
    a = DMP.fit(t, y)
    b = DMP.fit(t + 12.5, y)
    np.testing.assert_allclose(a.weights, b.weights, rtol=1e-6, atol=1e-6 * np.abs(a.weights).max())
    assert a.tau == pytest.approx(b.tau)


# ------------------------------------------------------------------------------------------------
# integration
# ------------------------------------------------------------------------------------------------


def test_batched_rollout_equals_loop_of_single_rollouts():
    t, y = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, y)
    rng = np.random.default_rng(3)
    K, D, B = 5, dmp.n_dims, dmp.n_basis
    weights = dmp.weights + rng.normal(0.0, 50.0, (K, D, B))
    goal = dmp.goal + rng.normal(0.0, 0.2, (K, D))
    tau = dmp.tau * rng.uniform(0.5, 1.5, K)
    y0 = dmp.y0 + rng.normal(0.0, 0.1, (K, D))
    dt, n = 1.0 / 60.0, 200
    Y, Yd, Ydd = dmp.rollout(dt, n, weights=weights, goal=goal, tau=tau, y0=y0)
    assert Y.shape == Yd.shape == Ydd.shape == (K, n, D)
    for k in range(K):
        yk, ydk, yddk = dmp.rollout(dt, n, weights=weights[k], goal=goal[k], tau=tau[k], y0=y0[k])
        np.testing.assert_allclose(Y[k], yk[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(Yd[k], ydk[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(Ydd[k], yddk[0], rtol=0, atol=1e-12)
        np.testing.assert_allclose(Y[k, 0], y0[k], rtol=0, atol=0)
    # the same through the parameter-vector interface
    thetas = np.concatenate([weights.reshape(K, -1), goal, tau[:, None]], axis=1)
    Yp = dmp.with_params(thetas[2]).rollout(dt, n, y0=y0[2])[0][0]
    np.testing.assert_allclose(Y[2], Yp, rtol=0, atol=1e-12)


def test_zero_weights_match_critically_damped_solution_and_converge():
    y0 = np.array([0.1, -0.4, 1.2])
    goal = np.array([0.6, 0.3, 1.2])
    tau = 1.5
    dmp = DMP.zeros(y0, goal, tau)
    np.testing.assert_array_equal(dmp.amplitude, 1.0)
    dt, n = 0.01, 1000  # 10 s horizon, 6.7x the duration
    Y, Yd, Ydd = dmp.rollout(dt, n)
    np.testing.assert_array_equal(Y[0, 0], y0)
    np.testing.assert_array_equal(Yd[0, 0], 0.0)
    c = dmp.config
    np.testing.assert_allclose(Ydd[0, 0], c.alpha_z * c.beta_z * (goal - y0) / tau**2, rtol=1e-12)
    assert np.max(np.abs(Y[0, -1] - goal)) < 1e-3
    assert np.max(np.abs(Yd[0, -1])) < 1e-3
    # beta_z = alpha_z/4 is critically damped: y = g + (y0 - g)(1 + w t) exp(-w t), w = alpha_z/(2 tau)
    t = np.arange(n) * dt
    w = c.alpha_z / (2 * tau)
    exact = goal + (y0 - goal) * ((1 + w * t) * np.exp(-w * t))[:, None]
    assert np.max(np.abs(Y[0] - exact)) < 1e-6


def test_rollout_past_tau_settles_at_goal():
    t, y = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, y)
    Y, Yd, _ = dmp.rollout(1.0 / 60.0, 5 * t.size)  # 5x the duration
    assert np.all(np.isfinite(Y))
    assert np.max(np.abs(Y[0, -1] - dmp.goal)) < 1e-4
    assert np.max(np.abs(Yd[0, -1])) < 1e-3
    # after tau it never drifts far from the goal (measured 2.9e-3: the last kernel's weight keeps
    # acting while x decays from 0.01 to 0)
    assert np.max(np.abs(Y[0, t.size :] - dmp.goal)) < 1e-2


def test_substeps_do_not_change_the_result_much():
    t, y = seven_joint_demo(3.0, 240.0)
    dmp = DMP.fit(t, y)
    a = dmp.rollout(t[1], t.size, substeps=1)[0]
    b = dmp.rollout(t[1], t.size, substeps=8)[0]
    assert np.max(np.abs(a - b)) < 1e-6  # RK4 at 240 Hz is converged (measured 1.5e-9)


# ------------------------------------------------------------------------------------------------
# goal and duration
# ------------------------------------------------------------------------------------------------


def test_changing_goal_shifts_end_point():
    t, y = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, y)
    delta = np.linspace(-0.3, 0.3, dmp.n_dims)
    theta = dmp.get_params()
    theta[dmp.param_blocks()["goal"]] += delta
    moved = dmp.with_params(theta)
    n = 4 * t.size
    y_ref = dmp.rollout(t[1], n)[0][0]
    y_new = moved.rollout(t[1], n)[0][0]
    np.testing.assert_allclose(y_new[-1], y_ref[-1] + delta, atol=1e-3)
    np.testing.assert_allclose(y_new[-1], dmp.goal + delta, atol=1e-3)
    # start unchanged; the system is linear in g and the forcing term does not depend on g, so the
    # difference is exactly the critically damped step response delta * (1 - (1 + w t) e^{-w t})
    np.testing.assert_array_equal(y_new[0], y_ref[0])
    tt = np.arange(n) * t[1]
    w = dmp.config.alpha_z / (2 * dmp.tau)
    step = 1.0 - (1.0 + w * tt) * np.exp(-w * tt)
    np.testing.assert_allclose(y_new - y_ref, step[:, None] * delta, rtol=0, atol=1e-6)


def test_half_duration_finishes_twice_as_fast():
    t, y = seven_joint_demo(3.0, 240.0)
    dmp = DMP.fit(t, y)
    theta = dmp.get_params()
    theta[dmp.param_blocks()["tau"]] = dmp.tau / 2
    fast = dmp.with_params(theta)
    dt = t[1] - t[0]
    n = t.size
    y_slow = dmp.rollout(dt, n)[0][0]
    y_fast = fast.rollout(dt, n)[0][0]
    i_tau = n - 1  # t = tau
    i_half = (n - 1) // 2  # t = tau / 2
    assert i_half * dt == pytest.approx(fast.tau)
    # measured: 7e-10 rad at t = tau/2; 5e-8 rad over the whole time-scaled trajectory
    assert np.max(np.abs(y_fast[i_half] - y_slow[i_tau])) < 3e-3
    np.testing.assert_allclose(y_fast[: i_half + 1], y_slow[::2], atol=1e-6)
    # and the fast one is (nearly) done at tau/2, the slow one is not at tau/2
    assert np.max(np.abs(y_fast[i_half] - dmp.goal)) < 5e-3
    assert np.max(np.abs(y_slow[i_half] - dmp.goal)) > 0.1


# ------------------------------------------------------------------------------------------------
# kernels
# ------------------------------------------------------------------------------------------------


def test_kernel_centres_evenly_spaced_in_time_and_widths_from_overlap():
    cfg = DMPConfig()
    c = kernel_centres(cfg.n_basis, cfg.alpha_x)
    h = kernel_widths(c, cfg.overlap)
    tau = 2.7
    t_b = -np.log(c) * tau / cfg.alpha_x
    np.testing.assert_allclose(t_b, np.linspace(0.0, tau, cfg.n_basis), atol=1e-12)
    assert c[0] == 1.0 and c[-1] == pytest.approx(math.exp(-4.6))
    psi_next = np.exp(-h[:-1] * (c[1:] - c[:-1]) ** 2)
    np.testing.assert_allclose(psi_next, cfg.overlap, rtol=1e-12)


def test_basis_normalised_and_peaks_at_centres():
    dmp = DMP.zeros(np.zeros(2), np.ones(2), 1.0)
    phi = dmp.basis(dmp.centres)
    assert phi.shape == (32, 32)
    np.testing.assert_allclose(phi.sum(axis=-1), 1.0, rtol=1e-12)
    np.testing.assert_array_equal(np.argmax(phi, axis=1), np.arange(32))
    # far outside the kernels (x -> 0 after a long horizon) it stays finite and picks the last one
    tail = dmp.basis(np.array([0.0, 1e-12]))
    np.testing.assert_allclose(tail[:, -1], 1.0, atol=1e-12)
    # a lone kernel is identically 1
    np.testing.assert_allclose(normalized_basis(np.linspace(0, 1, 5), np.ones(1), np.ones(1)), 1.0)


def test_basis_where_every_kernel_underflows_is_still_normalised():
    centres = kernel_centres(32, 4.6)
    widths = kernel_widths(centres, 0.05)
    # far beyond the first centre every exp(-h (x - c)^2) underflows to 0 in double precision
    assert np.all(np.exp(-widths * (50.0 - centres) ** 2) == 0.0)
    phi = normalized_basis(np.array([[0.5, 50.0], [1.0, 80.0]]), centres, widths)
    assert np.all(np.isfinite(phi))
    np.testing.assert_allclose(phi.sum(axis=-1), 1.0, rtol=1e-12)
    assert phi[0, 1, 0] == pytest.approx(1.0) and phi[1, 1, 0] == pytest.approx(1.0)


def test_integrate_equals_plain_rk4_stepping():
    """The linear-map integrator is RK4 reordered: it must agree with stepping RK4 stage by stage."""
    t, demo = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, demo)
    rng = np.random.default_rng(3)
    K, dt, n, substeps = 3, 1.0 / 60.0, 150, 4
    w = dmp.weights + rng.normal(scale=50.0, size=(K,) + dmp.weights.shape)
    tau = np.array([1.5, 2.0, 3.1])
    goal = dmp.goal + rng.normal(scale=0.1, size=(K, dmp.n_dims))
    y, yd, ydd = dmp.rollout(dt, n, weights=w, tau=tau, goal=goal, substeps=substeps)

    c, h = dmp.config, dt / substeps
    inv_tau = (1.0 / tau)[:, None]

    def u(time):
        x = np.exp(-c.alpha_x * time / tau)
        f = forcing_term(x, w, dmp.amplitude, dmp.centres, dmp.widths)
        return c.alpha_z * c.beta_z * goal + f

    ref_y = np.empty((n, K, dmp.n_dims))
    yy, zz = np.broadcast_to(dmp.y0, (K, dmp.n_dims)).copy(), np.zeros((K, dmp.n_dims))
    for i in range(n):
        ref_y[i] = yy
        if i == 0:
            np.testing.assert_allclose(ydd[:, 0], (u(0.0) - c.alpha_z * c.beta_z * yy) * inv_tau**2)
        for sub in range(substeps):
            t0 = i * dt + sub * h
            yy, zz = _rk4_step(yy, zz, (u(t0), u(t0 + h / 2), u(t0 + h)), inv_tau, h, c.alpha_z, c.beta_z)
    assert np.max(np.abs(y - ref_y.transpose(1, 0, 2))) < 1e-12 * max(1.0, np.abs(ref_y).max())


def test_basis_activation_over_time():
    tau = 2.0
    dmp = DMP.zeros(np.zeros(1), np.ones(1), tau)
    dt, n = 1.0 / 240.0, 481
    act = dmp.basis_activation_over_time(dt, n)
    assert act.shape == (n, 32)
    np.testing.assert_allclose(act[0], dmp.basis(np.array(1.0)), rtol=1e-12)
    x = np.exp(-4.6 * np.arange(n) * dt / tau)
    np.testing.assert_allclose(act.sum(axis=1), x, rtol=1e-12)
    mean = act.mean(axis=0)
    # phase weighting: the last kernel has about x(tau) = 1 % of the first kernel's weight
    assert 0.003 < mean[-1] / mean[0] < 0.03


# ------------------------------------------------------------------------------------------------
# parameters and serialisation
# ------------------------------------------------------------------------------------------------


def test_params_round_trip_and_blocks():
    t, y = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, y)
    theta = dmp.get_params()
    D, B = dmp.n_dims, dmp.n_basis
    assert theta.shape == (D * B + D + 1,) == (dmp.n_params,)
    blocks = dmp.param_blocks()
    assert list(blocks) == [f"weights_{d}" for d in range(D)] + ["goal", "tau"]
    covered = np.concatenate([np.arange(theta.size)[s] for s in blocks.values()])
    np.testing.assert_array_equal(covered, np.arange(theta.size))
    np.testing.assert_array_equal(theta[blocks["weights_4"]], dmp.weights[4])
    np.testing.assert_array_equal(theta[blocks["goal"]], dmp.goal)
    assert theta[blocks["tau"]][0] == dmp.tau

    same = dmp.with_params(theta)
    np.testing.assert_array_equal(same.get_params(), theta)
    np.testing.assert_array_equal(same.amplitude, dmp.amplitude)
    np.testing.assert_array_equal(same.y0, dmp.y0)

    rng = np.random.default_rng(5)
    theta2 = theta + rng.normal(size=theta.size)
    other = dmp.with_params(theta2)
    np.testing.assert_array_equal(other.get_params(), theta2)
    np.testing.assert_array_equal(other.weights, theta2[: D * B].reshape(D, B))

    with pytest.raises(ConfigError):
        dmp.with_params(theta[:-1])
    with pytest.raises(ConfigError):
        dmp.with_params(np.append(theta, 0.0))
    # durations are clipped to the configured minimum
    bad_tau = theta.copy()
    bad_tau[-1] = -3.0
    assert dmp.with_params(bad_tau).tau == dmp.config.tau_min


def test_rollout_params_matches_rollout_and_clips_tau():
    t, y = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, y)
    rng = np.random.default_rng(7)
    K = 4
    thetas = dmp.get_params() + rng.normal(0.0, 0.05, (K, dmp.n_params))
    thetas[1, -1] = -1.0  # clipped to tau_min
    Y, Yd, Ydd = dmp.rollout_params(thetas, 1.0 / 60.0, 150)
    assert Y.shape == (K, 150, dmp.n_dims)
    D, B = dmp.n_dims, dmp.n_basis
    tau = thetas[:, -1].copy()
    tau[1] = dmp.config.tau_min
    Y2 = dmp.rollout(
        1.0 / 60.0,
        150,
        weights=thetas[:, : D * B].reshape(K, D, B),
        goal=thetas[:, D * B : D * B + D],
        tau=tau,
    )[0]
    np.testing.assert_array_equal(Y, Y2)
    assert np.all(np.isfinite(Y))
    with pytest.raises(ConfigError):
        dmp.rollout_params(thetas[:, :-1], 1.0 / 60.0, 10)


def test_to_dict_from_dict_round_trip_exact():
    t, y = seven_joint_demo(2.0, 60.0)
    dmp = DMP.fit(t, y, DMPConfig(n_basis=20, overlap=0.1))
    d = dmp.to_dict()
    back = DMP.from_dict(json.loads(json.dumps(d)))
    assert back.config == dmp.config
    for name in ("y0", "goal", "weights", "amplitude"):
        np.testing.assert_array_equal(getattr(back, name), getattr(dmp, name))
    assert back.tau == dmp.tau
    assert back.to_dict() == d
    np.testing.assert_array_equal(back.rollout(0.02, 50)[0], dmp.rollout(0.02, 50)[0])
    with pytest.raises(ConfigError):
        DMP.from_dict({**d, "config": {**d["config"], "n_basis": 0}})
    with pytest.raises(ConfigError):
        DMP.from_dict({k: v for k, v in d.items() if k != "weights"})


def test_instances_are_immutable():
    dmp = DMP.zeros(np.zeros(2), np.ones(2), 1.0)
    with pytest.raises(ValueError):
        dmp.goal[0] = 5.0
    theta = dmp.get_params()
    theta[:] = 9.0  # a copy: does not touch the DMP
    np.testing.assert_array_equal(dmp.weights, 0.0)


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"n_basis": 0}, "n_basis"),
        ({"n_basis": 2.5}, "n_basis"),
        ({"alpha_z": -1.0}, "alpha_z"),
        ({"alpha_x": -4.6}, "alpha_x"),
        ({"beta_z": 0.0}, "beta_z"),
        ({"overlap": 1.5}, "overlap"),
        ({"overlap": 0.0}, "overlap"),
        ({"regularization": -1e-3}, "regularization"),
        ({"alpha_z": float("nan")}, "alpha_z"),
        ({"fit_method": "magic"}, "fit_method"),
        ({"tau_min": 0.0}, "tau_min"),
    ],
)
def test_bad_config_raises(kwargs, field):
    with pytest.raises(ConfigError) as info:
        DMPConfig(**kwargs)
    assert info.value.field == field


def test_bad_inputs_raise():
    dmp = DMP.zeros(np.zeros(3), np.ones(3), 1.0)
    with pytest.raises(ConfigError):
        dmp.rollout(0.0, 10)
    with pytest.raises(ConfigError):
        dmp.rollout(0.01, 0)
    with pytest.raises(ConfigError):
        dmp.rollout(0.01, 10, goal=np.ones(4))
    with pytest.raises(ConfigError):
        dmp.rollout(0.01, 10, goal=np.ones((2, 3)), tau=np.ones(3))  # K mismatch
    with pytest.raises(ConfigError):
        dmp.rollout(0.01, 10, tau=-1.0)
    t = np.linspace(0, 1, 20)
    with pytest.raises(ConfigError):
        DMP.fit(t[::-1], np.zeros((20, 2)))
    with pytest.raises(ConfigError):
        DMP.fit(t, np.zeros((19, 2)))


# ------------------------------------------------------------------------------------------------
# optional cross-check against movement_primitives (not a dependency; skipped when absent)
# ------------------------------------------------------------------------------------------------


def test_cross_check_movement_primitives():
    mp_dmp = pytest.importorskip("movement_primitives.dmp")
    duration, hz = 2.0, 100.0
    t = np.arange(int(duration * hz) + 1) / hz
    s = t / duration
    # every joint moves start -> goal so that its (g - y0) scaling is well-posed
    y = np.stack([0.2 + 0.8 * _min_jerk(s), -0.5 - 0.6 * _min_jerk(s) ** 2], axis=1)
    ours = DMP.fit(t, y).rollout(1.0 / hz, t.size)[0][0]
    theirs_dmp = mp_dmp.DMP(n_dims=2, execution_time=duration, dt=1.0 / hz, n_weights_per_dim=32, int_dt=1e-3)
    theirs_dmp.imitate(t, y)
    theirs_dmp.configure(start_y=y[0], goal_y=y[-1])
    try:
        _, theirs = theirs_dmp.open_loop(step_function="euler")
    except TypeError:  # older releases have no step_function argument
        _, theirs = theirs_dmp.open_loop()
    n = min(len(theirs), len(ours))
    assert rmse(ours, y) < 5e-3
    assert rmse(theirs[:n], ours[:n]) < 2e-2

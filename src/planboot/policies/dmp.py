r"""Batched discrete Dynamic Movement Primitives (Ijspeert et al. 2013 form).

A DMP over ``D`` joints is ``D`` independent second-order systems that share one phase variable.
Time convention used throughout this module: **``tau`` is the movement duration in seconds** (not a
speed multiplier). With ``t`` the time since the start of the movement,

.. math::

    x(t) = \exp(-\alpha_x t / \tau)

    \tau \dot z = \alpha_z (\beta_z (g - y) - z) + f(x)

    \tau \dot y = z

    f_d(x) = a_d \, x \, \frac{\sum_b \psi_b(x) w_{d,b}}{\sum_b \psi_b(x)},
    \qquad \psi_b(x) = \exp(-h_b (x - c_b)^2)

so the velocity is :math:`\dot y = z/\tau` and the acceleration
:math:`\ddot y = (\alpha_z(\beta_z(g-y) - z) + f) / \tau^2`. With :math:`\alpha_x = 4.6` the phase
has decayed to :math:`x(\tau) \approx 0.01` at the nominal end of the movement; afterwards it keeps
decaying and the spring-damper (critically damped for :math:`\beta_z = \alpha_z/4`) settles at ``g``.

The forcing amplitude :math:`a_d` is a *fixed* per-joint constant (the demonstration's range
``max - min`` of joint ``d``, floored at ``DMPConfig.min_amplitude``), not the usual
:math:`g_d - y_{0,d}`: the latter vanishes for a joint that returns to its start and such a joint
would then be reproduced as a flat line. A consequence is that changing the goal only moves the
attractor; the shape of the forcing term is not rescaled.

Kernel centres are spaced evenly in *time*, :math:`c_b = \exp(-\alpha_x t_b/\tau)` with
:math:`t_b = b\,\tau/(B-1)`, which is independent of :math:`\tau`: :math:`c_b = \exp(-\alpha_x
b/(B-1))`. Widths are set so that a kernel has decayed to ``overlap`` at its neighbour's centre,
:math:`h_b = -\ln(\mathrm{overlap}) / (c_{b+1} - c_b)^2` (the last kernel reuses the previous
spacing).

The numeric core is a set of pure functions on arrays (``phase``, ``kernel_centres``,
``kernel_widths``, ``normalized_basis``, ``forcing_term``, ``demo_derivatives``, ``fit_weights``,
``integrate``); :class:`DMP` is a thin immutable wrapper holding parameters.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from planboot import exact
from planboot.errors import ConfigError
from planboot.policies.settings import FIT_METHODS

__all__ = [
    "DMPConfig",
    "DMP",
    "phase",
    "kernel_centres",
    "kernel_widths",
    "normalized_basis",
    "kernel_activations",
    "forcing_term",
    "demo_derivatives",
    "fit_weights",
    "integrate",
    "auto_substeps",
]

_DERIVATIVE_METHODS = ("spline", "gradient")
_DICT_FORMAT = "planboot.dmp"
_DICT_VERSION = 1
# normalized_basis: a kernel sum below this is recomputed shifted by its largest log-activation
_TINY_SUM = 1e-250


# --------------------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DMPConfig:
    """Hyper-parameters of a DMP (shared by all joints).

    Attributes
    ----------
    n_basis:
        Number ``B`` of Gaussian kernels per joint (the paper uses 32 in simulation).
    alpha_z, beta_z:
        Spring-damper gains; ``beta_z = alpha_z / 4`` is critically damped.
    alpha_x:
        Phase decay rate; ``x(tau) = exp(-alpha_x)`` (4.6 gives about 0.01).
    overlap:
        Value, in ``(0, 1)``, that a kernel takes at its neighbour's centre. Smaller is narrower.
    regularization:
        Ridge term (``>= 0``) of the forcing-term regression, relative to the mean diagonal of the
        normal equations (see :func:`fit_weights`): independent of amplitude, duration and sample
        rate.
    fit_method:
        ``"ridge"`` (default): one regularised least-squares problem per joint on the normalised
        kernels (best reproduction). ``"lwr"``: classic locally weighted regression, one weighted
        scalar regression per kernel (Ijspeert et al. 2013, eq. 2.14).
    min_amplitude:
        Floor on the per-joint forcing amplitude (demo range), in the joint's units.
    tau_min:
        Smallest duration (s) accepted by :meth:`DMP.with_params` / :meth:`DMP.rollout_params`;
        sampled durations below it are clipped up to it.
    max_step:
        Largest RK4 step (s). :meth:`DMP.rollout` splits each output interval ``dt`` into
        ``ceil(dt / max_step)`` equal substeps unless told otherwise. Because the count depends
        only on ``dt`` and this value, a batched rollout equals a loop of single rollouts.
    """

    n_basis: int = 32
    alpha_z: float = 25.0
    beta_z: float = 6.25
    alpha_x: float = 4.6
    overlap: float = 0.05
    regularization: float = 1e-6
    fit_method: str = "ridge"
    min_amplitude: float = 1e-2
    tau_min: float = 0.05
    max_step: float = 1.0 / 240.0

    def __post_init__(self) -> None:
        if isinstance(self.n_basis, bool) or not isinstance(self.n_basis, (int, np.integer)):
            raise ConfigError("n_basis", self.n_basis, "an integer >= 1")
        if self.n_basis < 1:
            raise ConfigError("n_basis", self.n_basis, "an integer >= 1")
        for name in ("alpha_z", "beta_z", "alpha_x", "min_amplitude", "tau_min", "max_step"):
            _check_positive(name, getattr(self, name))
        _check_real("overlap", self.overlap)
        if not 0.0 < float(self.overlap) < 1.0:
            raise ConfigError("overlap", self.overlap, "a number in the open interval (0, 1)")
        _check_real("regularization", self.regularization)
        if not float(self.regularization) >= 0.0:
            raise ConfigError("regularization", self.regularization, "a finite number >= 0")
        if self.fit_method not in FIT_METHODS:
            raise ConfigError("fit_method", self.fit_method, f"one of {FIT_METHODS}")


def _check_real(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ConfigError(name, value, "a finite real number")
    if not math.isfinite(float(value)):
        raise ConfigError(name, value, "a finite real number")


def _check_positive(name: str, value: Any) -> None:
    _check_real(name, value)
    if not float(value) > 0.0:
        raise ConfigError(name, value, "a finite number > 0")


# --------------------------------------------------------------------------------------------------
# functional core
# --------------------------------------------------------------------------------------------------


def phase(t: np.ndarray, tau: np.ndarray | float, alpha_x: float) -> np.ndarray:
    r"""Canonical-system phase :math:`x(t) = \exp(-\alpha_x t / \tau)`.

    Parameters
    ----------
    t, tau:
        Time since the start (s) and movement duration (s); broadcast against each other.
    alpha_x:
        Decay rate.

    Returns
    -------
    numpy.ndarray
        Phase in ``(0, 1]`` for ``t >= 0``, of the broadcast shape of ``t`` and ``tau``.
    """
    return exact.exp(-alpha_x * np.asarray(t, dtype=float) / np.asarray(tau, dtype=float))


def kernel_centres(n_basis: int, alpha_x: float) -> np.ndarray:
    r"""Kernel centres spaced evenly in time over ``[0, tau]``.

    :math:`c_b = \exp(-\alpha_x\, b / (B - 1))` for :math:`b = 0..B-1` (``[1.0]`` when ``B = 1``),
    i.e. the phase at :math:`t_b = b\tau/(B-1)`, which does not depend on :math:`\tau`.

    Returns
    -------
    numpy.ndarray
        Shape ``(B,)``, decreasing from 1 to :math:`e^{-\alpha_x}`.
    """
    if n_basis == 1:
        return np.ones(1)
    return exact.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))


def kernel_widths(centres: np.ndarray, overlap: float) -> np.ndarray:
    r"""Kernel widths such that :math:`\psi_b(c_{b+1}) = \mathrm{overlap}`.

    :math:`h_b = -\ln(\mathrm{overlap}) / (c_{b+1} - c_b)^2`; the last kernel uses the spacing to
    its predecessor. A single kernel gets :math:`h = 1` (the normalised basis is then identically 1).

    Returns
    -------
    numpy.ndarray
        Shape ``(B,)``, positive.
    """
    centres = np.asarray(centres, dtype=float)
    if centres.size == 1:
        return np.ones(1)
    gaps = np.diff(centres)
    gaps = np.append(gaps, gaps[-1])
    return -math.log(overlap) / gaps**2


def kernel_activations(x: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r"""Kernel activations :math:`\psi_b(x) = \exp(-h_b (x - c_b)^2)` and their sum over ``b``.

    Where every kernel underflows (the sum falls below ``_TINY_SUM``), that point's activations
    are scaled by :math:`1/\max_b \psi_b` (computed in log space), so that ``psi / total`` is still
    the normalised basis. Shapes ``S + (B,)`` and ``S + (1,)``.
    """
    x = np.asarray(x, dtype=float)[..., None]
    # in place on one buffer: this runs on (samples x time x kernels) arrays in every rollout
    psi = np.subtract(x, centres)
    np.square(psi, out=psi)
    psi *= -widths
    exact.exp(psi, out=psi)
    total = psi.sum(axis=-1, keepdims=True)
    bad = ~(total > _TINY_SUM)
    if bad.any():
        rows = np.nonzero(bad[..., 0])
        lp = -widths * (x[rows] - centres) ** 2
        lp -= lp.max(axis=-1, keepdims=True)
        psi[rows] = exact.exp(lp)
        total[rows] = psi[rows].sum(axis=-1, keepdims=True)
    return psi, total


def normalized_basis(x: np.ndarray, centres: np.ndarray, widths: np.ndarray) -> np.ndarray:
    r"""Normalised kernel activations :math:`\psi_b(x) / \sum_j \psi_j(x)`.

    :math:`\psi_b(x) = \exp(-h_b (x - c_b)^2)`. It stays finite (and sums to one) even where every
    raw kernel underflows (see :func:`kernel_activations`).

    Parameters
    ----------
    x:
        Phase values, any shape ``S``.
    centres, widths:
        Shape ``(B,)``.

    Returns
    -------
    numpy.ndarray
        Shape ``S + (B,)``; sums to 1 over the last axis.
    """
    psi, total = kernel_activations(x, centres, widths)
    psi /= total
    return psi


def forcing_term(
    x: np.ndarray,
    weights: np.ndarray,
    amplitude: np.ndarray,
    centres: np.ndarray,
    widths: np.ndarray,
) -> np.ndarray:
    r"""Forcing term :math:`f_d(x) = a_d\, x \sum_b \bar\psi_b(x) w_{d,b}`.

    :math:`\bar\psi` is :func:`normalized_basis`.

    Parameters
    ----------
    x:
        Phase, shape ``S``.
    weights:
        Shape ``(..., D, B)``, broadcastable against ``S`` on the leading axes.
    amplitude:
        Shape ``(..., D)``, broadcastable against ``S + (D,)``.

    Returns
    -------
    numpy.ndarray
        Shape ``broadcast(S, weights.shape[:-2]) + (D,)``.
    """
    x = np.asarray(x, dtype=float)
    phi = normalized_basis(x, centres, widths)
    # einsum (not BLAS's @): its bits do not depend on the CPU's BLAS kernels (planboot.exact)
    weighted = np.einsum("...db,...b->...d", np.asarray(weights, dtype=float), phi)
    return np.asarray(amplitude, dtype=float) * x[..., None] * weighted


def demo_derivatives(t: np.ndarray, y: np.ndarray, method: str = "spline") -> tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of a sampled demonstration.

    Parameters
    ----------
    t:
        Shape ``(T,)``, strictly increasing.
    y:
        Shape ``(T, D)``.
    method:
        ``"spline"``: derivatives of the interpolating quintic spline (cubic when ``T < 6``), exact
        for polynomials up to that degree; ``"gradient"``: second-order central finite differences
        applied twice (:func:`numpy.gradient` with one-sided second-order ends).

    Returns
    -------
    (yd, ydd):
        Both shape ``(T, D)``.
    """
    if method == "spline":
        k = 5 if t.size >= 6 else min(3, t.size - 1)
        spline = _interp_spline(np.asarray(t, dtype=float), np.asarray(y, dtype=float), k)
        return spline.derivative(1)(t), spline.derivative(2)(t)
    if method == "gradient":
        yd = np.gradient(y, t, axis=0, edge_order=2)
        ydd = np.gradient(yd, t, axis=0, edge_order=2)
        return yd, ydd
    raise ConfigError("derivatives", method, f"one of {_DERIVATIVE_METHODS}")


def _interp_spline(x: np.ndarray, y: np.ndarray, k: int):
    """The interpolating spline of degree ``k`` through ``(x, y)`` with not-a-knot ends: the spline
    ``scipy.interpolate.make_interp_spline(x, y, k)`` builds, to round-off, but solved without LAPACK.

    scipy solves the collocation system with LAPACK's banded ``gbsv``, whose BLAS kernels (scipy's
    OpenBLAS, picked by the CPU) change its last bits (``bench/blas_kernels.py``). The collocation
    matrix of B-splines at sites satisfying Schoenberg-Whitney is totally positive, so Gaussian
    elimination without pivoting is stable (de Boor, *A Practical Guide to Splines*, XIII); here it
    runs over the band in a fixed order, with numpy's element-wise operations only.
    """
    from scipy.interpolate import BSpline  # scipy is imported only where splines are built

    if k % 2 == 1:  # the knots of scipy's _not_a_knot
        inner = x[(k + 1) // 2 : x.size - (k + 1) // 2]
    else:
        inner = ((x[1:] + x[:-1]) / 2)[k // 2 : x.size - 1 - k // 2]
    knots = np.r_[(x[0],) * (k + 1), inner, (x[-1],) * (k + 1)]
    a = BSpline.design_matrix(x, knots, k).toarray()  # (n, n), banded
    n = x.size
    rows, cols = np.nonzero(a)
    lower, upper = int(np.max(rows - cols)), int(np.max(cols - rows))
    c = np.array(y, dtype=float, copy=True).reshape(n, -1)
    for i in range(n):  # forward elimination within the band
        end = min(n, i + upper + 1)
        for r in range(i + 1, min(n, i + lower + 1)):
            if a[r, i] != 0.0:
                f = a[r, i] / a[i, i]
                a[r, i:end] = a[r, i:end] - f * a[i, i:end]
                c[r] = c[r] - f * c[i]
    for i in reversed(range(n)):  # back substitution, each sum in index order
        s = c[i]
        for j in range(i + 1, min(n, i + upper + 1)):
            s = s - a[i, j] * c[j]
        c[i] = s / a[i, i]
    return BSpline(knots, c.reshape((n,) + y.shape[1:]), k, axis=0)


def _time_weights(t: np.ndarray) -> np.ndarray:
    """Trapezoid quadrature weights over ``t`` normalised to sum to one."""
    gaps = np.diff(t)
    q = np.zeros_like(t)
    q[:-1] += 0.5 * gaps
    q[1:] += 0.5 * gaps
    return q / q.sum()


def fit_weights(
    t: np.ndarray,
    y: np.ndarray,
    yd: np.ndarray,
    ydd: np.ndarray,
    goal: np.ndarray,
    tau: float,
    amplitude: np.ndarray,
    centres: np.ndarray,
    widths: np.ndarray,
    alpha_z: float,
    beta_z: float,
    alpha_x: float,
    regularization: float,
    method: str = "ridge",
) -> np.ndarray:
    r"""Regress the forcing-term weights from one demonstration.

    The target force is what the transformation system needs to reproduce the demo,

    .. math:: f^*_{t,d} = \tau^2 \ddot y_{t,d} - \alpha_z(\beta_z(g_d - y_{t,d}) - \tau \dot y_{t,d}),

    and the features are :math:`s_{t,d} = a_d x_t` (``x_t = exp(-alpha_x t/tau)``) times the
    normalised kernels. With trapezoid time weights :math:`q_t` (summing to one):

    * ``"ridge"``: for each joint :math:`w_d = \arg\min_w \sum_t q_t (s_{t,d}\bar\psi(x_t)^\top w -
      f^*_{t,d})^2 + \lambda_d \|w\|^2`, solved as
      :math:`(G_d + \lambda_d I) w_d = \Phi_d^\top Q f^*_d` with :math:`G_d = \Phi_d^\top Q \Phi_d`
      (rows of :math:`\Phi_d` are :math:`s_{t,d}\bar\psi(x_t)`).
    * ``"lwr"``: for each kernel separately
      :math:`w_{d,b} = \sum_t q_t \psi_b(x_t) s_{t,d} f^*_{t,d} / (D_{d,b} + \lambda_d)`,
      :math:`D_{d,b} = \sum_t q_t \psi_b(x_t) s_{t,d}^2`.

    The ridge term is relative, :math:`\lambda_d = \lambda \cdot \mathrm{tr}(G_d)/B` (resp.
    :math:`\lambda \cdot \mathrm{mean}_b D_{d,b}`), so it is invariant to the joint's amplitude,
    the duration and the sample rate. Late kernels have features ~:math:`x(\tau)^2 \approx 10^{-4}`
    times smaller than early ones, so ``regularization`` must stay well below that (default 1e-6)
    or the end of the movement is shrunk towards the spring-damper's.

    Parameters
    ----------
    t:
        Shape ``(T,)``, time since the start of the demo (``t[0] == 0``).
    y, yd, ydd:
        Shape ``(T, D)``.
    goal, amplitude:
        Shape ``(D,)``.

    Returns
    -------
    numpy.ndarray
        Weights, shape ``(D, B)``.
    """
    x = phase(t, tau, alpha_x)  # (T,)
    f_target = tau**2 * ydd - alpha_z * (beta_z * (goal - y) - tau * yd)  # (T, D)
    q = _time_weights(t)  # (T,)
    s = x[:, None] * amplitude  # (T, D)
    n_basis = centres.size
    if method == "ridge":
        phi = normalized_basis(x, centres, widths)  # (T, B)
        gram = np.einsum("t,tb,tc->bc", q * x**2, phi, phi)  # (B, B), without amplitude
        diag_scale = amplitude**2 * np.trace(gram) / n_basis  # (D,) mean diagonal of each Gram
        lhs = amplitude[:, None, None] ** 2 * gram + (regularization * diag_scale)[:, None, None] * np.eye(n_basis)
        rhs = np.einsum("t,td,tb->db", q, s * f_target, phi)  # (D, B)
        return np.stack([exact.solve_spd(lhs_d, rhs_d) for lhs_d, rhs_d in zip(lhs, rhs, strict=True)])
    if method == "lwr":
        psi = exact.exp(-widths * (x[:, None] - centres) ** 2)  # (T, B)
        num = np.einsum("t,tb,td->db", q, psi, s * f_target)
        den = np.einsum("t,tb,td->db", q, psi, s**2)
        den = den + regularization * den.mean(axis=1, keepdims=True)
        return num / den
    raise ConfigError("fit_method", method, f"one of {FIT_METHODS}")


def auto_substeps(dt: float, max_step: float) -> int:
    """Number of RK4 substeps per output interval: ``max(1, ceil(dt / max_step))``."""
    return max(1, int(math.ceil(dt / max_step - 1e-9)))


def _rk4_step(
    y: np.ndarray,
    z: np.ndarray,
    u: tuple,
    inv_tau: np.ndarray,
    h: float,
    alpha_z: float,
    beta_z: float,
) -> tuple[np.ndarray, np.ndarray]:
    r"""One classic RK4 step of :math:`\dot y = z/\tau`, :math:`\dot z = (u - \alpha_z\beta_z y -
    \alpha_z z)/\tau` with the input ``u = (u(t), u(t + h/2), u(t + h))``."""

    def zdot(y_: np.ndarray, z_: np.ndarray, u_: np.ndarray) -> np.ndarray:
        return (u_ - alpha_z * beta_z * y_ - alpha_z * z_) * inv_tau

    k1y, k1z = z * inv_tau, zdot(y, z, u[0])
    y2, z2 = y + 0.5 * h * k1y, z + 0.5 * h * k1z
    k2y, k2z = z2 * inv_tau, zdot(y2, z2, u[1])
    y3, z3 = y + 0.5 * h * k2y, z + 0.5 * h * k2z
    k3y, k3z = z3 * inv_tau, zdot(y3, z3, u[1])
    y4, z4 = y + h * k3y, z + h * k3z
    k4y, k4z = z4 * inv_tau, zdot(y4, z4, u[2])
    return (
        y + (h / 6.0) * (k1y + 2.0 * k2y + 2.0 * k3y + k4y),
        z + (h / 6.0) * (k1z + 2.0 * k2z + 2.0 * k3z + k4z),
    )


def _rk4_linear_map(inv_tau: np.ndarray, h: float, alpha_z: float, beta_z: float) -> tuple[np.ndarray, np.ndarray]:
    r"""The RK4 step as the linear map it is: ``(y', z') = M (y, z) + G u``.

    The DMP's transformation system is linear in its state and in the input :math:`u = \alpha_z
    \beta_z g + f`, so one RK4 step is exactly :math:`s' = M s + G_0 u(t) + G_{1/2} u(t+h/2) + G_1
    u(t+h)`. ``M`` and ``G`` are read off by stepping the unit vectors with :func:`_rk4_step`.

    Returns
    -------
    (M, G):
        ``M`` of shape ``(2, 2, K)`` (``M[i, j]`` is state ``i``'s coefficient on state ``j``,
        states ``(y, z)``) and ``G`` of shape ``(2, 3, K)`` (state ``i``'s coefficient on input
        stage ``j``).
    """
    one, zero = np.ones_like(inv_tau), np.zeros_like(inv_tau)
    no_input = (zero, zero, zero)
    columns = [
        _rk4_step(one, zero, no_input, inv_tau, h, alpha_z, beta_z),
        _rk4_step(zero, one, no_input, inv_tau, h, alpha_z, beta_z),
    ]
    M = np.array([[columns[0][0], columns[1][0]], [columns[0][1], columns[1][1]]])
    stages = []
    for j in range(3):
        u = tuple(one if i == j else zero for i in range(3))
        stages.append(_rk4_step(zero, zero, u, inv_tau, h, alpha_z, beta_z))
    G = np.array([[stages[j][0] for j in range(3)], [stages[j][1] for j in range(3)]])
    return M, G


def integrate(
    y0: np.ndarray,
    goal: np.ndarray,
    tau: np.ndarray,
    weights: np.ndarray,
    amplitude: np.ndarray,
    centres: np.ndarray,
    widths: np.ndarray,
    alpha_z: float,
    beta_z: float,
    alpha_x: float,
    dt: float,
    n_steps: int,
    substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Integrate ``K`` DMPs from rest with classic RK4, vectorised over samples and joints.

    State :math:`(y, z)` per sample and joint, starting at :math:`(y_0, 0)`;

    .. math::

        \dot y = z / \tau, \qquad
        \dot z = (\alpha_z(\beta_z(g - y) - z) + f(x(t))) / \tau.

    The phase is evaluated in closed form at every RK4 stage time. Each output interval ``dt`` is
    split into ``substeps`` equal RK4 steps.

    How it is fast: the system is linear in ``(y, z)`` and in :math:`u = \alpha_z\beta_z g + f`, so
    an RK4 step is a fixed 2 × 2 map plus a weighted sum of ``u`` at the stage times
    (:func:`_rk4_linear_map`), and ``substeps`` steps compose into one map per output interval.
    Everything that depends on the forcing term is computed for all time steps at once (in chunks
    that bound memory); the only Python loop left is the two-term recurrence over output steps. This
    is the same RK4 arithmetic reordered: it agrees with stepping :func:`_rk4_step` to round-off
    (``tests/policies/test_dmp.py`` checks 1e-12).

    Parameters
    ----------
    y0, goal:
        Shape ``(K, D)``.
    tau:
        Shape ``(K,)``, durations (s), positive.
    weights:
        Shape ``(K, D, B)``.
    amplitude:
        Shape ``(D,)`` or ``(K, D)``.
    dt, n_steps:
        Output samples are at ``t = i * dt`` for ``i = 0..n_steps-1``.

    Returns
    -------
    (y, yd, ydd):
        Each shape ``(K, n_steps, D)``; ``yd = z/tau`` and ``ydd`` is the right-hand side of the
        dynamics at the sample, ``(alpha_z(beta_z(g-y) - z) + f)/tau**2``.
    """
    n_samples, n_dims = y0.shape
    n_basis = centres.size
    h = dt / substeps
    inv_tau = 1.0 / np.asarray(tau, dtype=float)  # (K,)

    # One substep: s' = M s + G u. An output interval of S substeps: s' = M^S s + sum_j C_j u_j over
    # its 2S + 1 half-step grid points u_j, with C_j the coefficients of u_j summed over the substeps
    # that use it (substep m reads grid points 2m, 2m+1, 2m+2 through G, then M^(S-1-m) carries it on).
    M, G = _rk4_linear_map(inv_tau, h, alpha_z, beta_z)
    C = np.zeros((2, 2 * substeps + 1, n_samples))
    carry = np.broadcast_to(np.eye(2)[:, :, None], M.shape)
    for m in reversed(range(substeps)):  # carry = M^(S-1-m)
        C[:, 2 * m : 2 * m + 3] += np.einsum("ijk,jlk->ilk", carry, G)
        carry = np.einsum("ijk,jlk->ilk", carry, M)
    m_yy, m_yz, m_zy, m_zz = (carry[i, j][:, None] for i in range(2) for j in range(2))  # M^S, (K, 1)
    C = C[:, :, :, None, None]  # (2, 2S + 1, K, 1, 1): broadcast over time and joints

    # (samples, time, joints) throughout, the layout of the result
    y_out = np.empty((n_samples, n_steps, n_dims))
    z_out = np.empty_like(y_out)
    u_out = np.empty_like(y_out)  # u at the output samples, for ydd
    y = np.array(y0, dtype=float, copy=True)
    z = np.zeros_like(y)
    spring = (alpha_z * beta_z * goal)[:, None, :]  # (K, 1, D)
    weights_t = np.swapaxes(weights, 1, 2)  # (K, B, D)

    half_per_step = 2 * substeps
    chunk_steps = max(1, int(2_000_000 // max(1, half_per_step * n_samples * (n_basis + n_dims))))
    i = 0
    while i < n_steps:
        i_end = min(n_steps, i + chunk_steps)
        # the input on the half-step grid t_j = j*h/2, from this chunk's first sample up to the
        # first sample of the next chunk (the last step of a chunk integrates up to it)
        j0, j1 = i * half_per_step, i_end * half_per_step
        t_half = np.arange(j0, j1 + 1) * (0.5 * h)  # (J,)
        x = exact.exp(-alpha_x * inv_tau[:, None] * t_half)  # (K, J)
        psi, total = kernel_activations(x, centres, widths)  # (K, J, B), (K, J, 1)
        u = np.einsum("kjb,kbd->kjd", psi, weights_t)  # (K, J, D): sum_b psi_b w_b, normalised next; not BLAS
        u *= (x[..., None] / total) * amplitude
        u += spring
        u_out[:, i:i_end] = u[:, :-1:half_per_step]

        # the summed input of each output interval, for all of this chunk's intervals at once
        n = i_end - i
        p_y = np.zeros((n_samples, n, n_dims))
        p_z = np.zeros_like(p_y)
        for j in range(2 * substeps + 1):
            u_j = u[:, j : j + n * half_per_step : half_per_step]
            p_y += C[0, j] * u_j
            p_z += C[1, j] * u_j

        for k in range(n):
            y_out[:, i + k] = y
            z_out[:, i + k] = z
            y, z = m_yy * y + m_yz * z + p_y[:, k], m_zy * y + m_zz * z + p_z[:, k]
        i = i_end

    inv = inv_tau[:, None, None]
    return y_out, z_out * inv, (u_out - alpha_z * beta_z * y_out - alpha_z * z_out) * inv**2


# --------------------------------------------------------------------------------------------------
# class wrapper
# --------------------------------------------------------------------------------------------------


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float, copy=True)
    a.setflags(write=False)
    return a


class DMP:
    r"""``n_dims`` independent DMPs coupled only through the phase.

    ``tau`` is the movement **duration** in seconds: :math:`x = \exp(-\alpha_x t/\tau)`,
    :math:`\tau\dot z = \alpha_z(\beta_z(g-y)-z) + f(x)`, :math:`\tau\dot y = z`, with
    :math:`f_d(x) = a_d\, x \sum_b \psi_b(x) w_{d,b} / \sum_b \psi_b(x)` and a fixed per-joint
    amplitude :math:`a_d` (see the module docstring). Halving ``tau`` plays the same movement twice
    as fast. Rollouts start at rest at ``y0``.

    Instances are immutable (arrays are read-only copies); use :meth:`with_params` or the
    constructor to derive new ones.

    Attributes
    ----------
    config:
        :class:`DMPConfig`.
    y0, goal:
        Shape ``(D,)``: start and goal.
    tau:
        Duration (s).
    weights:
        Shape ``(D, B)``.
    amplitude:
        Shape ``(D,)``: forcing amplitude per joint.

    The policy-search parameter vector is ``[weights.ravel() (D*B), goal (D), tau (1)]``.
    """

    def __init__(
        self,
        config: DMPConfig,
        y0: np.ndarray,
        goal: np.ndarray,
        tau: float,
        weights: np.ndarray,
        amplitude: np.ndarray,
    ):
        if not isinstance(config, DMPConfig):
            raise ConfigError("config", config, "a DMPConfig")
        y0 = np.asarray(y0, dtype=float)
        if y0.ndim != 1 or y0.size < 1 or not np.all(np.isfinite(y0)):
            raise ConfigError("y0", y0.shape, "a finite 1-D array with at least one joint")
        n_dims = y0.size
        goal = np.asarray(goal, dtype=float)
        if goal.shape != (n_dims,) or not np.all(np.isfinite(goal)):
            raise ConfigError("goal", goal.shape, f"a finite array of shape ({n_dims},)")
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (n_dims, config.n_basis) or not np.all(np.isfinite(weights)):
            raise ConfigError("weights", weights.shape, f"a finite array of shape ({n_dims}, {config.n_basis})")
        amplitude = np.asarray(amplitude, dtype=float)
        if amplitude.shape != (n_dims,) or not np.all(np.isfinite(amplitude)):
            raise ConfigError("amplitude", amplitude.shape, f"a finite array of shape ({n_dims},)")
        _check_positive("tau", tau)
        self.config = config
        self.y0 = _frozen(y0)
        self.goal = _frozen(goal)
        self.tau = float(tau)
        self.weights = _frozen(weights)
        self.amplitude = _frozen(amplitude)
        self._centres = _frozen(kernel_centres(config.n_basis, config.alpha_x))
        self._widths = _frozen(kernel_widths(self._centres, config.overlap))

    # ---------------------------------------------------------------- construction
    @classmethod
    def fit(
        cls,
        t: np.ndarray,
        y: np.ndarray,
        config: DMPConfig = DMPConfig(),
        derivatives: str = "spline",
    ) -> DMP:
        """Fit a DMP to one demonstration.

        ``y0 = y[0]``, ``goal = y[-1]``, ``tau = t[-1] - t[0]``, ``amplitude = max(y) - min(y)`` per
        joint (floored at ``config.min_amplitude``); weights by :func:`fit_weights` with
        ``config.fit_method``. The demo should start at rest (rollouts start with zero velocity)
        and end at rest: a demo that ends with non-zero acceleration leaves the forcing term
        active at ``t = tau``, and the rollout overshoots the goal slightly before settling.

        Parameters
        ----------
        t:
            Shape ``(T,)``, strictly increasing sample times (s), ``T >= 3``.
        y:
            Shape ``(T, D)`` (or ``(T,)`` for one joint).
        derivatives:
            ``"spline"`` or ``"gradient"``; see :func:`demo_derivatives`.
        """
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        if t.ndim != 1 or t.size < 3:
            raise ConfigError("t", t.shape, "a 1-D array of at least 3 sample times")
        if y.ndim != 2 or y.shape[0] != t.size or y.shape[1] < 1:
            raise ConfigError("y", y.shape, f"an array of shape ({t.size}, D) with D >= 1")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
            raise ConfigError("y", "non-finite values", "finite sample times and positions")
        if not np.all(np.diff(t) > 0):
            raise ConfigError("t", "not strictly increasing", "strictly increasing sample times")
        if derivatives not in _DERIVATIVE_METHODS:
            raise ConfigError("derivatives", derivatives, f"one of {_DERIVATIVE_METHODS}")
        t = t - t[0]
        tau = float(t[-1])
        yd, ydd = demo_derivatives(t, y, derivatives)
        y0 = y[0].copy()
        goal = y[-1].copy()
        amplitude = np.maximum(y.max(axis=0) - y.min(axis=0), config.min_amplitude)
        centres = kernel_centres(config.n_basis, config.alpha_x)
        widths = kernel_widths(centres, config.overlap)
        weights = fit_weights(
            t,
            y,
            yd,
            ydd,
            goal,
            tau,
            amplitude,
            centres,
            widths,
            config.alpha_z,
            config.beta_z,
            config.alpha_x,
            config.regularization,
            config.fit_method,
        )
        return cls(config, y0, goal, tau, weights, amplitude)

    @classmethod
    def zeros(cls, y0: np.ndarray, goal: np.ndarray, tau: float, config: DMPConfig = DMPConfig()) -> DMP:
        """A DMP with zero weights and unit amplitude (a plain critically damped reach)."""
        y0 = np.atleast_1d(np.asarray(y0, dtype=float))
        return cls(
            config,
            y0,
            np.atleast_1d(goal),
            tau,
            np.zeros((y0.size, config.n_basis)),
            np.ones(y0.size),
        )

    # ---------------------------------------------------------------- properties
    @property
    def n_dims(self) -> int:
        """Number of joints ``D``."""
        return int(self.y0.size)

    @property
    def n_basis(self) -> int:
        """Number of kernels per joint ``B``."""
        return int(self.config.n_basis)

    @property
    def n_params(self) -> int:
        """Length of the policy-search parameter vector, ``D*B + D + 1``."""
        return self.n_dims * self.n_basis + self.n_dims + 1

    @property
    def centres(self) -> np.ndarray:
        """Kernel centres in phase, shape ``(B,)``."""
        return self._centres

    @property
    def widths(self) -> np.ndarray:
        """Kernel widths ``h_b``, shape ``(B,)``."""
        return self._widths

    def __repr__(self) -> str:
        return (
            f"DMP(n_dims={self.n_dims}, n_basis={self.n_basis}, tau={self.tau:g}, "
            f"y0={np.array2string(self.y0, precision=3)}, "
            f"goal={np.array2string(self.goal, precision=3)})"
        )

    # ---------------------------------------------------------------- basis
    def basis(self, x: np.ndarray) -> np.ndarray:
        r"""Normalised activations :math:`\psi_b(x)/\sum_j\psi_j(x)`, shape ``x.shape + (B,)``."""
        return normalized_basis(x, self._centres, self._widths)

    def basis_activation_over_time(self, dt: float, n_steps: int) -> np.ndarray:
        r"""Phase-weighted activation :math:`x(t_i)\,\psi_b(x(t_i))/\sum_j\psi_j(x(t_i))`.

        At ``t_i = i*dt`` under this DMP's ``tau``; shape ``(n_steps, B)``. Row ``i`` is how much a
        unit change of weight ``b`` moves the (amplitude-normalised) forcing term at step ``i``;
        its mean over rows (``.mean(axis=0)``) is a per-parameter scale for exploration noise
        (late kernels have roughly ``x(tau) ~ 0.01`` times the effect of early ones).
        """
        _check_positive("dt", dt)
        x = phase(np.arange(int(n_steps)) * dt, self.tau, self.config.alpha_x)
        return x[:, None] * self.basis(x)

    # ---------------------------------------------------------------- rollouts
    def rollout(
        self,
        dt: float,
        n_steps: int,
        weights: np.ndarray | None = None,
        goal: np.ndarray | None = None,
        tau: np.ndarray | float | None = None,
        y0: np.ndarray | None = None,
        substeps: int | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Integrate a batch of ``K`` rollouts from rest.

        Parameters
        ----------
        dt, n_steps:
            Output samples at ``t = i*dt``, ``i = 0..n_steps-1``; ``y[:, 0] = y0``. The horizon may
            exceed ``tau``: the phase keeps decaying and the system settles at the goal.
        weights:
            ``(K, D, B)`` or ``(D, B)``; default this DMP's weights.
        goal, y0:
            ``(K, D)`` or ``(D,)``; default this DMP's.
        tau:
            ``(K,)`` or scalar duration(s), positive; default this DMP's.
        substeps:
            RK4 steps per ``dt``; default ``ceil(dt / config.max_step)``.

        ``K`` is the common leading size of the batched overrides (1 if none is batched).

        Returns
        -------
        (y, yd, ydd):
            Each shape ``(K, n_steps, D)``.
        """
        _check_positive("dt", dt)
        if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 1:
            raise ConfigError("n_steps", n_steps, "an integer >= 1")
        n_steps = int(n_steps)
        D, B = self.n_dims, self.n_basis

        w = self.weights if weights is None else np.asarray(weights, dtype=float)
        g = self.goal if goal is None else np.asarray(goal, dtype=float)
        s = np.asarray(self.tau if tau is None else tau, dtype=float)
        y_start = self.y0 if y0 is None else np.asarray(y0, dtype=float)

        if w.shape != (D, B) and not (w.ndim == 3 and w.shape[1:] == (D, B)):
            raise ConfigError("weights", w.shape, f"shape ({D}, {B}) or (K, {D}, {B})")
        for name, arr in (("goal", g), ("y0", y_start)):
            if arr.shape != (D,) and not (arr.ndim == 2 and arr.shape[1] == D):
                raise ConfigError(name, arr.shape, f"shape ({D},) or (K, {D})")
        if s.ndim > 1:
            raise ConfigError("tau", s.shape, "a scalar or shape (K,)")
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ConfigError("tau", s, "positive finite duration(s)")

        sizes = {a.shape[0] for a, nd in ((w, 3), (g, 2), (y_start, 2), (s, 1)) if a.ndim == nd}
        if len(sizes) > 1:
            raise ConfigError("K", sorted(sizes), "one common batch size across overrides")
        K = sizes.pop() if sizes else 1

        w = np.broadcast_to(w, (K, D, B))
        g = np.broadcast_to(g, (K, D))
        y_start = np.broadcast_to(y_start, (K, D))
        s = np.broadcast_to(s, (K,))
        for name, arr in (("weights", w), ("goal", g), ("y0", y_start)):
            if not np.all(np.isfinite(arr)):
                raise ConfigError(name, "non-finite values", "finite values")

        if substeps is None:
            substeps = auto_substeps(dt, self.config.max_step)
        elif isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ConfigError("substeps", substeps, "an integer >= 1")
        c = self.config
        return integrate(
            y_start,
            g,
            s,
            w,
            self.amplitude,
            self._centres,
            self._widths,
            c.alpha_z,
            c.beta_z,
            c.alpha_x,
            float(dt),
            n_steps,
            int(substeps),
        )

    # ---------------------------------------------------------------- parameter vector
    def param_blocks(self) -> dict[str, slice]:
        """Slices of the flat parameter vector.

        ``{"weights_0": ..., ..., "weights_{D-1}": ..., "goal": ..., "tau": ...}``, in that order;
        ``weights_d`` covers joint ``d``'s ``B`` weights.
        """
        D, B = self.n_dims, self.n_basis
        blocks = {f"weights_{d}": slice(d * B, (d + 1) * B) for d in range(D)}
        blocks["goal"] = slice(D * B, D * B + D)
        blocks["tau"] = slice(D * B + D, D * B + D + 1)
        return blocks

    def get_params(self) -> np.ndarray:
        """Flat parameter vector ``[weights.ravel(), goal, tau]`` (a new writable array)."""
        return np.concatenate([self.weights.ravel(), self.goal, [self.tau]])

    def _split_params(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        D, B, P = self.n_dims, self.n_basis, self.n_params
        thetas = np.asarray(thetas, dtype=float)
        if thetas.ndim != 2 or thetas.shape[1] != P:
            raise ConfigError("thetas", thetas.shape, f"shape (K, {P}) = (K, D*B + D + 1)")
        if not np.all(np.isfinite(thetas)):
            raise ConfigError("thetas", "non-finite values", "finite parameters")
        weights = thetas[:, : D * B].reshape(-1, D, B)
        goal = thetas[:, D * B : D * B + D]
        tau = np.maximum(thetas[:, -1], self.config.tau_min)
        return weights, goal, tau

    def with_params(self, theta: np.ndarray) -> DMP:
        """New DMP with parameters from a flat vector (length ``D*B + D + 1``).

        Same ``y0``, amplitude and config. ``tau`` is clipped up to ``config.tau_min``.
        """
        theta = np.asarray(theta, dtype=float)
        if theta.ndim != 1:
            raise ConfigError("theta", theta.shape, f"a flat vector of length {self.n_params}")
        weights, goal, tau = self._split_params(theta[None, :])
        return DMP(self.config, self.y0, goal[0], float(tau[0]), weights[0], self.amplitude)

    def rollout_params(
        self, thetas: np.ndarray, dt: float, n_steps: int, substeps: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Roll out ``K`` parameter vectors ``thetas`` (shape ``(K, P)``, or ``(P,)`` for K = 1).

        Durations are clipped up to ``config.tau_min``. Returns ``(y, yd, ydd)`` like
        :meth:`rollout`, each ``(K, n_steps, D)``.
        """
        thetas = np.asarray(thetas, dtype=float)
        if thetas.ndim == 1:
            thetas = thetas[None, :]
        weights, goal, tau = self._split_params(thetas)
        return self.rollout(dt, n_steps, weights=weights, goal=goal, tau=tau, substeps=substeps)

    # ---------------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        """Plain JSON-able data (floats round-trip exactly through :mod:`json`)."""
        return {
            "format": _DICT_FORMAT,
            "version": _DICT_VERSION,
            "config": asdict(self.config),
            "y0": self.y0.tolist(),
            "goal": self.goal.tolist(),
            "tau": self.tau,
            "weights": self.weights.tolist(),
            "amplitude": self.amplitude.tolist(),
        }

    @classmethod
    def from_dict(cls, d: dict) -> DMP:
        """Inverse of :meth:`to_dict`."""
        if not isinstance(d, dict):
            raise ConfigError("dmp", type(d).__name__, "a dict produced by DMP.to_dict")
        if d.get("format", _DICT_FORMAT) != _DICT_FORMAT:
            raise ConfigError("format", d.get("format"), repr(_DICT_FORMAT))
        if d.get("version", _DICT_VERSION) != _DICT_VERSION:
            raise ConfigError("version", d.get("version"), str(_DICT_VERSION))
        missing = [k for k in ("config", "y0", "goal", "tau", "weights", "amplitude") if k not in d]
        if missing:
            raise ConfigError("dmp", f"missing {missing}", "all keys written by DMP.to_dict")
        known = {f.name for f in fields(DMPConfig)}
        unknown = sorted(set(d["config"]) - known)
        if unknown:
            raise ConfigError("config", unknown, f"keys among {sorted(known)}")
        config = DMPConfig(**d["config"])
        return cls(config, d["y0"], d["goal"], d["tau"], d["weights"], d["amplitude"])

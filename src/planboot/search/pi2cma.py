r"""PI²-CMA: path-integral policy improvement with covariance matrix adaptation.

This is the update rule of Stulp & Sigaud (2012), "Path integral policy improvement with covariance
matrix adaptation" (ICML), written so that it knows nothing of robots or DMPs. It searches a flat
parameter vector :math:`\theta \in \mathbb{R}^P` that is organised in named :class:`Block` s (for a
DMP: one block of basis-function weights per joint, one block of goals, one block for the speed τ),
and it takes costs as arrays. The caller samples with :meth:`PI2CMA.ask`, runs the rollouts, and
hands the per-time-step costs back to :meth:`PI2CMA.tell`.

Sampling
    :math:`\theta_k = \theta + \epsilon_k`, :math:`\epsilon_k \sim \mathcal{N}(0, \Sigma)`,
    k = 1..K, with :math:`\Sigma` block-diagonal (one full matrix per block). The exploration is
    constant over a rollout. The noise-free evaluation rollout (the current mean) is the caller's
    business and is not one of the K samples.

Update (per block, all blocks from the same K rollouts)
    1. cost-to-go :math:`S_{k,i} = \sum_{j \ge i} c_{k,j}` (:func:`cost_to_go`);
    2. probabilities :math:`P_{k,i} = \operatorname{softmax}_k\big(-h\,(S_{k,i} - \min_l S_{l,i}) /
       (\max_l S_{l,i} - \min_l S_{l,i})\big)` (:func:`pi2_probabilities`);
    3. per-rollout weights :math:`w_k` (:func:`rollout_weights`): for a ``per_step`` block
       (PI² proper) :math:`w_k = \sum_i T_i P_{k,i}` with :math:`T_i = (N - i) / \sum_j (N - j)`
       (:func:`time_weights`); otherwise (PI^BB, for parameters such as the goal and τ that act on
       the whole trajectory) :math:`w_k = P_{k,0}`, i.e. weighting by the total cost only;
    4. :math:`\theta^{new} = \sum_k w_k \theta_k`, :math:`\Sigma^{new} = \sum_k w_k (\theta_k -
       \theta)(\theta_k - \theta)^T` (:func:`update_gaussian`);
    5. optionally blended with the old covariance (``covariance_learning_rate``, default 1: not
       blended), then :math:`\Sigma^{new}` is clamped between ``covariance_floor`` and
       ``covariance_ceiling`` times the initial covariance (:func:`clamp_covariance`).

Why per-rollout weights are exact
    PI² computes one update per time step, :math:`\theta^{new}_i = \sum_k P_{k,i}\theta_k` (and
    likewise :math:`\Sigma^{new}_i`), and averages them over time with the weights :math:`T_i`.
    Because the exploration :math:`\epsilon_k` is constant over the rollout,
    :math:`\sum_i T_i \sum_k P_{k,i} \theta_k = \sum_k (\sum_i T_i P_{k,i}) \theta_k =
    \sum_k w_k \theta_k`, and the same for the covariance: the time average collapses exactly to
    one weight per rollout.

Bounds on the covariance
    PI²-CMA's covariance estimate collapses without a lower bound. Here the bound is applied to the
    eigenvalues of the covariance *whitened by the initial diagonal*, :math:`W = D_0^{-1/2} \Sigma
    D_0^{-1/2}` with :math:`D_0 = \operatorname{diag}(\Sigma_0)`: the eigenvalues of W are clipped
    to ``[covariance_floor, covariance_ceiling]``. For the usual diagonal initial covariance this
    means exactly ``floor * Σ0 <= Σ <= ceiling * Σ0`` (in the Loewner order), and parameters or
    blocks whose initial exploration differs by orders of magnitude (the DMP weights of early and
    late basis functions, goals in radians, τ in seconds) are each bounded relative to their own
    start. The default ceiling is ``inf``: the exploration may grow beyond its initial size, as
    PI²-CMA's covariance estimate does on a slope (the weighted samples lie further out than Σ
    predicts). A finite ceiling (1: never beyond the initial size) guards against a blow-up when a few
    rollouts dominate. For a *correlated* initial covariance the bounds are still relative to its
    diagonal (so a ceiling of 1 also caps the initial correlations).

Frozen parameters
    A parameter whose initial variance is 0 (for instance a whole goal or τ block that is not to be
    optimised) is frozen: it is never perturbed, its mean never changes, and its variance stays 0.

Failed rollouts
    A rollout with any non-finite cost (NaN, +inf or -inf, e.g. a simulation that blew up) is
    treated as the worst finite outcome: each of its per-step costs is replaced by the largest
    finite cost of that time step over the valid rollouts, so its cost-to-go is the worst at every
    step and it gets the smallest weight (``exp(-h)`` relative to the best rollout, ~4.5e-5 for h =
    10). If every rollout failed, nothing is updated. NaN never reaches the mean or the covariance.

Randomness comes only from the ``numpy.random.Generator`` passed to :meth:`PI2CMA.ask`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from planboot import exact
from planboot.errors import ConfigError

__all__ = [
    "PI2CMAConfig",
    "Block",
    "PI2CMA",
    "cost_to_go",
    "pi2_probabilities",
    "time_weights",
    "rollout_weights",
    "update_gaussian",
    "clamp_covariance",
    "sanitize_costs",
]


# --------------------------------------------------------------------------------------------------
# Configuration and blocks
# --------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PI2CMAConfig:
    """Settings of :class:`PI2CMA`.

    Parameters
    ----------
    n_rollouts:
        K, the number of exploration rollouts per update (>= 2). The noise-free evaluation rollout
        is the caller's and is not counted here.
    eliteness:
        h in the softmax of :func:`pi2_probabilities` (> 0, finite). The best rollout of a time step
        is ``exp(h)`` times as likely as the worst.
    covariance_floor:
        Lower bound on the eigenvalues of the covariance whitened by the initial diagonal, i.e. a
        fraction of the initial covariance (>= 0). Without a positive floor the exploration
        collapses.
    covariance_ceiling:
        Upper bound, same convention (> 0, >= ``covariance_floor``; ``inf``, the default, for none:
        Stulp & Sigaud's update, free to widen the search where the cost landscape rewards it).
        1 means "never explore more than at the start".
    adapt_covariance:
        ``True``: PI²-CMA. ``False``: plain PI² with the initial exploration kept fixed.
    covariance_learning_rate:
        λ in (0, 1]: the new covariance is ``(1 - λ) Σ_old + λ Σ_estimate`` before clamping. 1 (the
        default) is Stulp & Sigaud's update. With few rollouts per dimension the weighted estimate
        is nearly rank-deficient (a handful of rollouts carry the weight) and collapses onto the
        floor in a few updates; λ ≈ 0.5 keeps it better conditioned (an addition, as in dmpbbo's
        covariance adaptation updater).
    """

    n_rollouts: int = 10
    eliteness: float = 10.0
    covariance_floor: float = 0.01
    covariance_ceiling: float = math.inf
    adapt_covariance: bool = True
    covariance_learning_rate: float = 1.0

    def __post_init__(self) -> None:
        k = self.n_rollouts
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 2:
            raise ConfigError("n_rollouts", k, "an integer >= 2")
        h = self.eliteness
        if not _is_real(h) or not math.isfinite(h) or h <= 0:
            raise ConfigError("eliteness", h, "a finite number > 0")
        lo = self.covariance_floor
        if not _is_real(lo) or not math.isfinite(lo) or lo < 0:
            raise ConfigError("covariance_floor", lo, "a finite number >= 0 (fraction of the initial)")
        hi = self.covariance_ceiling
        if not _is_real(hi) or math.isnan(hi) or hi <= 0:
            raise ConfigError("covariance_ceiling", hi, "a number > 0 or inf (fraction of the initial)")
        if lo > hi:
            raise ConfigError("covariance_floor", lo, f"a value <= covariance_ceiling ({hi!r})")
        if not isinstance(self.adapt_covariance, (bool, np.bool_)):
            raise ConfigError("adapt_covariance", self.adapt_covariance, "True or False")
        lr = self.covariance_learning_rate
        if not _is_real(lr) or not math.isfinite(lr) or not 0 < lr <= 1:
            raise ConfigError("covariance_learning_rate", lr, "a number in (0, 1]")


def _is_real(x: object) -> bool:
    real = isinstance(x, (int, float, np.integer, np.floating))
    return real and not isinstance(x, (bool, np.bool_))


@dataclass
class Block:
    """A named, contiguous part of the flat parameter vector.

    Parameters
    ----------
    name:
        Unique name (e.g. ``"weights_0"``, ``"goal"``, ``"tau"``).
    index:
        Slice into the flat parameter vector (step 1).
    per_step:
        ``True``: weight rollouts by the time-step cost-to-go averaged over time (PI² proper; for
        parameters whose effect is local in time, like DMP shape weights). ``False``: weight by the
        total cost only (PI^BB; for parameters that act on the whole trajectory, like the goal and
        τ).
    """

    name: str
    index: slice
    per_step: bool = True

    @property
    def size(self) -> int:
        """Number of parameters in the block (needs explicit start and stop)."""
        return int(self.index.stop) - int(self.index.start)


# --------------------------------------------------------------------------------------------------
# Pure functions
# --------------------------------------------------------------------------------------------------


def cost_to_go(costs: np.ndarray) -> np.ndarray:
    r"""Cost-to-go of each rollout at each time step.

    .. math:: S_{k,i} = \sum_{j=i}^{N-1} c_{k,j}

    Parameters
    ----------
    costs:
        (K, N) per-time-step costs, terminal cost folded into the last column.

    Returns
    -------
    numpy.ndarray
        (K, N); column 0 is the total cost of each rollout.
    """
    c = np.asarray(costs, dtype=float)
    if c.ndim != 2:
        raise ValueError(f"costs must be (K, N); got shape {c.shape}")
    return np.cumsum(c[:, ::-1], axis=1)[:, ::-1]


def pi2_probabilities(costs_to_go: np.ndarray, eliteness: float = 10.0) -> np.ndarray:
    r"""Probability of each rollout at each time step, from its cost-to-go.

    .. math:: P_{k,i} = \frac{\exp(-h\,\bar S_{k,i})}{\sum_l \exp(-h\,\bar S_{l,i})}, \qquad
              \bar S_{k,i} = \frac{S_{k,i} - \min_l S_{l,i}}{\max_l S_{l,i} - \min_l S_{l,i}}

    When all rollouts have the same cost-to-go at step i (max == min) the column is uniform, 1/K.

    Parameters
    ----------
    costs_to_go:
        (K, N) finite cost-to-go, see :func:`cost_to_go`.
    eliteness:
        h > 0.

    Returns
    -------
    numpy.ndarray
        (K, N), every column sums to 1.
    """
    s = np.asarray(costs_to_go, dtype=float)
    if s.ndim != 2:
        raise ValueError(f"costs_to_go must be (K, N); got shape {s.shape}")
    if not np.all(np.isfinite(s)):
        raise ValueError("costs_to_go must be finite (see sanitize_costs)")
    lo = s.min(axis=0)
    hi = s.max(axis=0)
    with np.errstate(over="ignore"):
        span = hi - lo
    if not np.all(np.isfinite(span)):  # huge costs of both signs: rescale (P is scale invariant)
        scale = np.max(np.abs(s))
        s = s / scale
        lo, hi = s.min(axis=0), s.max(axis=0)
        span = hi - lo
    flat = span <= 0.0
    safe = np.where(flat, 1.0, span)
    x = np.where(flat, 0.0, (s - lo) / safe)  # in [0, 1]; 0 everywhere on flat columns
    e = exact.exp(-float(eliteness) * x)  # best rollout has e == 1, so the sum is >= 1
    return e / e.sum(axis=0, keepdims=True)


def time_weights(n_steps: int) -> np.ndarray:
    r"""Weights of the per-time-step updates in PI²'s time average.

    .. math:: T_i = \frac{N - i}{\sum_{j=0}^{N-1} (N - j)} = \frac{2 (N - i)}{N (N + 1)},
              \quad i = 0..N-1

    Early steps weigh more: their cost-to-go covers more of the trajectory.
    """
    n = int(n_steps)
    if n < 1:
        raise ValueError(f"n_steps must be >= 1; got {n_steps}")
    t = np.arange(n, 0, -1, dtype=float)
    return t / t.sum()


def rollout_weights(probabilities: np.ndarray, per_step: bool) -> np.ndarray:
    r"""Collapse the (K, N) probabilities to one weight per rollout.

    .. math:: w_k = \sum_i T_i P_{k,i} \ \text{(per_step)}, \qquad
              w_k = P_{k,0} \ \text{(otherwise)}

    With exploration constant over the rollout, averaging the per-time-step updates of PI² with the
    weights :math:`T_i` is exactly the same as one update with these weights.

    Returns
    -------
    numpy.ndarray
        (K,), non-negative, sums to 1.
    """
    p = np.asarray(probabilities, dtype=float)
    if p.ndim != 2:
        raise ValueError(f"probabilities must be (K, N); got shape {p.shape}")
    w = exact.matmul(p, time_weights(p.shape[1])) if per_step else p[:, 0].copy()
    return w / w.sum()


def update_gaussian(
    samples: np.ndarray,
    weights: np.ndarray,
    mean: np.ndarray,
    adapt_covariance: bool = True,
) -> tuple[np.ndarray, np.ndarray | None]:
    r"""Reward-weighted mean and covariance of the samples.

    .. math:: \theta^{new} = \sum_k w_k \theta_k, \qquad
              \Sigma^{new} = \sum_k w_k (\theta_k - \theta)(\theta_k - \theta)^T

    The covariance is taken about the *old* mean θ (as in PI²-CMA, not about the new one). The mean
    is computed as :math:`\theta + \sum_k w_k (\theta_k - \theta)`, equal for weights summing to 1
    and exact when all samples equal the mean.

    Parameters
    ----------
    samples:
        (K, n) samples θ_k.
    weights:
        (K,) weights summing to 1.
    mean:
        (n,) old mean θ.
    adapt_covariance:
        If False the covariance is not computed and ``None`` is returned in its place.

    Returns
    -------
    (mean_new, cov_new)
        (n,) and (n, n) (or ``None``).
    """
    x = np.asarray(samples, dtype=float)
    w = np.asarray(weights, dtype=float)
    m = np.asarray(mean, dtype=float)
    eps = x - m
    mean_new = m + exact.matmul(w, eps)
    if not adapt_covariance:
        return mean_new, None
    cov = exact.matmul((eps * w[:, None]).T, eps)
    return mean_new, 0.5 * (cov + cov.T)


def clamp_covariance(
    covariance: np.ndarray,
    initial_diagonal: np.ndarray,
    floor: float,
    ceiling: float,
    factor: np.ndarray | None = None,
) -> np.ndarray:
    r"""Clamp a covariance between fractions of the initial one, in initially-whitened coordinates.

    .. math:: W = D_0^{-1/2} \Sigma D_0^{-1/2} = V \Lambda V^T, \qquad
              \Sigma' = D_0^{1/2} V \operatorname{clip}(\Lambda, \text{floor}, \text{ceiling})
              V^T D_0^{1/2}

    with :math:`D_0` the diagonal of the initial covariance. For a diagonal initial covariance
    :math:`\Sigma_0` this gives floor·Σ0 ⪯ Σ' ⪯ ceiling·Σ0. Coordinates with a zero initial variance
    are frozen: their rows and columns of the result are 0.

    Parameters
    ----------
    covariance:
        (n, n) symmetric matrix.
    initial_diagonal:
        (n,) diagonal of the initial covariance, >= 0.
    floor, ceiling:
        Bounds on the whitened eigenvalues, 0 <= floor <= ceiling.
    factor:
        Optional (K, n) F with ``covariance`` = :math:`F^T F` (the K weighted samples of
        :func:`update_gaussian`). Then W = :math:`G^T G` has rank <= K, and its eigenvectors of
        non-zero eigenvalue are :math:`G^T q / \sqrt{\mu}` for the eigenpairs (μ, q) of the K × K
        matrix :math:`G G^T`, so that
        :math:`\operatorname{clip}(W) = z I + \sum (\operatorname{clip}(\mu) - z)/\mu\; G^T q q^T G`
        with z the clipped 0: the same matrix, from an eigendecomposition of K × K instead of
        n × n (``planboot.exact.eigh``'s cost grows with n³ in Python-level rounds).

    Returns
    -------
    numpy.ndarray
        (n, n) symmetric positive semi-definite matrix.
    """
    c = np.asarray(covariance, dtype=float)
    d0 = np.asarray(initial_diagonal, dtype=float)
    out = np.zeros_like(c)
    active = d0 > 0
    if not np.any(active):
        return out
    s = np.sqrt(d0[active])
    if factor is not None:
        g = np.asarray(factor, dtype=float)[:, active] / s  # (K, n_active), W = G^T G
        mu, q = exact.eigh(exact.matmul(g, g.T))
        keep = mu > np.finfo(float).eps * g.shape[0] * max(float(mu[-1]), 0.0)
        y = exact.matmul(g.T, q[:, keep])  # (n_active, r): sqrt(mu) times W's eigenvectors
        z = float(np.clip(0.0, floor, ceiling))  # what the null space's eigenvalues clip to
        coef = (np.clip(mu[keep], floor, ceiling) - z) / mu[keep]
        w = exact.matmul(y * coef, y.T) + z * np.eye(s.size)
    else:
        w = c[np.ix_(active, active)] / np.outer(s, s)
        w = 0.5 * (w + w.T)
        lam, vec = exact.eigh(w)
        lam = np.clip(lam, floor, ceiling)
        w = exact.matmul(vec * lam, vec.T)
    sub = w * np.outer(s, s)
    out[np.ix_(active, active)] = 0.5 * (sub + sub.T)
    return out


def sanitize_costs(costs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Replace failed rollouts by the worst finite outcome.

    A rollout (row) with any non-finite entry is invalid. Each of its entries is set to the largest
    finite cost of that column among the valid rollouts, so its cost-to-go is the worst (possibly
    tied) at every time step.

    Returns
    -------
    (costs, valid)
        Finite (K, N) costs (a copy) and the (K,) boolean mask of valid rollouts. If no rollout is
        valid the returned costs are all 0 and ``valid`` is all False.
    """
    c = np.array(costs, dtype=float)
    valid = np.all(np.isfinite(c), axis=1)
    if np.all(valid):
        return c, valid
    if not np.any(valid):
        return np.zeros_like(c), valid
    worst = c[valid].max(axis=0)
    c[~valid] = worst
    return c, valid


def _sqrt_psd(cov: np.ndarray) -> np.ndarray:
    """A with A Aᵀ = cov, for a symmetric PSD cov: the Cholesky factor of the rows and columns of
    positive variance, or, where that is singular, an eigen-decomposition (so singular cov is fine)."""
    cov = 0.5 * (cov + cov.T)
    act = np.diag(cov) > 0
    out = np.zeros_like(cov)
    try:
        out[np.ix_(act, act)] = exact.cholesky(cov[np.ix_(act, act)])
        return out
    except np.linalg.LinAlgError:
        lam, vec = exact.eigh(cov)
        return vec * np.sqrt(np.clip(lam, 0.0, None))


# --------------------------------------------------------------------------------------------------
# The optimiser
# --------------------------------------------------------------------------------------------------


class PI2CMA:
    """PI²-CMA over a flat parameter vector split into :class:`Block` s.

    Parameters
    ----------
    mean:
        (P,) initial mean θ.
    covariance:
        Initial block-diagonal covariance, given as a (P, P) matrix (entries outside the blocks must
        be 0), a (P,) vector of variances, a sequence of per-block matrices (or variance vectors) in
        the order of ``blocks``, or a mapping block name -> matrix (or variances). Each block's
        matrix must be symmetric positive semi-definite; a parameter with variance 0 is frozen
        (never explored or changed), so a block of zeros is simply not optimised.
    blocks:
        Blocks that tile ``[0, P)`` exactly (any order, no gaps, no overlaps), with unique names.
    config:
        :class:`PI2CMAConfig`.

    Attributes
    ----------
    mean:
        (P,) current mean.
    n_updates:
        Number of successful :meth:`tell` calls.
    """

    def __init__(
        self,
        mean: np.ndarray,
        covariance: np.ndarray | Sequence[np.ndarray] | Mapping[str, np.ndarray],
        blocks: Sequence[Block],
        config: PI2CMAConfig | None = None,
    ) -> None:
        self.config = PI2CMAConfig() if config is None else config
        if not isinstance(self.config, PI2CMAConfig):
            raise ConfigError("config", type(self.config).__name__, "a PI2CMAConfig")
        m = np.array(mean, dtype=float)
        if m.ndim != 1 or m.size == 0:
            raise ConfigError("mean", f"array of shape {m.shape}", "a non-empty 1-D array")
        if not np.all(np.isfinite(m)):
            raise ConfigError("mean", "array with non-finite entries", "finite values")
        self.n_params = m.size
        self.blocks = _normalise_blocks(blocks, self.n_params)
        self._cov = _split_covariance(covariance, self.blocks, self.n_params)
        self._initial_cov = [c.copy() for c in self._cov]
        self._initial_diag = [np.diag(c).copy() for c in self._cov]
        self.mean = m
        self.n_updates = 0

    # -- inspection --------------------------------------------------------------------------------

    def covariance(self) -> np.ndarray:
        """The full (P, P) block-diagonal covariance (a copy)."""
        out = np.zeros((self.n_params, self.n_params))
        for b, c in zip(self.blocks, self._cov):
            out[b.index, b.index] = c
        return out

    def initial_covariance(self) -> np.ndarray:
        """The full (P, P) initial covariance (a copy)."""
        out = np.zeros((self.n_params, self.n_params))
        for b, c in zip(self.blocks, self._initial_cov):
            out[b.index, b.index] = c
        return out

    def block_covariance(self, name: str) -> np.ndarray:
        """Current covariance of one block (a copy)."""
        for b, c in zip(self.blocks, self._cov):
            if b.name == name:
                return c.copy()
        raise KeyError(name)

    def entropy(self) -> float:
        r"""Differential entropy of the search distribution over the non-frozen parameters.

        .. math:: H = \tfrac12 \log\det(2 \pi e\, \Sigma_a)

        (``-inf`` if the covariance of the active parameters is singular, possible with a zero
        floor).
        """
        h = 0.0
        for c, d0 in zip(self._cov, self._initial_diag):
            a = d0 > 0
            if np.any(a):
                sign, logdet = np.linalg.slogdet(2.0 * np.pi * np.e * c[np.ix_(a, a)])
                h += 0.5 * logdet if sign > 0 else -np.inf
        return float(h)

    def sigma_summary(self) -> dict[str, float]:
        """Per block, the RMS exploration standard deviation sqrt(trace(Σ_b) / n_active)."""
        out = {}
        for b, c, d0 in zip(self.blocks, self._cov, self._initial_diag):
            n = int(np.count_nonzero(d0 > 0))
            out[b.name] = float(np.sqrt(np.trace(c) / n)) if n else 0.0
        return out

    # -- ask / tell --------------------------------------------------------------------------------

    def ask(self, rng: np.random.Generator, n: int | None = None) -> np.ndarray:
        """Draw exploration samples θ_k = θ + ε_k, ε_k ~ N(0, Σ) per block.

        Parameters
        ----------
        rng:
            The only source of randomness. One (n, P) block of standard normals is drawn per call,
            whatever the blocks or frozen parameters, so the stream does not depend on them.
        n:
            Number of samples; defaults to ``config.n_rollouts``.

        Returns
        -------
        numpy.ndarray
            (n, P) samples; frozen parameters equal the mean exactly.
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        k = self.config.n_rollouts if n is None else int(n)
        if k < 1:
            raise ValueError(f"n must be >= 1; got {n}")
        z = rng.standard_normal((k, self.n_params))
        out = np.repeat(self.mean[None, :], k, axis=0)
        for b, c, d0 in zip(self.blocks, self._cov, self._initial_diag):
            if not np.any(d0 > 0):
                continue
            a = _sqrt_psd(c)
            eps = exact.matmul(z[:, b.index], a.T)
            eps[:, d0 <= 0] = 0.0
            out[:, b.index] += eps
        return out

    def tell(self, samples: np.ndarray, costs: np.ndarray) -> dict:
        """Update mean and covariance from the rollouts' costs.

        Parameters
        ----------
        samples:
            (K, P) parameters the rollouts were run with (normally from :meth:`ask`; any finite
            values are accepted, e.g. clipped ones). Frozen parameters are ignored.
        costs:
            (K, N) per-time-step costs, terminal cost folded into the last column by the caller, or
            (K,) total costs (then N = 1 and per-step and total weighting coincide). Non-finite
            costs mark a rollout as failed (see the module docstring).

        Returns
        -------
        dict
            ``updated`` (bool; False only if every rollout failed), ``weights_per_step`` and
            ``weights_total`` (K,) the per-rollout weights of per_step and of total-cost blocks,
            ``probabilities`` (K, N), ``cost_min`` / ``cost_mean`` / ``cost_max`` of the total cost
            over valid rollouts, ``n_invalid``, ``effective_samples`` (1 / Σ w², per-step weights),
            ``entropy`` and ``sigma`` (per-block RMS std) after the update.
        """
        x = np.asarray(samples, dtype=float)
        c = np.asarray(costs, dtype=float)
        if c.ndim == 1:
            c = c[:, None]
        if x.ndim != 2 or x.shape[1] != self.n_params:
            raise ValueError(f"samples must be (K, {self.n_params}); got shape {x.shape}")
        if c.ndim != 2 or c.shape[0] != x.shape[0] or c.shape[1] < 1:
            raise ValueError(f"costs must be ({x.shape[0]}, N) or ({x.shape[0]},); got {c.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("samples must be finite")

        c, valid = sanitize_costs(c)
        n_invalid = int(np.count_nonzero(~valid))
        k = x.shape[0]
        if not np.any(valid):
            u = np.full(k, 1.0 / k)
            return self._info(False, u, u, np.full(c.shape, 1.0 / k), c, valid, n_invalid)

        s = cost_to_go(c)
        if not np.all(np.isfinite(s)):  # overflow of huge finite costs: P is scale invariant
            s = cost_to_go(c / np.max(np.abs(c)))
        p = pi2_probabilities(s, self.config.eliteness)
        w_step = rollout_weights(p, per_step=True)
        w_total = rollout_weights(p, per_step=False)

        cfg = self.config
        new_mean = self.mean.copy()
        for j, b in enumerate(self.blocks):
            d0 = self._initial_diag[j]
            active = d0 > 0
            if not np.any(active):
                continue
            w = w_step if b.per_step else w_total
            m_old = self.mean[b.index]
            m_new, cov = update_gaussian(x[:, b.index], w, m_old, cfg.adapt_covariance)
            m_new[~active] = m_old[~active]
            new_mean[b.index] = m_new
            if cov is not None:
                lr = float(cfg.covariance_learning_rate)
                factor = None  # cov = F^T F, rank <= K (see clamp_covariance)
                if lr < 1.0:
                    cov = (1.0 - lr) * self._cov[j] + lr * cov
                else:
                    factor = np.sqrt(w)[:, None] * (x[:, b.index] - m_old)
                self._cov[j] = clamp_covariance(cov, d0, cfg.covariance_floor, cfg.covariance_ceiling, factor)
        self.mean = new_mean
        self.n_updates += 1
        return self._info(True, w_step, w_total, p, c, valid, n_invalid)

    def _info(self, updated, w_step, w_total, p, c, valid, n_invalid) -> dict:
        total = c.sum(axis=1)[valid] if np.any(valid) else np.array([np.nan])
        return {
            "updated": bool(updated),
            "weights_per_step": w_step,
            "weights_total": w_total,
            "probabilities": p,
            "cost_min": float(np.min(total)),
            "cost_mean": float(np.mean(total)),
            "cost_max": float(np.max(total)),
            "n_invalid": n_invalid,
            "effective_samples": float(1.0 / np.sum(w_step**2)),
            "entropy": self.entropy(),
            "sigma": self.sigma_summary(),
        }

    # -- checkpoints -------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, np.ndarray]:
        """The search state as plain arrays (for ``numpy.savez``; no pickles).

        Keys: ``mean``, ``n_updates``, ``block_names``, ``block_bounds`` (n_blocks, 2) and, per
        block, ``covariance.<name>`` and ``initial_covariance.<name>``.
        """
        d: dict[str, np.ndarray] = {
            "mean": self.mean.copy(),
            "n_updates": np.array(self.n_updates, dtype=np.int64),
            "block_names": np.array([b.name for b in self.blocks], dtype=str),
            "block_bounds": np.array([[b.index.start, b.index.stop] for b in self.blocks], dtype=np.int64),
        }
        for b, c, c0 in zip(self.blocks, self._cov, self._initial_cov):
            d[f"covariance.{b.name}"] = c.copy()
            d[f"initial_covariance.{b.name}"] = c0.copy()
        return d

    def load_state_dict(self, d: Mapping[str, np.ndarray]) -> None:
        """Restore a :meth:`state_dict` exactly. The blocks must be this optimiser's."""
        names = [str(v) for v in np.asarray(d["block_names"]).reshape(-1)]
        bounds = np.asarray(d["block_bounds"]).reshape(-1, 2).tolist()
        mine = [b.name for b in self.blocks]
        my_bounds = [[b.index.start, b.index.stop] for b in self.blocks]
        if names != mine or bounds != my_bounds:
            raise ValueError(f"state has blocks {list(zip(names, bounds))}, optimiser has {list(zip(mine, my_bounds))}")
        mean = np.array(d["mean"], dtype=float)
        if mean.shape != (self.n_params,) or not np.all(np.isfinite(mean)):
            raise ValueError(f"state mean must be finite with shape ({self.n_params},)")
        cov, cov0 = [], []
        for b in self.blocks:
            c = np.array(d[f"covariance.{b.name}"], dtype=float)
            c0 = np.array(d[f"initial_covariance.{b.name}"], dtype=float)
            for arr in (c, c0):
                if arr.shape != (b.size, b.size) or not np.all(np.isfinite(arr)):
                    raise ValueError(f"state covariance of block {b.name!r} must be finite ({b.size}, {b.size})")
            cov.append(c)
            cov0.append(c0)
        self.mean = mean
        self._cov = cov
        self._initial_cov = cov0
        self._initial_diag = [np.diag(c0).copy() for c0 in cov0]
        self.n_updates = int(np.asarray(d["n_updates"]))


# --------------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------------


def _normalise_blocks(blocks: Sequence[Block], n_params: int) -> list[Block]:
    if isinstance(blocks, Block) or not isinstance(blocks, Sequence) or len(blocks) == 0:
        raise ConfigError("blocks", type(blocks).__name__, "a non-empty list of Block")
    out: list[Block] = []
    names: set[str] = set()
    for b in blocks:
        if not isinstance(b, Block):
            raise ConfigError("blocks", type(b).__name__, "Block instances")
        if not isinstance(b.name, str) or not b.name or b.name in names:
            raise ConfigError("blocks", b.name, "unique, non-empty string names")
        names.add(b.name)
        if not isinstance(b.index, slice):
            raise ConfigError(f"blocks[{b.name}].index", b.index, "a slice")
        start, stop, step = b.index.indices(n_params)
        if step != 1 or stop <= start:
            raise ConfigError(f"blocks[{b.name}].index", b.index, f"a non-empty step-1 slice of [0, {n_params})")
        if not isinstance(b.per_step, (bool, np.bool_)):
            raise ConfigError(f"blocks[{b.name}].per_step", b.per_step, "True or False")
        out.append(Block(b.name, slice(start, stop), bool(b.per_step)))
    pos = 0
    for b in sorted(out, key=lambda b: b.index.start):
        if b.index.start != pos:
            raise ConfigError(
                "blocks",
                [(x.name, x.index.start, x.index.stop) for x in out],
                f"slices that tile [0, {n_params}) with no gap or overlap",
            )
        pos = b.index.stop
    if pos != n_params:
        raise ConfigError(
            "blocks",
            [(x.name, x.index.start, x.index.stop) for x in out],
            f"slices that tile [0, {n_params}) with no gap or overlap",
        )
    return out


def _as_block_matrix(c: object, n: int, name: str) -> np.ndarray:
    a = np.array(c, dtype=float)
    if a.ndim == 1 and a.shape == (n,):
        a = np.diag(a)
    if a.shape != (n, n):
        raise ConfigError(f"covariance[{name}]", f"shape {a.shape}", f"({n}, {n}) matrix or ({n},) variances")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"covariance[{name}]", "non-finite entries", "finite values")
    scale = max(float(np.max(np.abs(a))), np.finfo(float).tiny)
    if np.max(np.abs(a - a.T)) > 1e-10 * scale:
        raise ConfigError(f"covariance[{name}]", "non-symmetric matrix", "a symmetric matrix")
    a = 0.5 * (a + a.T)
    d = np.diag(a)
    if np.any(d < 0):
        raise ConfigError(f"covariance[{name}]", "negative variances", "variances >= 0")
    frozen = d <= 0
    if np.any(a[frozen, :] != 0) or np.any(a[:, frozen] != 0):
        raise ConfigError(
            f"covariance[{name}]",
            "non-zero covariance of a zero-variance parameter",
            "zero rows/columns for parameters with zero variance",
        )
    if np.any(~frozen):
        act = ~frozen
        lam = np.linalg.eigvalsh(a[np.ix_(act, act)])
        if lam[0] < -1e-10 * max(lam[-1], 0.0):
            raise ConfigError(
                f"covariance[{name}]",
                f"min eigenvalue {lam[0]:.3g}",
                "a positive semi-definite matrix",
            )
    return a


def _split_covariance(covariance, blocks: list[Block], n_params: int) -> list[np.ndarray]:
    if isinstance(covariance, Mapping):
        missing = [b.name for b in blocks if b.name not in covariance]
        extra = [k for k in covariance if k not in {b.name for b in blocks}]
        if missing or extra:
            raise ConfigError("covariance", sorted(covariance), f"one entry per block {[b.name for b in blocks]}")
        return [_as_block_matrix(covariance[b.name], b.size, b.name) for b in blocks]
    if isinstance(covariance, (list, tuple)):
        if len(covariance) != len(blocks):
            raise ConfigError("covariance", f"{len(covariance)} matrices", f"{len(blocks)} (one per block)")
        return [_as_block_matrix(c, b.size, b.name) for c, b in zip(covariance, blocks)]
    a = np.array(covariance, dtype=float)
    if a.ndim == 1:
        if a.shape != (n_params,):
            raise ConfigError("covariance", f"shape {a.shape}", f"({n_params},) variances")
        return [_as_block_matrix(a[b.index], b.size, b.name) for b in blocks]
    if a.shape != (n_params, n_params):
        raise ConfigError("covariance", f"shape {a.shape}", f"({n_params}, {n_params}) block-diagonal matrix")
    mask = np.ones_like(a, dtype=bool)
    for b in blocks:
        mask[b.index, b.index] = False
    if np.any(a[mask] != 0):
        raise ConfigError("covariance", "non-zero entries between blocks", "a block-diagonal matrix")
    return [_as_block_matrix(a[b.index, b.index], b.size, b.name) for b in blocks]

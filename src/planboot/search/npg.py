r"""Natural policy gradient (Kakade 2002; the mjrl variant used by Rajeswaran et al. 2018).

The module knows nothing of robots: it works on *paths*, dicts of arrays

``"observations"`` ``(T, obs_dim)``, ``"actions"`` ``(T, act_dim)``, ``"rewards"`` ``(T,)`` and
optionally ``"t_frac"`` ``(T,)`` (time step / horizon, the value baseline's time feature; if absent,
``t / T`` of the path itself is used, so pass it explicitly when paths can end before the horizon).

One :meth:`NPG.update` is, top to bottom:

1. values :math:`V(s_t)` from the :class:`ValueBaseline` (fitted on earlier batches; 0 before the
   first fit);
2. GAE advantages :math:`\hat A_t` (:func:`compute_gae`), the value after the last step of a path
   taken as 0 (a path ends at a terminal state or at the horizon, where the time feature says that
   nothing is left to collect);
3. whitening :math:`\hat A \leftarrow (\hat A - \bar A)/\operatorname{std}(\hat A)` over the batch
   (:func:`whiten`; if the std is < 1e-8 the advantages are only centred, never divided by ~0);
4. surrogate gradient at :math:`\theta_{old}`,
   :math:`g = \nabla_\theta \frac{1}{N}\sum_i \frac{\pi_\theta(a_i|s_i)}{\pi_{old}(a_i|s_i)} \hat A_i
   = \frac{1}{N}\sum_i \nabla_\theta \log\pi_\theta(a_i|s_i)\,\hat A_i`;
5. :meth:`NPG.policy_gradient` hook (identity here; DAPG adds its demonstration term);
6. natural direction :math:`x \approx F^{-1} g` by ``cg_iters`` conjugate-gradient iterations from 0
   (:func:`conjugate_gradient`) with the Fisher-vector product
   :math:`Fv = \nabla^2_\theta \overline{KL}(\pi_{old}\|\pi_\theta)\big|_{\theta_{old}} v + \text{damping}\, v`
   (:func:`fisher_vector_product`);
7. step :math:`\theta \leftarrow \theta_{old} + \alpha x`, :math:`\alpha = \sqrt{\delta / g^\top x}`, no
   line search (so the quadratic model of the KL is :math:`\tfrac12\alpha^2 x^\top F x \approx
   \delta/2`); the step is skipped (and reported) if :math:`g^\top x \le 0`, or anything is not
   finite; then ``log_std`` is projected onto its floor;
8. the value baseline is fitted **after** the policy step on the Monte-Carlo discounted returns of
   the batch.

Nothing non-finite is ever written into the policy: the new parameter vector is checked before it is
set, and a failing check skips the step (``stats["skipped"] = True`` with a ``reason``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from planboot.errors import ConfigError
from planboot.policies.mlp import DTYPE, GaussianMLP, guard_std

__all__ = [
    "NPGConfig",
    "NPG",
    "ValueBaseline",
    "discounted_returns",
    "compute_gae",
    "paths_advantages",
    "whiten",
    "conjugate_gradient",
    "flat_grad",
    "diag_gaussian_kl",
    "policy_dist_params",
    "mean_kl",
    "make_fvp",
    "fisher_vector_product",
]


# ------------------------------------------------------------------------------------------------
# returns and advantages (numpy)
# ------------------------------------------------------------------------------------------------


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    r"""Reward-to-go :math:`G_t = \sum_{l \ge 0} \gamma^l r_{t+l}` of one path, ``(T,)`` float64."""
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    out = np.empty_like(r)
    acc = 0.0
    for t in range(r.shape[0] - 1, -1, -1):
        acc = r[t] + gamma * acc
        out[t] = acc
    return out


def compute_gae(rewards: np.ndarray, values: np.ndarray, gamma: float, lam: float) -> np.ndarray:
    r"""Generalised advantage estimate of one path (Schulman et al. 2016).

    .. math::

        \delta_t = r_t + \gamma V_{t+1} - V_t, \qquad
        \hat A_t = \sum_{l \ge 0} (\gamma\lambda)^l \delta_{t+l}.

    Parameters
    ----------
    rewards:
        ``(T,)``.
    values:
        ``(T+1,)`` (the last entry is the bootstrap value after the last step) or ``(T,)`` (the
        bootstrap value is 0: terminal state or end of the horizon).
    gamma, lam:
        Discount and GAE parameter. ``lam = 1`` gives :math:`G_t - V_t` (plus
        :math:`\gamma^{T-t} V_T`), ``lam = 0`` the TD residuals :math:`\delta_t`.
    """
    r = np.asarray(rewards, dtype=np.float64).reshape(-1)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    T = r.shape[0]
    if v.shape[0] == T:
        v = np.concatenate([v, [0.0]])
    elif v.shape[0] != T + 1:
        raise ValueError(f"values must have length T or T+1 (T={T}), got {v.shape[0]}")
    deltas = r + gamma * v[1:] - v[:-1]
    return discounted_returns(deltas, gamma * lam)


def paths_advantages(
    rewards: Sequence[np.ndarray], values: Sequence[np.ndarray], gamma: float, lam: float
) -> list[np.ndarray]:
    """:func:`compute_gae` on a list of paths (one rewards and one values array per path)."""
    if len(rewards) != len(values):
        raise ValueError("one values array per path is required")
    return [compute_gae(r, v, gamma, lam) for r, v in zip(rewards, values)]


def whiten(x: np.ndarray, eps: float = 1e-8) -> np.ndarray:
    """``(x - mean) / std``; if ``std < eps`` (or not finite) only ``x - mean`` (never NaN for finite x)."""
    x = np.asarray(x, dtype=np.float64)
    c = x - x.mean()
    s = float(c.std())
    if not math.isfinite(s) or s < eps:
        return c
    return c / s


# ------------------------------------------------------------------------------------------------
# linear algebra and autograd helpers (torch)
# ------------------------------------------------------------------------------------------------


def conjugate_gradient(
    Avp: Callable[[torch.Tensor], torch.Tensor],
    b: torch.Tensor,
    iters: int = 10,
    residual_tol: float = 1e-10,
) -> torch.Tensor:
    r"""Solve :math:`Ax = b` for symmetric positive-definite ``A`` given only ``Avp(v) = A v``.

    Starts from :math:`x_0 = 0`; runs at most ``iters`` iterations and stops early once the squared
    residual norm :math:`r^\top r` is below ``residual_tol`` (absolute), or if the curvature
    :math:`p^\top A p` along a search direction is not positive and finite (``A`` not SPD
    numerically): the last iterate is returned. ``b`` may be a numpy array (the result is then one
    too).
    """
    as_numpy = isinstance(b, np.ndarray)
    bt = torch.as_tensor(b, dtype=DTYPE) if as_numpy else b.detach()
    if as_numpy:
        fn = lambda v: torch.as_tensor(np.asarray(Avp(v.numpy())), dtype=DTYPE)  # noqa: E731
    else:
        fn = Avp
    x = torch.zeros_like(bt)
    r = bt.clone()
    p = bt.clone()
    rdotr = torch.dot(r, r)
    for _ in range(int(iters)):
        if float(rdotr) < residual_tol:
            break
        z = fn(p)
        pz = torch.dot(p, z)
        if not (math.isfinite(float(pz)) and float(pz) > 0.0):
            break
        step = rdotr / pz
        x = x + step * p
        r = r - step * z
        new_rdotr = torch.dot(r, r)
        p = r + (new_rdotr / rdotr) * p
        rdotr = new_rdotr
    return x.numpy() if as_numpy else x


def flat_grad(
    y: torch.Tensor,
    params: Sequence[torch.Tensor],
    create_graph: bool = False,
    retain_graph: bool = False,
) -> torch.Tensor:
    """Gradient of scalar ``y`` w.r.t. ``params`` as one flat vector (zeros for unused parameters)."""
    params = list(params)
    grads = torch.autograd.grad(
        y,
        params,
        create_graph=create_graph,
        retain_graph=retain_graph or create_graph,
        allow_unused=True,
    )
    return torch.cat([(torch.zeros_like(p) if g is None else g).reshape(-1) for g, p in zip(grads, params)])


def diag_gaussian_kl(
    mean0: torch.Tensor, log_std0: torch.Tensor, mean1: torch.Tensor, log_std1: torch.Tensor
) -> torch.Tensor:
    r"""Per-state :math:`KL(\mathcal N_0 \| \mathcal N_1)` of diagonal Gaussians, ``(N,)``.

    .. math::

        \sum_d \Big[\log\sigma_{1,d} - \log\sigma_{0,d}
        + \frac{\sigma_{0,d}^2 + (\mu_{0,d} - \mu_{1,d})^2}{2\sigma_{1,d}^2} - \frac12\Big]
    """
    var0 = torch.exp(2.0 * log_std0)
    var1 = torch.exp(2.0 * log_std1)
    d = mean0 - mean1
    return (log_std1 - log_std0 + (var0 + d * d) / (2.0 * var1) - 0.5).sum(dim=-1)


def policy_dist_params(policy: GaussianMLP, obs: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """Detached ``(mean, log_std)`` ``(N, act_dim)`` of the policy at ``obs`` (action units)."""
    with torch.no_grad():
        mean, log_std = policy(obs)
    return mean.detach().clone(), log_std.detach().clone()


def mean_kl(policy_old_dist_params: tuple[torch.Tensor, torch.Tensor], policy: GaussianMLP, obs: Any) -> torch.Tensor:
    r""":math:`\frac1N\sum_i KL(\pi_{old}(\cdot|s_i) \| \pi_\theta(\cdot|s_i))` (differentiable in θ)."""
    m0, ls0 = policy_old_dist_params
    m1, ls1 = policy(obs)
    return diag_gaussian_kl(m0.detach(), ls0.detach(), m1, ls1).mean()


def make_fvp(policy: GaussianMLP, obs: Any, damping: float = 1e-4) -> Callable[[torch.Tensor], torch.Tensor]:
    r"""Fisher-vector-product closure at the policy's *current* parameters :math:`\theta_{old}`.

    The gradient of the mean KL (zero in value, but with its graph) is built once; each call does
    one more backward pass: :math:`v \mapsto \nabla_\theta(\nabla_\theta \overline{KL} \cdot v) +
    \text{damping}\, v`. The closure is only valid while the parameters are unchanged.
    """
    obs_t = policy._as_obs(obs)
    params = policy.trainable_parameters()
    old = policy_dist_params(policy, obs_t)
    kl = mean_kl(old, policy, obs_t)
    grad_kl = flat_grad(kl, params, create_graph=True)

    def fvp(v: torch.Tensor) -> torch.Tensor:
        v = v.detach()
        hv = flat_grad(torch.dot(grad_kl, v), params, retain_graph=True)
        return hv + damping * v

    return fvp


def fisher_vector_product(policy: GaussianMLP, obs: Any, v: torch.Tensor, damping: float = 1e-4) -> torch.Tensor:
    r""":math:`\nabla^2_\theta \overline{KL}(\pi_{old}\|\pi_\theta)|_{\theta=\theta_{old}}\, v +
    \text{damping}\, v` by double back-propagation, with :math:`\theta_{old}` the current
    parameters."""
    return make_fvp(policy, obs, damping)(torch.as_tensor(v, dtype=DTYPE))


# ------------------------------------------------------------------------------------------------
# value baseline
# ------------------------------------------------------------------------------------------------


class _TanhMLP(torch.nn.Module):
    def __init__(self, sizes: Sequence[int], generator: torch.Generator):
        super().__init__()
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for n_in, n_out in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / math.sqrt(n_in)
            w = (torch.rand((n_out, n_in), generator=generator, dtype=DTYPE) * 2.0 - 1.0) * bound
            self.weights.append(torch.nn.Parameter(w))
            self.biases.append(torch.nn.Parameter(torch.zeros(n_out, dtype=DTYPE)))

    def layers(self) -> list[tuple[torch.nn.Parameter, torch.nn.Parameter]]:
        """``[(W0, b0), (W1, b1), ...]``, the parameters as they are now (``ParameterList``
        indexing costs microseconds a call: a fit asks once and reuses the list)."""
        return list(zip(self.weights._parameters.values(), self.biases._parameters.values()))

    @staticmethod
    def run(layers: Sequence[tuple[torch.Tensor, torch.Tensor]], x: torch.Tensor) -> torch.Tensor:
        """The network on ``x`` with the given ``layers`` (what :meth:`forward` computes)."""
        last = len(layers) - 1
        for i, (w, b) in enumerate(layers):
            x = torch.nn.functional.linear(x, w, b)
            if i < last:
                x = torch.tanh(x)
        return x.squeeze(-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.run(self.layers(), x)


class _Adam:
    r"""``torch.optim.Adam(params, lr, weight_decay=...)`` with the default betas, eps and
    algorithm, step for step the same numbers, without the optimiser's per-step bookkeeping.

    torch's Adam on CPU tensors takes its single-tensor path (``_single_tensor_adam``: not fused,
    not foreach, not capturable, not differentiable). For each parameter, with gradient ``g``
    (``g + weight_decay * p`` if ``weight_decay != 0``) and step ``t``:

    ``m.lerp_(g, 1 - beta1)``; ``v.mul_(beta2).addcmul_(g, g, value=1 - beta2)``;
    ``p.addcdiv_(m, (v.sqrt() / (1 - beta2**t) ** 0.5).add_(eps), value=-lr / (1 - beta1**t))``

    which is what this class does, in the same operations on the same values; its wrapper
    (profiler ranges, hooks, state dicts, the device and dtype checks, reading ``p.grad``) costs
    more than that arithmetic on the value baseline's small tensors, hundreds of steps a fit.
    ``tests/search/test_npg.py`` checks that both give the same parameters bit for bit.
    """

    def __init__(
        self,
        params: Sequence[torch.Tensor],
        lr: float,
        weight_decay: float = 0.0,
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ):
        self.params = list(params)
        self.lr, self.weight_decay, self.eps = float(lr), float(weight_decay), float(eps)
        self.beta1, self.beta2 = float(betas[0]), float(betas[1])
        self.exp_avg = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.exp_avg_sq = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.t = 0

    @torch.no_grad()
    def step(self, grads: Sequence[torch.Tensor]) -> None:
        """One step with the gradients ``grads`` (one per parameter, in order)."""
        self.t += 1
        step = float(self.t)  # torch counts in a float tensor and reads it back: an exact integer
        b1, b2, wd = self.beta1, self.beta2, self.weight_decay
        step_size = self.lr / (1 - b1**step)
        bias_correction2_sqrt = (1 - b2**step) ** 0.5
        for p, g, m, v in zip(self.params, grads, self.exp_avg, self.exp_avg_sq):
            if wd != 0:
                g = g.add(p, alpha=wd)
            m.lerp_(g, 1 - b1)
            v.mul_(b2).addcmul_(g, g, value=1 - b2)
            denom = (v.sqrt() / bias_correction2_sqrt).add_(self.eps)
            p.addcdiv_(m, denom, value=-step_size)


class ValueBaseline:
    r"""MLP state-value baseline :math:`V(s, t)` fitted on Monte-Carlo returns.

    Input features: the normalised observation :math:`(s - m_s)\oslash c_s` and the time features
    :math:`(\tau, \tau^2, \tau^3)` with :math:`\tau = t/T` (``t_frac``). With a finite horizon the
    return-to-go depends on how much time is left, not only on the state, and a state-only
    baseline cannot represent that. Network: ``tanh`` MLP, hidden ``(64, 64)`` by default (a bit
    wider than the (32, 32) policy: the value is a harder regression target than the mean action),
    scalar linear output; the target is the return normalised as :math:`(G - m_G)/c_G`.

    The normalisation constants :math:`m_s, c_s, m_G, c_G` are set from the data of the *first* fit
    and then kept fixed (so the function does not jump between fits); degenerate stds are guarded
    like the policy's (:func:`planboot.policies.mlp.guard_std`), so a fit on a single, possibly
    constant, trajectory is finite. Before the first fit :meth:`predict` returns zeros.

    Fitting: ``epochs`` passes of Adam (``lr``, ``weight_decay`` as L2 on all weights; torch's
    algorithm, see :class:`_Adam`) over
    mini-batches of ``batch_size`` samples, shuffled with the baseline's own ``torch.Generator``
    (which also initialised the weights). A **fresh Adam is created for every fit**, so the only
    state to checkpoint is weights, normalisation and the generator state (:meth:`state_dict`). If a
    fit ever produced non-finite weights they are rolled back and the fit is reported as failed.
    """

    N_TIME_FEATURES = 3

    def __init__(
        self,
        obs_dim: int,
        hidden: Sequence[int] = (64, 64),
        *,
        lr: float = 1e-3,
        epochs: int = 2,
        batch_size: int = 64,
        weight_decay: float = 1e-3,
        generator: torch.Generator,
    ):
        if not isinstance(generator, torch.Generator):
            raise ConfigError("generator", generator, "a torch.Generator")
        self.obs_dim = int(obs_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.lr = float(lr)
        self.epochs = int(epochs)
        self.batch_size = int(batch_size)
        self.weight_decay = float(weight_decay)
        self.generator = generator
        self.net = _TanhMLP((self.obs_dim + self.N_TIME_FEATURES, *self.hidden, 1), generator)
        self.obs_mean = torch.zeros(self.obs_dim, dtype=DTYPE)
        self.obs_std = torch.ones(self.obs_dim, dtype=DTYPE)
        self.ret_mean = torch.zeros((), dtype=DTYPE)
        self.ret_std = torch.ones((), dtype=DTYPE)
        self.fitted = False

    def _check(self, obs, t_frac, returns=None):
        o = np.asarray(obs, dtype=np.float64)
        t = np.asarray(t_frac, dtype=np.float64).reshape(-1)
        if o.ndim != 2 or o.shape[1] != self.obs_dim:
            raise ValueError(f"obs must be (N, {self.obs_dim}), got {o.shape}")
        if t.shape[0] != o.shape[0]:
            raise ValueError(f"t_frac must be ({o.shape[0]},), got {t.shape}")
        if returns is None:
            return o, t
        g = np.asarray(returns, dtype=np.float64).reshape(-1)
        if g.shape[0] != o.shape[0]:
            raise ValueError(f"returns must be ({o.shape[0]},), got {g.shape}")
        return o, t, g

    def features(self, obs: np.ndarray, t_frac: np.ndarray) -> torch.Tensor:
        """``(N, obs_dim + 3)`` input features (normalised obs, t, t², t³)."""
        o, t = self._check(obs, t_frac)
        ot = (torch.as_tensor(o, dtype=DTYPE) - self.obs_mean) / self.obs_std
        tt = torch.as_tensor(t, dtype=DTYPE).unsqueeze(-1)
        return torch.cat([ot, tt, tt * tt, tt * tt * tt], dim=-1)

    def _predict_t(self, feats: torch.Tensor) -> torch.Tensor:
        return self.net(feats) * self.ret_std + self.ret_mean

    def predict(self, obs: np.ndarray, t_frac: np.ndarray) -> np.ndarray:
        """``(N,)`` predicted returns (zeros before the first fit)."""
        o, t = self._check(obs, t_frac)
        if not self.fitted:
            return np.zeros(o.shape[0])
        with torch.no_grad():
            return self._predict_t(self.features(o, t)).numpy().copy()

    def fit(self, obs: np.ndarray, t_frac: np.ndarray, returns: np.ndarray) -> dict:
        """Fit on ``(obs, t_frac) -> returns``; returns ``loss_before``/``loss_after`` (MSE, return units)."""
        o, t, g = self._check(obs, t_frac, returns)
        n = o.shape[0]
        if n == 0:
            raise ValueError("cannot fit the value baseline on zero samples")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(t)) and np.all(np.isfinite(g))):
            return {"loss_before": float("nan"), "loss_after": float("nan"), "ok": False}
        loss_before = float(np.mean((self.predict(o, t) - g) ** 2))
        if not self.fitted:
            om = o.mean(axis=0)
            self.obs_mean = torch.as_tensor(om, dtype=DTYPE)
            self.obs_std = torch.as_tensor(guard_std(o.std(axis=0), om), dtype=DTYPE)
            gm = np.array([g.mean()])
            self.ret_mean = torch.as_tensor(gm[0], dtype=DTYPE)
            self.ret_std = torch.as_tensor(guard_std(np.array([g.std()]), gm)[0], dtype=DTYPE)
            self.fitted = True
        feats = self.features(o, t)
        target = (torch.as_tensor(g, dtype=DTYPE) - self.ret_mean) / self.ret_std
        backup = [p.detach().clone() for p in self.net.parameters()]
        # the loop below is Adam over mini-batches as torch.optim.Adam and module calls would do it
        # (the same numbers, see _Adam), with the per-step overhead of neither
        layers = self.net.layers()
        params = list(self.net.parameters())
        opt = _Adam(params, lr=self.lr, weight_decay=self.weight_decay)
        bs = max(1, min(self.batch_size, n))
        for _ in range(self.epochs):
            perm = torch.randperm(n, generator=self.generator)
            for start in range(0, n, bs):
                idx = perm[start : start + bs]
                diff = _TanhMLP.run(layers, feats[idx]) - target[idx]
                loss = (diff * diff).mean()
                opt.step(torch.autograd.grad(loss, params))
        ok = all(bool(torch.isfinite(p).all()) for p in self.net.parameters())
        if not ok:
            with torch.no_grad():
                for p, b in zip(self.net.parameters(), backup):
                    p.copy_(b)
        loss_after = float(np.mean((self.predict(o, t) - g) ** 2))
        return {"loss_before": loss_before, "loss_after": loss_after, "ok": ok}

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Weights, normalisation, fitted flag and generator state, all as tensors."""
        sd = {f"net.{k}": v.detach().clone() for k, v in self.net.state_dict().items()}
        sd["obs_mean"] = self.obs_mean.clone()
        sd["obs_std"] = self.obs_std.clone()
        sd["ret_mean"] = self.ret_mean.clone()
        sd["ret_std"] = self.ret_std.clone()
        sd["fitted"] = torch.tensor(self.fitted)
        sd["generator_state"] = self.generator.get_state()
        return sd

    def load_state_dict(self, sd: Mapping[str, torch.Tensor]) -> None:
        net_sd = {k[len("net.") :]: v for k, v in sd.items() if k.startswith("net.")}
        self.net.load_state_dict(net_sd)
        self.obs_mean = torch.as_tensor(sd["obs_mean"], dtype=DTYPE).clone()
        self.obs_std = torch.as_tensor(sd["obs_std"], dtype=DTYPE).clone()
        self.ret_mean = torch.as_tensor(sd["ret_mean"], dtype=DTYPE).clone()
        self.ret_std = torch.as_tensor(sd["ret_std"], dtype=DTYPE).clone()
        self.fitted = bool(sd["fitted"])
        self.generator.set_state(torch.as_tensor(sd["generator_state"], dtype=torch.uint8))


# ------------------------------------------------------------------------------------------------
# NPG
# ------------------------------------------------------------------------------------------------


def _is_int(x: Any) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_real(x: Any) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


@dataclass(frozen=True)
class NPGConfig:
    """Hyper-parameters of :class:`NPG` (mjrl defaults; validated on construction).

    step_size
        δ, the KL trust-region size of the natural step (α = sqrt(δ / gᵀF⁻¹g)).
    gamma, gae_lambda
        Discount and GAE λ.
    cg_iters, cg_damping
        Conjugate-gradient iterations and the Fisher damping.
    min_log_std
        The log-std floor enforced after every step (together with the policy's own floor).
    value_lr, value_epochs, value_batch_size, value_weight_decay, value_hidden
        The value baseline's Adam fit (see :class:`ValueBaseline`).
    """

    step_size: float = 0.05
    gamma: float = 0.995
    gae_lambda: float = 0.97
    cg_iters: int = 10
    cg_damping: float = 1e-4
    min_log_std: float = -3.0
    value_lr: float = 1e-3
    value_epochs: int = 2
    value_batch_size: int = 64
    value_weight_decay: float = 1e-3
    value_hidden: tuple[int, ...] = (64, 64)

    def __post_init__(self):
        def real(name, ok, accepted):
            v = getattr(self, name)
            if not (_is_real(v) and math.isfinite(float(v)) and ok(float(v))):
                raise ConfigError(name, v, accepted)

        real("step_size", lambda v: v > 0, "a positive float")
        real("gamma", lambda v: 0 < v <= 1, "a float in (0, 1]")
        real("gae_lambda", lambda v: 0 <= v <= 1, "a float in [0, 1]")
        real("cg_damping", lambda v: v >= 0, "a non-negative float")
        real("min_log_std", lambda v: True, "a finite float")
        real("value_lr", lambda v: v > 0, "a positive float")
        real("value_weight_decay", lambda v: v >= 0, "a non-negative float")
        for name, lo in (("cg_iters", 1), ("value_epochs", 0), ("value_batch_size", 1)):
            v = getattr(self, name)
            if not (_is_int(v) and v >= lo):
                raise ConfigError(name, v, f"an integer >= {lo}")
        vh = self.value_hidden
        if not (isinstance(vh, tuple) and len(vh) >= 1 and all(_is_int(h) and h >= 1 for h in vh)):
            raise ConfigError("value_hidden", vh, "a non-empty tuple of positive integers")


def _path_arrays(paths: Sequence[Mapping[str, Any]], obs_dim: int, act_dim: int):
    if len(paths) == 0:
        raise ValueError("update needs at least one path")
    obs, acts, rews, tfs = [], [], [], []
    for i, p in enumerate(paths):
        for key in ("observations", "actions", "rewards"):
            if key not in p:
                raise ValueError(f"path {i} has no {key!r}")
        o = np.asarray(p["observations"], dtype=np.float64)
        a = np.asarray(p["actions"], dtype=np.float64)
        r = np.asarray(p["rewards"], dtype=np.float64).reshape(-1)
        T = r.shape[0]
        if T == 0:
            raise ValueError(f"path {i} is empty")
        if o.shape != (T, obs_dim) or a.shape != (T, act_dim):
            raise ValueError(
                f"path {i}: observations {o.shape}, actions {a.shape}, rewards ({T},); expected "
                f"({T}, {obs_dim}), ({T}, {act_dim})"
            )
        if "t_frac" in p and p["t_frac"] is not None:
            t = np.asarray(p["t_frac"], dtype=np.float64).reshape(-1)
            if t.shape[0] != T:
                raise ValueError(f"path {i}: t_frac has length {t.shape[0]}, expected {T}")
        else:
            t = np.arange(T, dtype=np.float64) / T
        obs.append(o)
        acts.append(a)
        rews.append(r)
        tfs.append(t)
    return obs, acts, rews, tfs


class NPG:
    """Natural policy gradient on a :class:`~planboot.policies.mlp.GaussianMLP` (see module doc).

    Parameters
    ----------
    policy:
        The policy, updated in place.
    config:
        :class:`NPGConfig`.
    value_generator:
        ``torch.Generator`` of the value baseline (initialisation and mini-batch shuffling).
    """

    def __init__(
        self,
        policy: GaussianMLP,
        config: NPGConfig | None = None,
        value_generator: torch.Generator | None = None,
    ):
        if not isinstance(policy, GaussianMLP):
            raise ConfigError("policy", type(policy).__name__, "a GaussianMLP")
        config = NPGConfig() if config is None else config
        if not isinstance(config, NPGConfig):
            raise ConfigError("config", type(config).__name__, "an NPGConfig")
        if not isinstance(value_generator, torch.Generator):
            raise ConfigError("value_generator", value_generator, "a torch.Generator")
        self.policy = policy
        self.config = config
        self.baseline = ValueBaseline(
            policy.obs_dim,
            config.value_hidden,
            lr=config.value_lr,
            epochs=config.value_epochs,
            batch_size=config.value_batch_size,
            weight_decay=config.value_weight_decay,
            generator=value_generator,
        )
        self.n_updates = 0

    # hook --------------------------------------------------------------------------------------

    def policy_gradient(
        self, paths: Sequence[Mapping[str, Any]], advantages: np.ndarray, g: torch.Tensor
    ) -> tuple[torch.Tensor, dict]:
        """The gradient the natural step follows: here the RL surrogate gradient ``g`` unchanged.

        ``advantages`` are the whitened advantages of all RL samples (concatenated over paths);
        ``g`` is the gradient of their mean surrogate at θ_old. Subclasses (DAPG) add terms.
        Returns the gradient and a dict of extra statistics.
        """
        return g, {}

    # update ------------------------------------------------------------------------------------

    def update(self, paths: Sequence[Mapping[str, Any]]) -> dict:
        """One NPG iteration on a batch of paths collected with the current policy; returns stats."""
        cfg = self.config
        pol = self.policy
        obs_l, act_l, rew_l, t_l = _path_arrays(paths, pol.obs_dim, pol.act_dim)

        # 1-3: baseline values, GAE, whitening
        values = [self.baseline.predict(o, t) for o, t in zip(obs_l, t_l)]
        adv_raw = np.concatenate(paths_advantages(rew_l, values, cfg.gamma, cfg.gae_lambda))
        returns = np.concatenate([discounted_returns(r, cfg.gamma) for r in rew_l])
        adv = whiten(adv_raw)
        obs = np.concatenate(obs_l)
        acts = np.concatenate(act_l)
        tfrac = np.concatenate(t_l)
        mean_return = float(np.mean([r.sum() for r in rew_l]))

        obs_t = torch.as_tensor(obs, dtype=DTYPE)
        act_t = torch.as_tensor(acts, dtype=DTYPE)
        adv_t = torch.as_tensor(adv, dtype=DTYPE)
        params = pol.trainable_parameters()
        theta_old = pol.get_flat_params()
        old_dist = policy_dist_params(pol, obs_t)
        with torch.no_grad():
            logp_old = pol.log_prob(obs_t, act_t)

        # 4: surrogate gradient at theta_old
        surr = torch.mean(torch.exp(pol.log_prob(obs_t, act_t) - logp_old) * adv_t)
        g_rl = flat_grad(surr, params)
        surr_before = float(surr.detach())

        # 5: hook (DAPG adds its demonstration term here)
        g, extra = self.policy_gradient(paths, adv, g_rl)

        # 6-7: natural direction and step
        stats: dict[str, Any] = {
            "iteration": self.n_updates,
            "n_samples": int(obs.shape[0]),
            "mean_return": mean_return,
            "surrogate_before": surr_before,
            "grad_norm": float(torch.linalg.vector_norm(g)),
            "rl_grad_norm": float(torch.linalg.vector_norm(g_rl)),
            "skipped": False,
            "reason": None,
        }
        stats.update(extra)
        alpha, kl, surr_after, gx = 0.0, 0.0, surr_before, float("nan")
        reason = None
        if not bool(torch.isfinite(g).all()):
            reason = "non-finite policy gradient"
        else:
            fvp = make_fvp(pol, obs_t, cfg.cg_damping)
            x = conjugate_gradient(fvp, g.detach(), cfg.cg_iters)
            gx = float(torch.dot(g, x))
            if not math.isfinite(gx) or gx <= 0.0:
                reason = f"g^T F^-1 g = {gx!r} is not positive and finite"
            else:
                alpha = math.sqrt(cfg.step_size / gx)
                theta_new = theta_old + alpha * x
                if not bool(torch.isfinite(theta_new).all()):
                    reason = "non-finite parameter step"
                else:
                    pol.set_flat_params(theta_new)
                    pol.project_log_std(cfg.min_log_std)
                    with torch.no_grad():
                        kl = float(mean_kl(old_dist, pol, obs_t))
                        surr_after = float(torch.mean(torch.exp(pol.log_prob(obs_t, act_t) - logp_old) * adv_t))
                    if not (math.isfinite(kl) and math.isfinite(surr_after)):
                        pol.set_flat_params(theta_old)
                        reason = "non-finite KL or surrogate after the step (step undone)"
                        kl, surr_after = 0.0, surr_before
        if reason is not None:
            stats["skipped"] = True
            stats["reason"] = reason
            alpha = 0.0
        stats.update({"alpha": alpha, "gFg": gx, "kl": kl, "surrogate_after": surr_after})

        # 8: value baseline after the policy step, on Monte-Carlo returns
        vstats = self.baseline.fit(obs, tfrac, returns)
        stats["value_loss_before"] = vstats["loss_before"]
        stats["value_loss_after"] = vstats["loss_after"]
        stats["value_fit_ok"] = vstats["ok"]
        self.n_updates += 1
        return stats

    # checkpointing -----------------------------------------------------------------------------

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Flat dict of tensors: ``policy.*``, ``baseline.*`` and ``n_updates``."""
        sd = {f"policy.{k}": v.detach().clone() for k, v in self.policy.state_dict().items()}
        sd.update({f"baseline.{k}": v for k, v in self.baseline.state_dict().items()})
        sd["n_updates"] = torch.tensor(self.n_updates, dtype=torch.int64)
        return sd

    def load_state_dict(self, sd: Mapping[str, torch.Tensor]) -> None:
        """Restore what :meth:`state_dict` saved (the policy and generator objects are reused)."""
        self.policy.load_state_dict({k[7:]: v for k, v in sd.items() if k.startswith("policy.")})
        self.baseline.load_state_dict({k[9:]: v for k, v in sd.items() if k.startswith("baseline.")})
        self.n_updates = int(sd["n_updates"])

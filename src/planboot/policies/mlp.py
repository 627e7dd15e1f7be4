r"""Gaussian multi-layer-perceptron policy and behaviour cloning (PyTorch, float64).

The policy is a diagonal Gaussian with a state-dependent mean and a state-*independent* standard
deviation,

.. math::

    \pi_\theta(a \mid s) = \mathcal{N}\big(a;\; \mu_\theta(s),\; \operatorname{diag}(\sigma^2)\big),
    \qquad
    \mu_\theta(s) = m_a + c_a \odot f_\theta\big((s - m_s) \oslash c_s\big),
    \qquad
    \sigma = \exp\big(\max(\ell, \ell_{min})\big),

where :math:`f_\theta` is an MLP with ``tanh`` hidden layers and a linear output layer,
:math:`(m_s, c_s)` and :math:`(m_a, c_a)` are the observation and action normalisation (buffers,
not trained; identity until :meth:`GaussianMLP.set_normalization` is called) and :math:`\ell` is the
trainable ``log_std`` vector.

Units
    The MLP works in *normalised* observation and action spaces; everything the class returns
    (means, samples, :meth:`~GaussianMLP.distribution`, :meth:`~GaussianMLP.log_prob`) is in
    *action units*. ``log_std`` is the log standard deviation **in action units** (as in mjrl, the
    action scale :math:`c_a` multiplies the mean only), so the floor ``min_log_std = -3`` is an
    absolute floor: :math:`\sigma \ge e^{-3} \approx 0.05` action units.

Log-std floor
    The floor is applied by clamping in :meth:`~GaussianMLP.forward` (hence in every distribution,
    log-likelihood and KL computed from it), so the effective standard deviation can never fall below
    :math:`e^{\ell_{min}}` whatever value the parameter holds. The optimisers in this package
    (:func:`behaviour_clone`, :class:`planboot.search.npg.NPG`) additionally project the parameter
    back onto ``log_std >= min_log_std`` after every step, so it never sits in the flat (zero
    gradient) region below the floor. :meth:`~GaussianMLP.project_log_std` does that projection.

Normalisation guard
    A standard deviation entry that is not finite or is smaller than
    :math:`10^{-6}\max(1, |m|)` (relative to the mean of that dimension, absolute 1e-6 for
    small means) is replaced by 1: a constant observation dimension (a joint that never moves in
    the demonstrations) is then only shifted, not blown up by a division by ~0.

Initialisation
    Weights :math:`\sim U(-1/\sqrt{n_{in}}, 1/\sqrt{n_{in}})`, biases 0, the output layer's weights
    scaled by 0.01 so the initial mean is :math:`\approx m_a` everywhere; all drawn from the
    ``torch.Generator`` passed to the constructor (the global torch RNG is never touched).

Rollouts
    One control step needs one forward pass of one observation, where the module's own machinery
    (``ParameterList`` indexing, tensor conversion, ``no_grad``, a fresh tensor per operation) costs
    several times the arithmetic. :meth:`GaussianMLP.rollout_actor` returns a
    :class:`RolloutActor`: a snapshot of the parameters and normalisation, taken once, that acts on
    one observation with preallocated buffers. It is bit-identical to :meth:`~GaussianMLP.forward`,
    because it runs the same kernels on the same numbers (see :class:`RolloutActor`), and
    :meth:`~GaussianMLP.sample` / :meth:`~GaussianMLP.mean_action` use it for a single observation.
    The policy keeps its last actor and makes a new one whenever a parameter or buffer has changed
    since (an optimiser step, :meth:`~GaussianMLP.set_flat_params`, ``load_state_dict``, ...).

Randomness
    :meth:`~GaussianMLP.sample` takes its noise from an explicit ``numpy.random.Generator``;
    :func:`behaviour_clone` shuffles with an explicit ``torch.Generator``. Same generators ⇒
    bit-identical results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from planboot.errors import ConfigError
from planboot.policies.settings import BC_LOSSES

__all__ = [
    "GaussianMLP",
    "RolloutActor",
    "behaviour_clone",
    "guard_std",
    "DTYPE",
]

DTYPE = torch.float64
_LOG_2PI = math.log(2.0 * math.pi)


def guard_std(std: np.ndarray, mean: np.ndarray) -> np.ndarray:
    r"""Replace degenerate standard deviations by 1.

    An entry is degenerate if it is not finite or :math:`\sigma_d < 10^{-6} \max(1, |m_d|)`.

    Parameters
    ----------
    std, mean:
        ``(D,)`` arrays.

    Returns
    -------
    numpy.ndarray
        A float64 copy of ``std`` with degenerate entries set to 1.
    """
    std = np.array(std, dtype=np.float64, copy=True).reshape(-1)
    mean = np.asarray(mean, dtype=np.float64).reshape(-1)
    if std.shape != mean.shape:
        raise ValueError(f"std and mean must have the same shape, got {std.shape} and {mean.shape}")
    absmean = np.where(np.isfinite(mean), np.abs(mean), 0.0)
    tol = 1e-6 * np.maximum(1.0, absmean)
    bad = ~np.isfinite(std) | (std < tol)
    std[bad] = 1.0
    return std


def _to_tensor(x: Any) -> torch.Tensor:
    if isinstance(x, torch.Tensor):
        return x.to(dtype=DTYPE)
    return torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=DTYPE)


class RolloutActor:
    r"""The policy's action for one observation at a time, on a snapshot of its parameters.

    Made by :meth:`GaussianMLP.rollout_actor` (use that: it makes a new actor only when the
    parameters changed). The actor copies the weights, biases, normalisation and
    :math:`\sigma = \exp(\max(\ell, \ell_{min}))` when it is made; later changes to the policy do
    not reach it (it is the policy *as it was*), so take a fresh one from the policy after every update.

    Bit-identical to :meth:`GaussianMLP.forward`: each layer is ``torch.addmm(b, h, W.t())``, which
    is what ``torch.nn.functional.linear`` runs for a 2-D input with a bias (the same BLAS call,
    MKL's ``dgemm`` in the CPU wheels, with the same transposes on a row of the same memory layout),
    and ``torch.tanh`` (torch's vectorised tanh, which differs from ``numpy.tanh`` in last bits);
    only the element-wise steps, which IEEE arithmetic rounds identically everywhere
    (``(s - m_s) / c_s``, ``m_a + c_a * y``, the noise ``mean + std * z``), are done in numpy. A
    numpy matrix product would not do: numpy's OpenBLAS and torch's MKL accumulate a row's products
    differently (neither a plain nor a fused-multiply-add sum in any simple order reproduces MKL's),
    so numpy's ``W @ h`` differs from torch's in the last bits of about half the entries. The
    buffers are preallocated torch tensors (the allocator's 64-byte alignment, as in ``forward``)
    that the numpy side reads and writes through views, so a step makes no tensor and converts
    nothing.

    Not thread-safe (the buffers are shared between calls): one actor per thread.
    """

    def __init__(self, policy: GaussianMLP, key: tuple = ()):
        self.key = key
        self.obs_dim, self.act_dim = policy.obs_dim, policy.act_dim
        with torch.no_grad():
            # clone keeps each weight's strides, so W.t() is the view forward() multiplies by
            layers = [(b.detach().clone(), w.detach().clone().t()) for w, b in zip(policy.weights, policy.biases)]
            self._obs_mean = policy.obs_mean.detach().clone().numpy()
            self._obs_std = policy.obs_std.detach().clone().numpy()
            self._act_mean = policy.act_mean.detach().clone().numpy()
            self._act_scale = policy.act_scale.detach().clone().numpy()
            # forward() clamps in torch and sample() exponentiates in numpy: the same here
            self.std = np.exp(policy.clamped_log_std().detach().clone().numpy())
        self._x = torch.empty((1, self.obs_dim), dtype=DTYPE)
        outs = [torch.empty((1, b.shape[0]), dtype=DTYPE) for b, _ in layers]
        n = len(layers)
        # (bias, W.t(), output buffer, tanh after it?) per layer
        self._steps = [(b, wt, out, i < n - 1) for i, ((b, wt), out) in enumerate(zip(layers, outs))]
        self._bind()

    def _bind(self) -> None:
        """The numpy views of the input and output buffers (they must share the tensors' memory)."""
        self._x_np = self._x.numpy()[0]
        self._out_np = self._steps[-1][2].numpy()[0]

    def __getstate__(self) -> dict:
        # a copy or pickle of a numpy view is an array of its own: rebuild the views instead
        state = dict(self.__dict__)
        del state["_x_np"], state["_out_np"]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._bind()

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The mean action ``(act_dim,)`` (action units) for one observation ``(obs_dim,)``; a new array."""
        x = self._x_np
        if np.shape(obs) != x.shape:
            raise ValueError(f"one observation must be ({self.obs_dim},), got {np.shape(obs)}")
        np.subtract(obs, self._obs_mean, out=x)
        np.divide(x, self._obs_std, out=x)
        h = self._x
        for b, wt, out, hidden in self._steps:
            torch.addmm(b, h, wt, out=out)
            if hidden:
                out.tanh_()
            h = out
        return self._act_mean + self._act_scale * self._out_np

    def sample(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``mean + std * rng.standard_normal(act_dim)`` for one observation: what
        :meth:`GaussianMLP.sample` draws from the same generator."""
        return self.mean_action(obs) + self.std * rng.standard_normal(self.act_dim)


class GaussianMLP(torch.nn.Module):
    """Diagonal-Gaussian MLP policy (see the module docstring for the equations and units).

    Parameters
    ----------
    obs_dim, act_dim:
        Observation and action dimensions.
    hidden:
        Hidden layer sizes (``tanh`` activations); the paper uses ``(32, 32)``.
    init_log_std:
        Initial value of every ``log_std`` entry (action units).
    min_log_std:
        Floor of the log standard deviation (clamped in :meth:`forward`).
    generator:
        ``torch.Generator`` for the weight initialisation (required: no hidden global RNG).
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int] = (32, 32),
        init_log_std: float = 0.0,
        min_log_std: float = -3.0,
        *,
        generator: torch.Generator,
    ):
        super().__init__()
        if not isinstance(obs_dim, (int, np.integer)) or obs_dim < 1:
            raise ConfigError("obs_dim", obs_dim, "a positive integer")
        if not isinstance(act_dim, (int, np.integer)) or act_dim < 1:
            raise ConfigError("act_dim", act_dim, "a positive integer")
        hidden = tuple(hidden)
        if any((not isinstance(h, (int, np.integer))) or h < 1 for h in hidden):
            raise ConfigError("hidden", hidden, "a sequence of positive integers")
        if not math.isfinite(min_log_std):
            raise ConfigError("min_log_std", min_log_std, "a finite float")
        if not math.isfinite(init_log_std):
            raise ConfigError("init_log_std", init_log_std, "a finite float")
        if not isinstance(generator, torch.Generator):
            raise ConfigError("generator", generator, "a torch.Generator")
        self.obs_dim = int(obs_dim)
        self.act_dim = int(act_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.min_log_std = float(min_log_std)

        sizes = (self.obs_dim, *self.hidden, self.act_dim)
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        n_layers = len(sizes) - 1
        for i in range(n_layers):
            n_in, n_out = sizes[i], sizes[i + 1]
            bound = 1.0 / math.sqrt(n_in)
            w = (torch.rand((n_out, n_in), generator=generator, dtype=DTYPE) * 2.0 - 1.0) * bound
            if i == n_layers - 1:
                w = w * 0.01
            self.weights.append(torch.nn.Parameter(w))
            self.biases.append(torch.nn.Parameter(torch.zeros(n_out, dtype=DTYPE)))
        self.log_std = torch.nn.Parameter(
            torch.full((self.act_dim,), max(float(init_log_std), self.min_log_std), dtype=DTYPE)
        )
        self.register_buffer("obs_mean", torch.zeros(self.obs_dim, dtype=DTYPE))
        self.register_buffer("obs_std", torch.ones(self.obs_dim, dtype=DTYPE))
        self.register_buffer("act_mean", torch.zeros(self.act_dim, dtype=DTYPE))
        self.register_buffer("act_scale", torch.ones(self.act_dim, dtype=DTYPE))
        self._actor: RolloutActor | None = None  # the last rollout_actor(); its key says of which state

    # -------------------------------------------------------------------------------------------
    # normalisation
    # -------------------------------------------------------------------------------------------

    def set_normalization(self, obs_mean, obs_std, act_mean, act_std) -> None:
        """Set the observation and action normalisation (degenerate stds are replaced by 1)."""
        om = np.asarray(obs_mean, dtype=np.float64).reshape(-1)
        am = np.asarray(act_mean, dtype=np.float64).reshape(-1)
        if om.shape != (self.obs_dim,) or am.shape != (self.act_dim,):
            raise ValueError(
                f"normalisation shapes: obs {om.shape}, act {am.shape}; expected ({self.obs_dim},), ({self.act_dim},)"
            )
        if not (np.all(np.isfinite(om)) and np.all(np.isfinite(am))):
            raise ValueError("normalisation means must be finite")
        os_ = guard_std(obs_std, om)
        as_ = guard_std(act_std, am)
        with torch.no_grad():
            self.obs_mean.copy_(torch.as_tensor(om, dtype=DTYPE))
            self.obs_std.copy_(torch.as_tensor(os_, dtype=DTYPE))
            self.act_mean.copy_(torch.as_tensor(am, dtype=DTYPE))
            self.act_scale.copy_(torch.as_tensor(as_, dtype=DTYPE))

    # -------------------------------------------------------------------------------------------
    # forward pass
    # -------------------------------------------------------------------------------------------

    def _as_obs(self, obs: Any) -> torch.Tensor:
        o = _to_tensor(obs)
        if o.ndim == 1:
            o = o.unsqueeze(0)
        if o.ndim != 2 or o.shape[1] != self.obs_dim:
            raise ValueError(f"observations must be (N, {self.obs_dim}), got {tuple(o.shape)}")
        return o

    def normalized_mean(self, obs: torch.Tensor) -> torch.Tensor:
        """MLP output in normalised action space for ``(N, obs_dim)`` observations (torch)."""
        h = (self._as_obs(obs) - self.obs_mean) / self.obs_std
        n = len(self.weights)
        for i in range(n):
            h = torch.nn.functional.linear(h, self.weights[i], self.biases[i])
            if i < n - 1:
                h = torch.tanh(h)
        return h

    def clamped_log_std(self) -> torch.Tensor:
        """``max(log_std, min_log_std)`` (action units), differentiable above the floor."""
        return torch.clamp(self.log_std, min=self.min_log_std)

    def forward(self, obs: Any) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean ``(N, act_dim)`` and clamped log-std ``(N, act_dim)``, both in action units."""
        mean = self.act_mean + self.act_scale * self.normalized_mean(obs)
        log_std = self.clamped_log_std().expand_as(mean)
        return mean, log_std

    def distribution(self, obs: Any) -> torch.distributions.Normal:
        """``torch.distributions.Normal`` over actions (action units), batch shape ``(N, act_dim)``."""
        mean, log_std = self.forward(obs)
        return torch.distributions.Normal(mean, torch.exp(log_std))

    def log_prob(self, obs: Any, act: Any) -> torch.Tensor:
        r"""``(N,)`` log-likelihoods :math:`\log \pi(a \mid s)` (summed over action dimensions)."""
        mean, log_std = self.forward(obs)
        a = _to_tensor(act)
        if a.ndim == 1:
            a = a.unsqueeze(0)
        if a.shape != mean.shape:
            raise ValueError(f"actions must be {tuple(mean.shape)}, got {tuple(a.shape)}")
        z = (a - mean) * torch.exp(-log_std)
        return (-0.5 * z * z - log_std - 0.5 * _LOG_2PI).sum(dim=-1)

    # -------------------------------------------------------------------------------------------
    # numpy interface for rollouts
    # -------------------------------------------------------------------------------------------

    def _state_key(self) -> tuple:
        """Every parameter and buffer with its version counter and storage: equal keys, same numbers.

        Every in-place change of a tensor (an optimiser step, ``copy_`` in ``load_state_dict`` or
        :meth:`set_flat_params`, ``clamp_``) bumps its ``_version``; replacing a tensor changes the
        object; a ``.data`` swap the storage. (An in-place change made through ``.data`` is invisible
        to torch's version counter: call :meth:`invalidate_rollout_actor` after one.)
        """
        tensors = (
            *self.weights._parameters.values(),
            *self.biases._parameters.values(),
            self._parameters["log_std"],
            *self._buffers.values(),
        )
        return tuple((t, t._version, t.data_ptr()) for t in tensors)

    def rollout_actor(self) -> RolloutActor:
        """A :class:`RolloutActor` for the current parameters (the cached one while they are unchanged)."""
        key = self._state_key()
        actor = self.__dict__.get("_actor")  # (absent in a policy pickled before the actor existed)
        if (
            actor is None
            or len(actor.key) != len(key)
            or any(old[0] is not new[0] or old[1:] != new[1:] for old, new in zip(actor.key, key))
        ):
            actor = self._actor = RolloutActor(self, key)
        return actor

    def __getstate__(self) -> dict:
        state = super().__getstate__() if hasattr(super(), "__getstate__") else self.__dict__
        state = dict(state)
        state["_actor"] = None  # a cache: not part of what the policy is
        return state

    def invalidate_rollout_actor(self) -> None:
        """Forget the cached actor (needed only after changing a tensor in place through ``.data``)."""
        self._actor = None

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action (the mean), ``(act_dim,)`` for one observation or ``(N, act_dim)``."""
        if np.ndim(obs) == 1:
            return self.rollout_actor().mean_action(obs)
        with torch.no_grad():
            mean, _ = self.forward(obs)
        return mean.numpy().copy()

    def sample(self, obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Stochastic action ``mean + std * rng.standard_normal(...)`` (noise from ``rng``)."""
        if np.ndim(obs) == 1:
            return self.rollout_actor().sample(obs, rng)
        with torch.no_grad():
            mean, log_std = self.forward(obs)
        m = mean.numpy()
        s = np.exp(log_std.numpy())
        return m + s * rng.standard_normal(m.shape)

    # -------------------------------------------------------------------------------------------
    # flat parameter access
    # -------------------------------------------------------------------------------------------

    def trainable_parameters(self) -> list[torch.nn.Parameter]:
        """Trainable parameters in the flat order ``W0, b0, W1, b1, ..., log_std``."""
        out: list[torch.nn.Parameter] = []
        for w, b in zip(self.weights, self.biases):
            out.extend((w, b))
        out.append(self.log_std)
        return out

    @property
    def n_params(self) -> int:
        return sum(p.numel() for p in self.trainable_parameters())

    def get_flat_params(self) -> torch.Tensor:
        """A detached copy of all trainable parameters as one ``(P,)`` float64 tensor."""
        return torch.cat([p.detach().reshape(-1) for p in self.trainable_parameters()]).clone()

    def set_flat_params(self, flat: Any) -> None:
        """Write a ``(P,)`` vector into the trainable parameters (must be finite)."""
        flat = _to_tensor(flat).reshape(-1)
        if flat.numel() != self.n_params:
            raise ValueError(f"expected {self.n_params} parameters, got {flat.numel()}")
        if not bool(torch.isfinite(flat).all()):
            raise ValueError("refusing to write non-finite parameters into the policy")
        i = 0
        with torch.no_grad():
            for p in self.trainable_parameters():
                n = p.numel()
                p.copy_(flat[i : i + n].view_as(p))
                i += n

    def project_log_std(self, floor: float | None = None) -> None:
        """Project the ``log_std`` parameter onto ``log_std >= max(floor, min_log_std)``."""
        f = self.min_log_std if floor is None else max(float(floor), self.min_log_std)
        with torch.no_grad():
            self.log_std.clamp_(min=f)

    def config(self) -> dict:
        """Constructor arguments (plain data) needed to rebuild the module before ``load_state_dict``."""
        return {
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "hidden": list(self.hidden),
            "min_log_std": self.min_log_std,
        }


# ------------------------------------------------------------------------------------------------
# behaviour cloning
# ------------------------------------------------------------------------------------------------


def _mean_nll(policy: GaussianMLP, obs: torch.Tensor, acts: torch.Tensor) -> float:
    with torch.no_grad():
        return float(-policy.log_prob(obs, acts).mean())


def behaviour_clone(
    policy: GaussianMLP,
    obs: np.ndarray,
    acts: np.ndarray,
    *,
    epochs: int = 10,
    batch_size: int = 64,
    lr: float = 1e-3,
    loss: str = "mle",
    generator: torch.Generator,
) -> dict:
    r"""Fit ``policy`` to demonstration pairs (in place) and report the demo NLL.

    First the policy's normalisation is set from the demonstrations (mean/std of ``obs`` and
    ``acts``, degenerate stds guarded, see :func:`guard_std`). Then ``epochs`` passes of Adam over
    mini-batches of ``batch_size`` pairs, shuffled each epoch with ``torch.randperm(N,
    generator=generator)``:

    ``loss="mle"`` (the paper: "maximizing likelihood over the demonstration dataset")
        minimise :math:`-\frac{1}{B}\sum_{i} \log \pi_\theta(a_i \mid s_i)`; trains the mean
        network **and** ``log_std``.
    ``loss="mse"`` (what the authors' mjrl-based code does)
        minimise the mean squared error between the MLP output and the *normalised* demo actions
        :math:`(a - m_a) \oslash c_a` (mean over batch and action dimensions); only the mean
        network is trained, and ``log_std`` is set to
        :math:`\log \operatorname{std}(a)` per action dimension (action units, floored at
        ``min_log_std``; a constant action dimension gets the floor).

    After every optimiser step ``log_std`` is projected onto the floor.

    Returns
    -------
    dict
        ``losses`` (mean mini-batch loss per epoch), ``nll_before`` and ``nll_after`` (mean
        :math:`-\log\pi(a \mid s)` over all demo pairs, ``nll_before`` measured after the
        normalisation is set and before the first step).
    """
    if loss not in BC_LOSSES:
        raise ConfigError("loss", loss, " or ".join(map(repr, BC_LOSSES)))
    if not isinstance(epochs, (int, np.integer)) or epochs < 0:
        raise ConfigError("epochs", epochs, "a non-negative integer")
    if not isinstance(batch_size, (int, np.integer)) or batch_size < 1:
        raise ConfigError("batch_size", batch_size, "a positive integer")
    if not (isinstance(lr, (int, float)) and math.isfinite(lr) and lr > 0):
        raise ConfigError("lr", lr, "a positive finite float")
    if not isinstance(generator, torch.Generator):
        raise ConfigError("generator", generator, "a torch.Generator")
    o = np.asarray(obs, dtype=np.float64)
    a = np.asarray(acts, dtype=np.float64)
    if o.ndim != 2 or o.shape[1] != policy.obs_dim:
        raise ValueError(f"obs must be (N, {policy.obs_dim}), got {o.shape}")
    if a.ndim != 2 or a.shape[1] != policy.act_dim or a.shape[0] != o.shape[0]:
        raise ValueError(f"acts must be ({o.shape[0]}, {policy.act_dim}), got {a.shape}")
    if o.shape[0] == 0:
        raise ValueError("no demonstration pairs")
    if not (np.all(np.isfinite(o)) and np.all(np.isfinite(a))):
        raise ValueError("demonstrations contain non-finite values")

    act_std = a.std(axis=0)
    policy.set_normalization(o.mean(axis=0), o.std(axis=0), a.mean(axis=0), act_std)
    obs_t = torch.as_tensor(o, dtype=DTYPE)
    act_t = torch.as_tensor(a, dtype=DTYPE)
    n = obs_t.shape[0]

    if loss == "mse":
        with np.errstate(divide="ignore"):
            ls = np.log(act_std)
        ls = np.maximum(np.where(np.isfinite(ls), ls, policy.min_log_std), policy.min_log_std)
        with torch.no_grad():
            policy.log_std.copy_(torch.as_tensor(ls, dtype=DTYPE))
        params = [p for p in policy.trainable_parameters() if p is not policy.log_std]
        target = (act_t - policy.act_mean) / policy.act_scale
    else:
        params = policy.trainable_parameters()
        target = None

    nll_before = _mean_nll(policy, obs_t, act_t)
    opt = torch.optim.Adam(params, lr=float(lr))
    losses: list[float] = []
    for _ in range(int(epochs)):
        perm = torch.randperm(n, generator=generator)
        total, count = 0.0, 0
        for start in range(0, n, int(batch_size)):
            idx = perm[start : start + int(batch_size)]
            if loss == "mle":
                batch_loss = -policy.log_prob(obs_t[idx], act_t[idx]).mean()
            else:
                diff = policy.normalized_mean(obs_t[idx]) - target[idx]
                batch_loss = (diff * diff).mean()
            opt.zero_grad(set_to_none=True)
            batch_loss.backward()
            opt.step()
            policy.project_log_std()
            total += float(batch_loss.detach()) * idx.numel()
            count += idx.numel()
        losses.append(total / count)
    nll_after = _mean_nll(policy, obs_t, act_t)
    return {"losses": losses, "nll_before": nll_before, "nll_after": nll_after}

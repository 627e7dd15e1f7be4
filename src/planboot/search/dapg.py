r"""Demo-augmented policy gradient (Rajeswaran et al. 2018) as NPG plus one gradient term.

:class:`DAPG` is :class:`~planboot.search.npg.NPG` with a different
:meth:`~planboot.search.npg.NPG.policy_gradient`; everything else (advantages, Fisher matrix on the
RL samples, step size, value baseline) is the NPG update unchanged.

The gradient followed at update ``k`` (``k = 0`` for the first update, counted by
``NPG.n_updates``) is

.. math::

    g = \underbrace{\frac{1}{N_{rl}} \sum_{i \in \rho_\pi} \nabla_\theta \log\pi_\theta(a_i|s_i)\,
    \hat A_i}_{g_{rl}}
    \;+\; w_k \, \frac{1}{N_{rl}} \sum_{j \in \rho_D} \nabla_\theta \log\pi_\theta(a_j|s_j),

with :math:`\hat A` the *whitened* on-policy advantages. Normalisation: both sums are divided by the
number of **RL** samples :math:`N_{rl}`, i.e. the demo term is :math:`w_k \frac{N_D}{N_{rl}}` times
the *mean* demo log-likelihood gradient. This is exactly the relative weighting of the paper's
eq. (6) (a sum over RL samples plus a sum over demo samples), and also of mjrl's code (which
concatenates RL and demo samples, gives the demo samples the advantage :math:`w_k`, and averages over
all of them: a common factor that the natural step size removes). Consequently the demo term shrinks
with :math:`N_D/N_{rl}`, as in both references.

Weightings (``DAPGConfig.weighting``)
    ``"paper"`` (default): :math:`w_k = \lambda_0 \lambda_1^k \max_i \hat A_i`, the paper's formula.
    The max is taken over the same whitened advantages that enter :math:`g_{rl}`, so the ratio of the
    two terms does not depend on the reward scale (the max of raw advantages next to a whitened RL
    term would). For whitened advantages :math:`\max_i \hat A_i \ge 0`, typically 2–4.
    ``"mjrl"``: :math:`w_k = \lambda_0 \lambda_1^k`, constant on whitened advantages (current mjrl).

Default :math:`\lambda_0 = 10^{-2}`, :math:`\lambda_1 = 0.95` (mjrl's hand-task values)
    How large the demo term is next to the RL term depends on the task, the demos and how well BC
    fitted them, so measure it: every update reports ``demo_weight`` and ``demo_grad_norm`` next to
    ``rl_grad_norm``. On the synthetic linear system of
    ``tests/search/test_npg.py::test_dapg_demo_term_relative_size`` (obs 8, act 3, (32, 32) policy,
    BC for 10 epochs on 10 demos of 100 steps, 200 rollouts of 100 steps, so
    :math:`N_D/N_{rl} = 0.05`) the natural-gradient norm of the demo term per unit of :math:`w`,
    relative to the RL term, is ≈ 0.3 (seeds 0–4: 0.31–0.33), and :math:`\max\hat A \approx 2.3`.
    The term is then almost all in ``log_std`` (BC left the std well above the demos' spread, and
    the demo likelihood pulls it down). On the microwave task (10 demos, 40 rollouts per update,
    seeds 0 and 1, 20 updates) the final normalised return was 0.871 with :math:`\lambda_0 = 0`
    (BC + NPG), 0.867 with :math:`10^{-2}`, 0.822 with 0.1 and ≈ 0.55 with 0.5: the planner's demos
    are slower than what policy search finds, and a strong demo term holds the policy near them.
    The paper weighting is the default because it is the paper's formula.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from planboot.errors import ConfigError
from planboot.policies.mlp import DTYPE, GaussianMLP
from planboot.search.npg import NPG, NPGConfig, _is_real, flat_grad
from planboot.search.settings import WEIGHTINGS

__all__ = ["DAPGConfig", "DAPG", "demo_weight"]


@dataclass(frozen=True)
class DAPGConfig(NPGConfig):
    """:class:`NPGConfig` plus the demo-term schedule ``w_k`` (see the module docstring)."""

    lam0: float = 0.01
    lam1: float = 0.95
    weighting: str = "paper"

    def __post_init__(self):
        super().__post_init__()
        if not (_is_real(self.lam0) and math.isfinite(float(self.lam0)) and self.lam0 >= 0):
            raise ConfigError("lam0", self.lam0, "a non-negative float")
        if not (_is_real(self.lam1) and 0 <= float(self.lam1) <= 1):
            raise ConfigError("lam1", self.lam1, "a float in [0, 1]")
        if self.weighting not in WEIGHTINGS:
            raise ConfigError("weighting", self.weighting, " or ".join(map(repr, WEIGHTINGS)))


def demo_weight(config: DAPGConfig, k: int, advantages: np.ndarray) -> float:
    r""":math:`w_k`: ``lam0 * lam1**k * max(advantages)`` ("paper") or ``lam0 * lam1**k`` ("mjrl").

    A non-finite or negative max (possible only for un-whitened input) gives 0.
    """
    w = float(config.lam0) * float(config.lam1) ** int(k)
    if config.weighting == "paper":
        a_max = float(np.max(advantages)) if np.size(advantages) else 0.0
        if not math.isfinite(a_max) or a_max < 0.0:
            a_max = 0.0
        w *= a_max
    return w


class DAPG(NPG):
    """NPG whose policy gradient carries the annealed demo log-likelihood term.

    Parameters
    ----------
    policy:
        The (usually behaviour-cloned) policy.
    demo_obs, demo_acts:
        ``(N_D, obs_dim)`` and ``(N_D, act_dim)`` demonstration pairs.
    config:
        :class:`DAPGConfig`.
    value_generator:
        ``torch.Generator`` of the value baseline.
    """

    def __init__(
        self,
        policy: GaussianMLP,
        demo_obs: np.ndarray,
        demo_acts: np.ndarray,
        config: DAPGConfig | None = None,
        value_generator: torch.Generator | None = None,
    ):
        config = DAPGConfig() if config is None else config
        if not isinstance(config, DAPGConfig):
            raise ConfigError("config", type(config).__name__, "a DAPGConfig")
        super().__init__(policy, config, value_generator)
        o = np.asarray(demo_obs, dtype=np.float64)
        a = np.asarray(demo_acts, dtype=np.float64)
        if o.ndim != 2 or o.shape[1] != policy.obs_dim or o.shape[0] == 0:
            raise ValueError(f"demo_obs must be (N, {policy.obs_dim}) with N > 0, got {o.shape}")
        if a.shape != (o.shape[0], policy.act_dim):
            raise ValueError(f"demo_acts must be ({o.shape[0]}, {policy.act_dim}), got {a.shape}")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(a))):
            raise ValueError("demonstrations contain non-finite values")
        self.demo_obs = torch.as_tensor(o, dtype=DTYPE)
        self.demo_acts = torch.as_tensor(a, dtype=DTYPE)

    def demo_gradient(self, n_rl: int) -> torch.Tensor:
        r""":math:`\frac{1}{N_{rl}}\sum_{j \in \rho_D} \nabla_\theta \log\pi_\theta(a_j|s_j)` at the current θ."""
        total = self.policy.log_prob(self.demo_obs, self.demo_acts).sum() / float(n_rl)
        return flat_grad(total, self.policy.trainable_parameters())

    def policy_gradient(
        self, paths: Sequence[Mapping[str, Any]], advantages: np.ndarray, g: torch.Tensor
    ) -> tuple[torch.Tensor, dict]:
        w = demo_weight(self.config, self.n_updates, advantages)
        info: dict[str, Any] = {"demo_weight": w, "demo_grad_norm": 0.0}
        if w == 0.0:
            return g, info
        g_demo = self.demo_gradient(len(advantages))
        info["demo_grad_norm"] = float(torch.linalg.vector_norm(w * g_demo))
        return g + w * g_demo, info

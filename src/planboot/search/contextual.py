"""Contextual PI²-CMA: the search over a context map's parameters, each rollout in a fresh context.

The policy is θ(c) = W φ(c) (``policies.contextual.ContextMap``). One update:

1. every rollout k draws a context c_k (the caller's) and explores around the map's mean,
   :math:`\\theta_k = W \\phi_k + \\epsilon_k`, :math:`\\epsilon_k \\sim N(0, \\Sigma)` (Σ block
   diagonal over the DMP's weights, goal and τ, as PI²-CMA's);
2. its total cost J_k is compared with what its context alone predicts, a linear baseline
   :math:`V(c) = v^T \\phi(c)` fitted to the K costs: the advantage is :math:`A_k = J_k - V(c_k)`
   (a hard scene must not look like a bad parameter);
3. the rollouts are weighted by PI²'s softmax of the advantages (episodic: one weight per
   rollout, eliteness h), :math:`w_k \\propto \\exp(-h \\bar A_k)`;
4. the mean map is the weighted ridge regression of the θ_k on the φ_k, pulled towards the old
   map: :math:`W' = W + (\\sum_k w_k \\epsilon_k \\phi_k^T)(\\sum_k w_k \\phi_k \\phi_k^T + \\Lambda)^{-1}`,
   Λ diagonal (``PULL`` on the bias, ``SLOPE_PULL`` on each slope);
5. Σ is PI²-CMA's covariance update of the ε_k with the same weights (about the old mean, clamped
   between its floor and ceiling: ``search.pi2cma``, which this module calls for it).

This is Abdolmaleki et al.'s contextual CMA-ES (2017) update of a linear-Gaussian policy, with
PI²-CMA's weights and covariance rule in place of CMA-ES's (and C-REPS's linear baseline, Kupcsik et
al. 2013). With no context (φ = [1]) step 4 is PI²-CMA's episodic mean update shrunk by 1/(1+λ).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from planboot import exact
from planboot.policies.contextual import ContextMap
from planboot.search.pi2cma import PI2CMA, sanitize_costs

# λ of step 4, the weighted regression's pull towards the old map (the weights sum to 1): on the
# bias column, and on each slope column (more: with PI²'s few elite rollouts the slopes are the
# least determined, and a large slope moves the far scenes most)
PULL = 0.01
SLOPE_PULL = 0.1
BASELINE_RIDGE = 1e-6  # the baseline fit's


def baseline_advantages(costs: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """(K,) J_k − V(c_k): the costs less their least-squares fit on the features (ridge, fixed-order sums)."""
    j = np.asarray(costs, dtype=float)
    gram = exact.matmul(phi.T, phi) + np.eye(phi.shape[1]) * BASELINE_RIDGE
    v = exact.solve_spd(gram, exact.matmul(phi.T, j))
    return j - exact.matmul(phi, v)


class ContextualPI2CMA:
    """The search of a :class:`ContextMap`: ``inner`` holds Σ (a PI²-CMA whose mean stays 0: its
    samples are the ε_k, its update Σ's)."""

    def __init__(self, context_map: ContextMap, inner: PI2CMA):
        self.map = context_map
        self.inner = inner
        self.inner.mean = np.zeros_like(self.inner.mean)

    @property
    def n_rollouts(self) -> int:
        return self.inner.config.n_rollouts

    def ask(self, rng: np.random.Generator, phi: np.ndarray) -> np.ndarray:
        """(K, P) θ_k = W φ_k + ε_k for the (K, 1 + n) features of the rollouts' contexts."""
        eps = self.inner.ask(rng, len(phi))
        return exact.matmul(phi, self.map.weights.T) + eps

    def tell(self, thetas: np.ndarray, phi: np.ndarray, costs: np.ndarray) -> dict:
        """Update W and Σ from the rollouts' (K, N) per-step costs (or (K,) totals)."""
        c = np.asarray(costs, dtype=float)
        total = c.sum(axis=1) if c.ndim == 2 else c
        total, valid = sanitize_costs(total[:, None])
        eps = np.asarray(thetas, dtype=float) - exact.matmul(phi, self.map.weights.T)
        adv = baseline_advantages(total[:, 0], phi) if np.all(valid) else total[:, 0]
        stats = self.inner.tell(eps, adv)  # Σ's update; its mean moves to Σ w ε, which step 4 uses instead
        self.inner.mean = np.zeros_like(self.inner.mean)
        w = np.asarray(stats["weights_total"], dtype=float)
        if stats["updated"]:
            pull = np.full(phi.shape[1], SLOPE_PULL)
            pull[0] = PULL
            gram = exact.matmul((phi * w[:, None]).T, phi) + np.diag(pull)
            step = exact.solve_spd(gram, exact.matmul((phi * w[:, None]).T, eps)).T  # (P, 1 + n)
            self.map = self.map.with_weights(self.map.weights + step)
        out = {k: v for k, v in stats.items() if k not in ("probabilities", "weights_per_step")}
        out["cost_min"], out["cost_mean"], out["cost_max"] = (
            float(total.min()),
            float(total.mean()),
            float(total.max()),
        )
        out["advantage_spread"] = float(np.ptp(adv))
        return out

    def state_dict(self) -> dict[str, np.ndarray]:
        d = {f"inner.{k}": v for k, v in self.inner.state_dict().items()}
        d.update(self.map.state())
        return d

    def load_state_dict(self, d: Mapping[str, np.ndarray]) -> None:
        self.inner.load_state_dict({k[len("inner.") :]: v for k, v in d.items() if k.startswith("inner.")})
        self.map = ContextMap(
            np.array(d["context_weights"], dtype=float),
            np.array(d["context_center"], dtype=float),
            np.array(d["context_scale"], dtype=float),
        )


__all__ = ["ContextualPI2CMA", "baseline_advantages"]

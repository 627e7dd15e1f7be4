"""A DMP that generalises over scene contexts: its parameters as a linear map of the context.

One DMP is fitted per planned context (``DMP.fit``, LWR by default); their parameter vectors θ_m
(weights, goal, τ) are regressed on the contexts' features. The map is

.. math:: \\theta(c) = W \\phi(c), \\qquad \\phi(c) = [1, (c - c_0) / s]

with ``c_0`` the centre and ``s`` the half-width of each feature's range (``tasks.variation``: the
features are in [-1, 1] inside the task's ranges), fitted by ridge regression

.. math:: W = \\arg\\min_W \\sum_m \\lVert \\theta_m - W \\phi(c_m) \\rVert^2 + \\lambda \\lVert W_{:,1:} \\rVert^2

(the bias column unpenalised: with one context, or contexts all at one point, ``W`` is that fit's
θ and zero slopes). This is the linear special case of Ude et al. (2010)'s task-specific
generalisation of DMPs (they regress the same parameters with locally weighted or Gaussian-process
regression); the search then improves ``W`` itself (``search.contextual``).

Every sum is taken in a fixed order (``planboot.exact``), so the fit is the same on every CPU kind.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot import exact

RIDGE = 1e-6  # λ of the fit on normalised features (enough to solve with contexts at a point)


@dataclass
class ContextMap:
    """θ(c) = W φ(c): ``weights`` (P, 1 + n) over the features of ``center`` and ``scale`` (n,)."""

    weights: np.ndarray
    center: np.ndarray
    scale: np.ndarray

    @classmethod
    def for_ranges(cls, theta0: np.ndarray, low: np.ndarray, high: np.ndarray) -> ContextMap:
        """A map that gives ``theta0`` in every context (zero slopes), over features ranging in
        [low, high] (a range of a point gets scale 1)."""
        low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
        scale = np.where(high > low, 0.5 * (high - low), 1.0)
        w = np.zeros((len(theta0), 1 + len(low)))
        w[:, 0] = theta0
        return cls(w, 0.5 * (low + high), scale)

    def features(self, contexts: np.ndarray) -> np.ndarray:
        """(K, 1 + n) φ of (K, n) context features (or (n,) for one: (1 + n,))."""
        c = np.asarray(contexts, dtype=float)
        one = c.ndim == 1
        c = np.atleast_2d(c)
        phi = np.concatenate([np.ones((len(c), 1)), (c - self.center) / self.scale], axis=1)
        return phi[0] if one else phi

    def params(self, contexts: np.ndarray) -> np.ndarray:
        """θ(c): (K, P) for (K, n) contexts, (P,) for one."""
        phi = self.features(contexts)
        return exact.matmul(phi, self.weights.T) if phi.ndim == 2 else exact.matmul(self.weights, phi)

    def fit(self, thetas: np.ndarray, contexts: np.ndarray, ridge: float = RIDGE) -> ContextMap:
        """The ridge fit of (M, P) ``thetas`` on (M, n) ``contexts`` (this map's features)."""
        phi = self.features(np.atleast_2d(contexts))
        reg = np.eye(phi.shape[1]) * ridge
        reg[0, 0] = 0.0
        gram = exact.matmul(phi.T, phi) + reg
        if phi.shape[0] < phi.shape[1] or np.any(np.diag(gram) <= 0):  # fewer contexts than features
            gram = gram + np.eye(phi.shape[1]) * ridge
        w = exact.solve_spd(gram, exact.matmul(phi.T, np.asarray(thetas, dtype=float))).T
        return ContextMap(w, self.center.copy(), self.scale.copy())

    def state(self) -> dict[str, np.ndarray]:
        return {"context_weights": self.weights.copy(), "context_center": self.center, "context_scale": self.scale}

    def with_weights(self, weights: np.ndarray) -> ContextMap:
        return ContextMap(np.array(weights, dtype=float), self.center, self.scale)


__all__ = ["RIDGE", "ContextMap"]

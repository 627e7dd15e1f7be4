r"""Linear algebra whose last bit does not depend on the CPU's BLAS kernels.

numpy's ``@``, ``numpy.linalg.eigh`` and ``slogdet`` run numpy's OpenBLAS, which is built with
DYNAMIC_ARCH and picks its kernel set by the CPU (``Haswell`` on an AVX2 machine, ``SkylakeX`` on an
AVX-512 one) or by ``OPENBLAS_CORETYPE``. The kernel sets sum in different orders, so the same
inputs give results that differ in the last bit (``bench/blas_kernels.py`` shows it). The search
amplifies such a bit into a different run. The functions here are built only from numpy's
element-wise ``+``, ``-``, ``*``, ``/`` and ``sqrt``, each correctly rounded by IEEE 754 whatever
the SIMD width, applied in a fixed order: the same inputs give the same bits on every CPU.

They are meant for the small matrices of the search (a block of 8-40 parameters, K rollouts); they
are slower than LAPACK but cost little next to a rollout.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for 2-D ``a`` (m, k) and ``b`` (k, n), summed over k in order 0, 1, ..., k-1.

    A 1-D ``a`` or ``b`` is treated as numpy's ``@`` treats it (a row or a column vector, dropped
    from the result)."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    a2 = a[None, :] if a.ndim == 1 else a
    b2 = b[:, None] if b.ndim == 1 else b
    if a2.ndim != 2 or b2.ndim != 2 or a2.shape[1] != b2.shape[0]:
        raise ValueError(f"matmul: shapes {a.shape} and {b.shape} do not chain")
    out = np.zeros((a2.shape[0], b2.shape[1]))
    for i in range(a2.shape[1]):
        out += a2[:, i, None] * b2[None, i, :]
    if a.ndim == 1:
        out = out[0]
    if b.ndim == 1:
        out = out[..., 0]
    return out


@lru_cache(maxsize=64)
def _rounds(n: int) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Round-robin pairings of 0..n-1: n-1 rounds (n even) of n/2 disjoint pairs (p < q) that
    together meet every pair once; for odd n one index sits out each round."""
    m = n + (n % 2)
    idx = list(range(m))
    rounds = []
    for _ in range(m - 1):
        pairs = [(idx[i], idx[m - 1 - i]) for i in range(m // 2)]
        pairs = [(min(p, q), max(p, q)) for p, q in pairs if p < n and q < n]
        p, q = (np.array(v, dtype=np.intp) for v in zip(*pairs, strict=True)) if pairs else (np.zeros(0, np.intp),) * 2
        rounds.append((p, q))
        idx = [idx[0], idx[-1], *idx[1:-1]]
    return tuple(rounds)


def eigh(a: np.ndarray, max_sweeps: int = 60) -> tuple[np.ndarray, np.ndarray]:
    r"""Eigenvalues (ascending) and eigenvectors (columns) of a symmetric matrix, by cyclic Jacobi.

    Like ``numpy.linalg.eigh(a)`` (the lower triangle is not preferred: ``a`` is symmetrised first),
    to about the same accuracy (Jacobi's is in fact better, relative to each eigenvalue), but in an
    order of operations fixed by the code alone. Each sweep applies every rotation
    :math:`J^T A J` that zeroes one off-diagonal pair (Golub & Van Loan, Algorithm 8.5.2), the
    pairs of a round-robin round at once (they are disjoint, so this is the serial algorithm's
    arithmetic). It stops when the off-diagonal part is below the double-precision round-off of the
    matrix: :math:`\|\mathrm{off}(A)\|_F \le \epsilon\, \|A\|_F`.
    """
    a = np.array(a, dtype=float, copy=True)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise ValueError(f"eigh: a square matrix is needed; got shape {a.shape}")
    n = a.shape[0]
    a = 0.5 * (a + a.T)
    v = np.eye(n)
    if n > 1:
        eps = np.finfo(float).eps
        limit = (eps * np.sqrt(np.sum(a * a))) ** 2
        off = ~np.eye(n, dtype=bool)
        for _ in range(max_sweeps):
            if np.sum(a[off] ** 2) <= limit:
                break
            for p, q in _rounds(n):
                apq = a[p, q]
                nonzero = apq != 0.0
                with np.errstate(over="ignore"):  # |theta| > 1e154: t = 1/inf = 0, a[p, q] is negligible
                    theta = (a[q, q] - a[p, p]) / (2.0 * np.where(nonzero, apq, 1.0))
                    t = np.where(theta >= 0.0, 1.0, -1.0) / (np.abs(theta) + np.sqrt(theta * theta + 1.0))
                t = np.where(nonzero & np.isfinite(theta), t, 0.0)
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                # A <- J^T A J with J = I except J[p,p] = J[q,q] = c, J[p,q] = s, J[q,p] = -s
                cp, sp = c[:, None], s[:, None]
                rp, rq = a[p, :], a[q, :]
                a[p, :], a[q, :] = cp * rp - sp * rq, sp * rp + cp * rq
                cp, sp = c[None, :], s[None, :]
                kp, kq = a[:, p], a[:, q]
                a[:, p], a[:, q] = kp * cp - kq * sp, kp * sp + kq * cp
                a[p, q] = 0.0
                a[q, p] = 0.0
                kp, kq = v[:, p], v[:, q]
                v[:, p], v[:, q] = kp * cp - kq * sp, kp * sp + kq * cp
    lam = np.diag(a).copy()
    order = np.argsort(lam, kind="stable")
    return lam[order], v[:, order]


def cholesky(a: np.ndarray) -> np.ndarray:
    """The lower Cholesky factor L (L Lᵀ = a) of a symmetric positive definite matrix, right-looking:
    each trailing entry has its updates subtracted in column order. Raises
    ``numpy.linalg.LinAlgError`` if a pivot is not positive."""
    a = np.array(a, dtype=float, copy=True)
    n = a.shape[0]
    if a.shape != (n, n):
        raise ValueError(f"cholesky: a square matrix is needed; got shape {a.shape}")
    low = np.zeros((n, n))
    for j in range(n):
        d = a[j, j]
        if not d > 0.0:
            raise np.linalg.LinAlgError("cholesky: matrix is not positive definite")
        low[j, j] = np.sqrt(d)
        col = a[j + 1 :, j] / low[j, j]
        low[j + 1 :, j] = col
        a[j + 1 :, j + 1 :] -= col[:, None] * col[None, :]
    return low


def solve_spd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    r"""``numpy.linalg.solve(a, b)`` for a symmetric positive definite ``a`` (n, n), by Cholesky
    :math:`a = L L^T` and two triangular solves, each sum taken in index order.

    For the damped least squares of the IK (:math:`J J^T + \lambda^2 I`, n = 5 or 6). ``b`` is
    (n,) or (n, m). Raises ``numpy.linalg.LinAlgError`` if ``a`` is not positive definite."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    n = a.shape[0]
    if a.shape != (n, n) or b.shape[0] != n:
        raise ValueError(f"solve_spd: shapes {a.shape} and {b.shape} do not match")
    # Python floats: each operation is one IEEE 754 double operation (no fused multiply-add)
    m = a.tolist()
    low = [[0.0] * n for _ in range(n)]
    for j in range(n):
        d = m[j][j]
        for k in range(j):
            d = d - low[j][k] * low[j][k]
        if not d > 0.0:
            raise np.linalg.LinAlgError("solve_spd: matrix is not positive definite")
        low[j][j] = math.sqrt(d)
        for i in range(j + 1, n):
            s = m[i][j]
            for k in range(j):
                s = s - low[i][k] * low[j][k]
            low[i][j] = s / low[j][j]
    cols = b.reshape(n, -1).T.tolist()
    for y in cols:
        for i in range(n):  # L y = b
            s = y[i]
            for k in range(i):
                s = s - low[i][k] * y[k]
            y[i] = s / low[i][i]
        for i in reversed(range(n)):  # L^T x = y
            s = y[i]
            for k in range(i + 1, n):
                s = s - low[k][i] * y[k]
            y[i] = s / low[i][i]
    return np.array(cols, dtype=float).T.reshape(b.shape)


def norm(x: np.ndarray) -> float:
    """The 2-norm of a vector, ``sqrt(x[0]**2 + x[1]**2 + ...)`` summed in index order
    (``numpy.linalg.norm`` of a vector is BLAS's ``ddot``)."""
    s = 0.0
    for v in np.asarray(x, dtype=float).ravel().tolist():
        s = s + v * v
    return math.sqrt(s)


_LN2_HI = 6.93147180369123816490e-01  # fdlibm's split of ln 2: _LN2_HI * k is exact for |k| < 2**11
_LN2_LO = 1.90821492927058770002e-10
_INV_LN2 = 1.44269504088896338700e00
# Taylor coefficients 1/j!, j = 13..0, for Horner's scheme on |r| <= ln2 / 2 (truncation < 2e-17)
_EXP_COEF = [1.0 / math.factorial(j) for j in range(13, -1, -1)]


def exp(x, out: np.ndarray | None = None) -> np.ndarray:
    """``numpy.exp`` to within 2 ulp, from ``+``, ``*``, ``rint`` and ``ldexp`` alone.

    numpy's own ``exp`` loop dispatches on the CPU: its AVX-512 target and its AVX2 one round
    differently in the last bit (``bench/blas_kernels.py``). Here :math:`e^x = 2^k e^r` with
    :math:`k = \\operatorname{rint}(x / \\ln 2)`, :math:`r = x - k \\ln 2` in two parts (Cody & Waite),
    and :math:`e^r` by Horner's scheme on its Taylor polynomial of degree 13: every operation is
    IEEE 754's correctly rounded one (``ldexp`` is exact), the same bits on every CPU. ``x`` below
    -745 gives 0, above 709.78 inf; NaN stays NaN."""
    x = np.asarray(x, dtype=float)
    xc = np.clip(x, -1100.0, 1100.0)  # e^-1100 = 0 and e^1100 = inf in doubles, as for +-inf
    k = np.rint(xc * _INV_LN2)
    k[np.isnan(k)] = 0.0
    r = (xc - k * _LN2_HI) - k * _LN2_LO
    p = np.full_like(r, _EXP_COEF[0])
    for c in _EXP_COEF[1:]:
        p *= r
        p += c
    # 2**k in two factors, so that neither over- nor underflows on its own (k in [-1587, 1587])
    k1 = np.floor(k / 2.0)
    with np.errstate(over="ignore", under="ignore"):
        res = np.ldexp(np.ldexp(p, k1.astype(np.int32)), (k - k1).astype(np.int32))
    res = np.where(np.isnan(x), x, res)
    if out is not None:
        out[...] = res
        return out
    return res

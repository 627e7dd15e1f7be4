"""planboot.exact: the BLAS-free linear algebra agrees with numpy's to round-off, and its bits are
fixed by the code (``bench/blas_kernels.py`` runs it under each OpenBLAS kernel set; a test may not
set ``OPENBLAS_CORETYPE``)."""

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from planboot import exact
from planboot.policies.dmp import _interp_spline


@pytest.mark.parametrize("n, rank", [(1, 1), (2, 2), (7, 7), (32, 3), (33, 33)])
def test_eigh_agrees_with_lapack(n, rank):
    rng = np.random.default_rng(n)
    x = rng.standard_normal((n, rank))
    a = x @ x.T
    lam, vec = exact.eigh(a)
    scale = np.max(np.abs(a))
    assert np.all(np.diff(lam) >= 0)
    assert np.max(np.abs(lam - np.linalg.eigvalsh(a))) <= 1e-13 * scale
    assert np.max(np.abs(vec.T @ vec - np.eye(n))) <= 1e-13
    assert np.max(np.abs((vec * lam) @ vec.T - a)) <= 1e-13 * scale


def test_eigh_of_a_diagonal_matrix_is_exact():
    lam, vec = exact.eigh(np.diag([3.0, 1.0, 2.0]))
    assert lam.tolist() == [1.0, 2.0, 3.0]
    assert vec.tolist() == np.eye(3)[:, [1, 2, 0]].tolist()


def test_cholesky_agrees_with_lapack():
    rng = np.random.default_rng(2)
    x = rng.standard_normal((32, 40))
    a = x @ x.T
    low = exact.cholesky(a)
    assert np.array_equal(low, np.tril(low))
    assert np.allclose(low, np.linalg.cholesky(a), rtol=1e-12, atol=1e-12)
    with pytest.raises(np.linalg.LinAlgError):
        exact.cholesky(a - 2 * np.max(np.linalg.eigvalsh(a)) * np.eye(32))


def test_solve_spd_agrees_with_lapack():
    rng = np.random.default_rng(0)
    j = rng.standard_normal((6, 7))
    a = j @ j.T + 1e-2 * np.eye(6)
    b = rng.standard_normal((6, 2))
    assert np.allclose(exact.solve_spd(a, b), np.linalg.solve(a, b), rtol=1e-12, atol=1e-14)
    assert exact.solve_spd(a, b[:, 0]).shape == (6,)
    with pytest.raises(np.linalg.LinAlgError):
        exact.solve_spd(-a, b)


@pytest.mark.parametrize("sa, sb", [((3, 4), (4, 5)), ((4,), (4, 5)), ((3, 4), (4,)), ((4,), (4,))])
def test_matmul_and_norm_agree_with_numpy(sa, sb):
    rng = np.random.default_rng(1)
    a, b = rng.standard_normal(sa), rng.standard_normal(sb)
    got = exact.matmul(a, b)
    assert np.shape(got) == np.shape(a @ b)
    assert np.allclose(got, a @ b, rtol=1e-14, atol=1e-14)
    assert exact.norm(b) == pytest.approx(np.linalg.norm(b), rel=1e-15)
    # summed in index order: with these values the order is visible in the result
    assert float(exact.matmul(np.array([1e16, 1.0, -1e16]), np.ones(3))) == 0.0


@pytest.mark.parametrize("n", [3, 4, 5, 6, 40])
def test_interp_spline_is_scipys_spline(n):
    rng = np.random.default_rng(n)
    t = np.cumsum(rng.uniform(0.5, 1.5, n))
    y = rng.standard_normal((n, 3))
    k = 5 if n >= 6 else min(3, n - 1)
    ours, theirs = _interp_spline(t, y, k), make_interp_spline(t, y, k=k, axis=0)
    assert np.array_equal(ours.t, theirs.t)
    assert np.allclose(ours.c, theirs.c, rtol=1e-10, atol=1e-12)
    assert np.allclose(ours(t), y, atol=1e-12)


def test_exp_is_numpys_to_one_ulp_and_keeps_the_special_values():
    x = np.linspace(-745.0, 709.0, 300001)
    got, want = exact.exp(x), np.exp(x)
    assert np.max(np.abs(got - want) / np.spacing(want)) <= 1.0
    special = np.array([np.inf, -np.inf, 0.0, -0.0, 709.79, -745.2, 1e300, -1e300])
    with np.errstate(over="ignore"):  # numpy warns on its own overflow to inf, which is the answer
        want = np.exp(special)
    assert exact.exp(special).tolist() == want.tolist()
    assert np.isnan(exact.exp(np.array([np.nan])))[0]
    out = np.empty(3)
    assert exact.exp(np.array([0.0, 1.0, -1.0]), out=out) is out and out[0] == 1.0

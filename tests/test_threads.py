"""planboot._threads: the learners put numpy's bundled OpenBLAS on one thread, and that changes no
number of the small linear algebra they do."""

import numpy as np
import pytest

from planboot._threads import blas_threads, one_blas_thread, set_blas_threads


@pytest.fixture
def restore_blas_threads():
    before = blas_threads()
    if before is None:
        pytest.skip("numpy is not built on a bundled OpenBLAS")
    yield before
    set_blas_threads(before)


def test_one_thread_is_set_and_the_results_of_small_problems_do_not_change(restore_blas_threads):
    rng = np.random.default_rng(0)
    mats = [(lambda a: a @ a.T)(rng.normal(size=(n, n))) for n in (1, 7, 32, 33, 64) for _ in range(5)]
    vecs = rng.normal(size=(40, 64))

    def work():
        out = []
        for m in mats:
            lam, vec = np.linalg.eigh(m)
            out += [lam, vec, np.linalg.eigvalsh(m), np.array(np.linalg.slogdet(m)), vecs[:, : len(m)] @ m]
        return out

    set_blas_threads(2)
    assert blas_threads() == 2
    two = work()
    assert one_blas_thread() is True
    assert blas_threads() == 1
    for a, b in zip(two, work()):
        assert np.array_equal(a, b)


def test_the_learners_set_it(restore_blas_threads, monkeypatch):
    from planboot.experiments import learners

    class Fitted(Exception):
        pass

    def fit_policy(demos):
        raise Fitted

    set_blas_threads(2)
    learner = learners.DMPLearner.__new__(learners.DMPLearner)
    monkeypatch.setattr(learner, "fit_policy", fit_policy, raising=False)
    with pytest.raises(Fitted):  # init_policy sets the threads before it fits anything
        learner.init_policy("planner", None, 0)
    assert blas_threads() == 1

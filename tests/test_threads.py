"""planboot._threads: the learners put numpy's bundled OpenBLAS (and torch) on one thread, that
changes no number of the small linear algebra they do, and planboot.learn puts the counts back."""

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


def test_restored_threads_puts_back_what_the_learners_set_inside(restore_blas_threads):
    from planboot._threads import restored_threads

    set_blas_threads(2)
    with restored_threads():
        one_blas_thread()
        assert blas_threads() == 1
        with restored_threads():  # nested: the inner block puts back the 1 it found
            one_blas_thread()
        assert blas_threads() == 1
        set_blas_threads(3)
    assert blas_threads() == 2
    one_blas_thread()  # outside a block: the count stays (planboot's own processes)
    assert blas_threads() == 1


@pytest.mark.parametrize("policy", ["dmp", "mlp"])
def test_learn_leaves_the_threads_as_it_found_them(restore_blas_threads, policy):
    """planboot.learn runs the learners on one torch and one BLAS thread, and puts both counts back."""
    import torch

    import planboot

    task = planboot.load_task("drawer", overrides={"policy": policy, "horizon": 0.25})
    torch_before = torch.get_num_threads()
    torch.set_num_threads(2)
    set_blas_threads(2)
    inside = []
    try:
        learned = planboot.learn(
            task,
            "random",
            iterations=1,
            rollouts=2,
            callback=lambda r: inside.append((torch.get_num_threads(), blas_threads())),
        )
        assert [r.iteration for r in learned.results] == [0, 1]
        assert inside[0][1] == 1 and (policy == "dmp" or inside[0][0] == 1)  # the learners' counts inside
        assert (torch.get_num_threads(), blas_threads()) == (2, 2)
    finally:
        torch.set_num_threads(torch_before)


def test_a_serial_experiment_leaves_the_threads_as_it_found_them(restore_blas_threads, tmp_path):
    """executor="serial" runs the jobs in this process: the counts its learners set are put back."""
    import torch

    import planboot

    task = planboot.load_task("drawer", overrides={"policy": "mlp", "horizon": 0.25})
    torch_before = torch.get_num_threads()
    torch.set_num_threads(2)
    set_blas_threads(2)
    try:
        run = planboot.run_experiment(
            task, inits=["random"], seeds=1, iterations=1, rollouts=2, out=tmp_path / "run", executor="serial", log=None
        )
        assert [r["iteration"] for r in run.rows("random", 0)] == [0, 1]
        assert (torch.get_num_threads(), blas_threads()) == (2, 2)
    finally:
        torch.set_num_threads(torch_before)

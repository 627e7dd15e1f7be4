"""Shared test settings."""

import pytest


@pytest.fixture(autouse=True, scope="session")
def _one_torch_thread():
    """One intra-op thread, as the learners use: tiny float64 networks only lose from more (and two
    test processes on two cores would contend)."""
    try:
        import torch
    except ImportError:  # pragma: no cover - torch is a dependency
        yield
        return
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


ENGINES = ("bullet", "mujoco")


@pytest.fixture(scope="module", params=ENGINES)
def engine(request):
    """The physics engine of a test whose claim holds on either one: ``bullet`` and ``mujoco`` (the
    test id shows which, ``[mujoco]``). Module-scoped, so module fixtures (a task, its demos, a
    reference run) can depend on it; pytest then runs a module's tests engine by engine. Without
    MuJoCo installed the ``mujoco`` half is skipped."""
    if request.param == "mujoco":
        import planboot.sim.mujoco  # noqa: F401  (the headless GL back end, chosen before mujoco is imported)

        pytest.importorskip("mujoco")
    return request.param


# the test modules that start Ray (a local instance or a `ray start` cluster)
RAY_MODULES = {"tests/experiments/test_ray_cluster.py", "tests/experiments/test_reproduce.py",
               "tests/experiments/test_sweep.py", "tests/test_cli.py"}


def pytest_collection_modifyitems(config, items):
    """Work units for pytest-xdist (README's ``-n auto``, with pyproject's ``--dist loadgroup``): a
    module's tests run on one worker, so that its module fixtures (planned demos, reference runs)
    are built once, and the modules that start Ray share one worker and run one after another. Two Ray instances on one
    machine need not stay apart: ``ray.init()`` without an address joins the latest cluster started
    there. Without xdist the marks do nothing."""
    for item in items:
        module = item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group("ray" if module in RAY_MODULES else module))

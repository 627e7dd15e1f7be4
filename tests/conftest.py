"""Shared test settings."""

import os
import shutil
import sys
import tempfile
from pathlib import Path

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


# the test modules that start Ray (a local instance or a `ray start` cluster), in process or in a
# planboot subprocess: the Ray group (one xdist worker, one after another). A test elsewhere that
# starts Ray fails (_ray_only_in_its_group).
RAY_MODULES = {
    "tests/experiments/test_ray_cluster.py",
    "tests/experiments/test_reproduce.py",
    "tests/experiments/test_sweep.py",
}


def pytest_configure(config):
    """Ray's temporary directory (``RAY_TMPDIR``, which the planboot subprocesses inherit) is this test
    process's own: what another Ray on the machine left in /tmp/ray (``ray_current_cluster``, the
    cluster ``ray.init()`` without an address would join) is never read, and every session a test
    starts is seen (:func:`_ray_only_in_its_group`). Short, as Ray's socket paths must fit 107 bytes.
    Each xdist worker sets its own."""
    config._ray_tmpdir = tempfile.mkdtemp(prefix="pbtray", dir="/tmp")
    os.environ["RAY_TMPDIR"] = config._ray_tmpdir


def pytest_unconfigure(config):
    temp = getattr(config, "_ray_tmpdir", None)
    if temp is not None:
        shutil.rmtree(temp, ignore_errors=True)


def _ray_sessions() -> set[str]:
    """The Ray sessions started under this test process's ``RAY_TMPDIR`` (one directory each)."""
    try:
        return {n for n in os.listdir(Path(os.environ["RAY_TMPDIR"]) / "ray") if n.startswith("session_2")}
    except (KeyError, OSError):
        return set()


@pytest.fixture(autouse=True)
def _ray_only_in_its_group(request):
    """A test outside :data:`RAY_MODULES` that leaves Ray initialised in this process, or whose run
    started a Ray session (in a subprocess too), fails: it belongs in the Ray group. Cheap: a
    directory listing, and ``ray.is_initialized()`` only where the test (or another) imported Ray."""
    if request.node.nodeid.split("::")[0] in RAY_MODULES:
        yield
        return
    before = _ray_sessions()
    yield
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        ray.shutdown()
        pytest.fail(f"{request.node.nodeid} initialised Ray: its module belongs in conftest.RAY_MODULES")
    new = _ray_sessions() - before
    if new:
        pytest.fail(
            f"{request.node.nodeid} started Ray ({', '.join(sorted(new))} in RAY_TMPDIR): its module belongs "
            f"in conftest.RAY_MODULES"
        )


def pytest_collection_modifyitems(config, items):
    """Work units for pytest-xdist (README's ``-n auto``, with pyproject's ``--dist loadgroup``): a
    module's tests run on one worker, so that its module fixtures (planned demos, reference runs)
    are built once, and the modules that start Ray share one worker and run one after another (each
    Ray instance starts worker processes for the cores it is given: two at once would contend for
    them). Without xdist the marks do nothing."""
    for item in items:
        module = item.nodeid.split("::")[0]
        item.add_marker(pytest.mark.xdist_group("ray" if module in RAY_MODULES else module))

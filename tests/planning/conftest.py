"""The drawer task and its noise-free planner demo, shared by the planning tests."""

import pytest

from planboot.planning.demos import initial_mp_demo
from planboot.tasks.spec import load_task


@pytest.fixture(scope="module")
def task():
    return load_task("drawer")


@pytest.fixture(scope="module")
def demo(task):
    return initial_mp_demo(task)

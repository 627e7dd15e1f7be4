"""The experiment tests' task (the module's ``TASK``, with 4 rollouts per update to stay small) and
its planner demonstrations."""

import dataclasses

import pytest

from planboot.experiments.ppb import collect_demos
from planboot.tasks.spec import load_task


@pytest.fixture(scope="module")
def task(request):
    t = load_task(request.module.TASK)
    return dataclasses.replace(t, search=dataclasses.replace(t.search, rollouts=4))


@pytest.fixture(scope="module")
def demos(task):
    return collect_demos(task, log=lambda *a: None)

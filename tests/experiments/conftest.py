"""The experiment tests' task (the module's ``TASK``, with 4 rollouts per update to stay small) and
its planner demonstrations; ``engine_task`` and ``engine_demos`` are the same on each engine (the
``engine`` fixture of tests/conftest.py), for the claims that hold on either."""

import dataclasses

import pytest

from planboot.experiments.ppb import collect_demos
from planboot.tasks.spec import load_task, with_engine


@pytest.fixture(scope="module")
def task(request):
    t = load_task(request.module.TASK)
    return dataclasses.replace(t, search=dataclasses.replace(t.search, rollouts=4))


@pytest.fixture(scope="module")
def demos(task):
    return collect_demos(task, log=lambda *a: None)


@pytest.fixture(scope="module")
def engine_task(task, engine):
    return with_engine(task, engine)


@pytest.fixture(scope="module")
def engine_demos(request, task, engine_task):
    """The demos executed (and recorded) on ``engine_task``'s engine; the module's ``demos`` when that
    is the task file's own engine, so they are collected once."""
    if engine_task.sim.engine == task.sim.engine:
        return request.getfixturevalue("demos")
    return collect_demos(engine_task, log=lambda *a: None)

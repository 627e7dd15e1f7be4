"""planboot: bootstrapping motor skill learning with motion planning.

Algorithm 2 of the paper plans a kinematic demonstration with an off-the-shelf motion planner;
Algorithm 1 fits a policy to it and improves it by policy search in simulation.

The public API (documented in ``planboot.api``; stable across minor versions)::

    load_task(task)                 a built-in name, a .toml path or a mapping -> TaskSpec
    plan_demos(task)                Algorithm 2, each demo executed in the simulator -> DemoSet
    plan_demo(task)                 one demo planned, saved and replayed (planboot plan) -> PlannedDemo
    import_demo(bag, out)           a ROS bag's demonstration as a demo file (planboot demo import)
    robot_server(task)              the simulator served as a robot, a context manager (planboot robot-server)
    make_env(task)                  the gymnasium env (the paper's units, or standard=True)
    learn(task, init)               Algorithm 1 in this process, with a per-iteration callback
    run_experiment(task, ...)       arms x seeds into a resumable run directory -> Run
    open_run(path)                  a run directory read back: rows, summary, checkpoints, DataFrame
    plot_run(path)                  its curves.png redrawn from results.csv (planboot plot)
    register_learner(name, cls)     a policy class and its search, for a task's ``policy = "name"``
    register_search(name, factory)  a parameter search, for ``[search] algorithm = "name"``

Importing planboot is cheap: the engines, torch and OMPL load when first used.
"""

from importlib.metadata import version as _version

from planboot.envs import register_envs as _register_envs

__version__ = _version("planboot")  # pyproject.toml's, as installed: the one place it is written

_API = {
    "load_task": "planboot.api",
    "plan_demos": "planboot.api",
    "make_env": "planboot.api",
    "learn": "planboot.api",
    "Learned": "planboot.api",
    "run_experiment": "planboot.api",
    "open_run": "planboot.api",
    "Run": "planboot.api",
    "task_names": "planboot.api",
    "plan_demo": "planboot.api",
    "PlannedDemo": "planboot.api",
    "plot_run": "planboot.api",
    "import_demo": "planboot.api",
    "robot_server": "planboot.api",
    "register_learner": "planboot.registry",
    "register_search": "planboot.registry",
    "Learner": "planboot.experiments.learners",
    "ParameterSearch": "planboot.experiments.learners",
    "SearchContext": "planboot.experiments.learners",
    "IterationResult": "planboot.experiments.ppb",
    "TaskSpec": "planboot.tasks.spec",
    "DemoSet": "planboot.planning.demo",
    "Demo": "planboot.planning.demo",
    "PlanbootError": "planboot.errors",
    "TaskError": "planboot.errors",
    "PlanningError": "planboot.errors",
    "ConfigError": "planboot.errors",
    "RunDirectoryError": "planboot.errors",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    # lazy on purpose: ``import planboot`` stays cheap (no engine, torch or OMPL, and no task code, which a
    # plugin registered first must precede), each name's module imported when the name is first used
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'planboot' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))


# the gymnasium ids planboot/...-v0 (envs.py: imports gymnasium, and no simulator or task code)
_register_envs()

"""planboot's public Python API: what ``planboot/__init__.py`` exports.

The command line is a thin layer over these functions; a script or a notebook uses them directly::

    import planboot

    task = planboot.load_task("drawer")
    demos = planboot.plan_demos(task)              # Algorithm 2, executed in the simulator
    learned = planboot.learn(task, "planner", demos=demos, iterations=5,
                             callback=lambda r: print(r.iteration, r.normalized_return))
    run = planboot.run_experiment(task, inits=["planner", "random"], seeds=3, out="runs/mine")
    planboot.open_run("runs/mine").rows()

Everything here is stable across minor versions; the modules below it (``planboot.experiments``,
``planboot.planning`` ...) may change.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING, Any

from planboot import suites
from planboot._threads import restored_threads
from planboot.errors import ConfigError, PlanbootError, RunDirectoryError, TaskError
from planboot.experiments.plots import curves, object_axis
from planboot.experiments.rollouts import replay_demo
from planboot.experiments.run_config import make_experiment, plan_out
from planboot.experiments.store import RunStore
from planboot.planning.demo_file import DemoFileError, write_demo_file
from planboot.registry import DEMO_SOURCE, EXPERT, INITS, RECORDED, method_label
from planboot.robot.bags import DEFAULT_TOPIC, IDLE_THRESHOLD, import_bag
from planboot.robot.interface import HardwareEffects, StandInRobot
from planboot.robot.network import RobotServer
from planboot.robot.safety import SafetyLimits
from planboot.sim.engine import engine_class
from planboot.sim.env import PlanbootEnv, StandardEnv
from planboot.tasks.spec import (
    TaskSpec,
    builtin_tasks,
    task_from_dict,
    task_from_mapping,
    with_engine,
)
from planboot.tasks.spec import load_task as load_file

# The planner's modules (Algorithm 2, and Algorithm 1 and the runner, which plan demos) load PyBullet:
# each function that needs them imports them ("# heavy: pybullet"), so that ``import planboot`` and
# ``load_task`` load no engine (tests/test_api.py checks it). (SciPy is loaded all the same, through
# ``robot.bags`` -> ``planning.demo_file`` -> ``kinematics.object_model``.)
if TYPE_CHECKING:
    from planboot.experiments.ppb import IterationResult
    from planboot.planning.demo import Demo, DemoSet


# ---------------------------------------------------------------------------------------------- tasks
def load_task(task: Any, *, overrides: Sequence[str] | Mapping[str, Any] = (), engine: str | None = None) -> TaskSpec:
    """Load and validate a task.

    Parameters
    ----------
    task : str, path-like, mapping or TaskSpec
        A built-in task's name (``"drawer"``; ``planboot tasks`` lists them), the path of a task
        ``.toml`` file, a mapping with the task file's tables (its relative paths are relative to
        ``task["path"]``'s directory, or to the working directory without one), or a
        :class:`~planboot.tasks.spec.TaskSpec` (returned as it is, or on another engine).
    overrides : sequence of str or mapping, optional
        ``"section.key=value"`` settings (the command line's ``--set``), or a mapping
        ``{"npg.dapg_lambda0": 0.1}``, set in the task's tables before they are validated.
    engine : {"bullet", "mujoco"}, optional
        Simulate it on this engine instead of its ``[sim] engine``.

    Returns
    -------
    TaskSpec
        Frozen, validated; ``task.to_dict()`` is what a run directory's config.json records.

    Raises
    ------
    TaskError
        Naming the key, the value and what is accepted (unknown keys are errors).
    """
    if isinstance(task, TaskSpec):
        spec = task_from_dict(task.to_dict(), overrides) if overrides else task
    elif isinstance(task, Mapping):
        spec = task_from_mapping(task, overrides)
    elif isinstance(task, (str, PathLike)):
        spec = load_file(task, overrides)
    else:
        raise TaskError(
            f"task: got {type(task).__name__}; expected a task name, a path to a .toml file, a mapping "
            "of its tables or a TaskSpec"
        )
    return with_engine(spec, engine)


# ------------------------------------------------------------------------------------- Algorithm 2
def plan_demos(
    task: Any, *, n: int | None = None, seed: int | None = None, log: Callable[[str], None] | None = None
) -> DemoSet:
    """Plan demonstrations (Algorithm 2) and execute each in the simulator.

    Each demo plans a path in the object's configuration space (OMPL), estimates a grasp, maps the
    object path to an end-effector path and solves a collision-checked joint path that follows it;
    executing it records the (state, action) pairs that behaviour cloning fits. A demo whose
    execution moves the object less than ``[demos] min_progress`` of its plan is dropped.

    Parameters
    ----------
    task : task-like
        See :func:`load_task`.
    n : int, optional
        Demonstrations to plan (default the task's ``[demos] n``).
    seed : int, optional
        The run seed whose demonstrations these are, as ``planboot run`` plans them for that seed
        (default: the task's own ``[planning] seed``).
    log : callable, optional
        Receives one line per stage and demo (default: silent).

    Returns
    -------
    DemoSet
        ``demos`` (each a :class:`~planboot.planning.demo.Demo`: ``t``, ``q``, ``qd``, its object
        path and a per-stage ``report``), ``obs``/``actions`` (the executed pairs) and a ``report``
        of what was kept and dropped.

    Raises
    ------
    PlanningError
        With the stage that failed (``object_plan``, ``grasp``, ``robot_path``) when no demo survives.
    """
    from planboot.experiments.demo_prep import task_for_seed  # heavy: pybullet (the planner)
    from planboot.experiments.ppb import collect_demos  # heavy: pybullet (the planner)
    from planboot.planning.ompl_planner import quiet_ompl  # heavy: pybullet (the planner)

    spec = load_task(task)
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError("n", n, "an integer >= 1")
        spec = dataclasses.replace(spec, demos=dataclasses.replace(spec.demos, n=n))
    if seed is not None:
        spec = task_for_seed(spec, seed)
    quiet_ompl()
    return collect_demos(spec, log=log or (lambda *a: None))


@dataclass(frozen=True)
class PlannedDemo:
    """What :func:`plan_demo` returns: the demonstration, what replaying it did, and where it went.

    Attributes
    ----------
    task : TaskSpec
        The task as planned (its overrides and engine applied).
    demo : Demo
        The planned demonstration (``demo.report``: each stage's time and outcome, how much of the
        object path the robot path reached and why it stopped, a ``diagnosis`` when it stopped short).
    replay : dict
        The demo executed in the simulator by contact alone (``experiments.rollouts.replay_demo``):
        ``object_final``, ``fraction_of_goal``, ``object_max_fraction``, ``normalized_return`` ...
    path : Path
        The directory it was saved in (``demo_0.npz`` and ``demo_0.json``).
    horizon_warning : str
        A line saying the demo is longer than the task's horizon (its tail is never executed), or "".
    exported : list of Demo
        The demonstrations written to ``export`` (none without it).
    """

    task: TaskSpec
    demo: Demo
    replay: dict
    path: Path
    horizon_warning: str = ""
    exported: list = dataclasses.field(default_factory=list)


def plan_demo(
    task: Any,
    *,
    overrides: Sequence[str] = (),
    engine: str | None = None,
    seed: int | None = None,
    out: str | PathLike | None = None,
    gui: bool = False,
    export: str | PathLike | None = None,
    log: Callable[[str], None] | None = None,
) -> PlannedDemo:
    """Plan one demonstration (Algorithm 2), save it and replay it in the simulator: what
    ``planboot plan`` does.

    Parameters
    ----------
    task : task-like
        See :func:`load_task`; its engine must be installed.
    overrides, engine
        As :func:`load_task` takes them (``planboot plan --set``, ``--engine``).
    seed : int, optional
        The planning seed (default the task's ``[planning] seed``).
    out : path, optional
        The directory to save ``demo_0.npz`` and ``demo_0.json`` in (default ``runs/plan_TASK``,
        with ``_set-HASH`` for overrides).
    gui : bool
        Watch the replay in a PyBullet window.
    export : path, optional
        Also write a demo file (``.csv`` or ``.npz``, for ``--init demo:FILE``) of the demonstrations
        a run's planner arm starts from: all ``[demos] n`` of them as kept after execution
        (:func:`plan_demos`; a varied task's in each of its ``[demos] contexts`` training scenes,
        with the scenes' context columns), or this demo alone when ``n`` is 1 (one scene) or
        ``seed`` is given.
    log : callable, optional
        Planning's progress lines for the export's demonstrations (default: silent).

    Returns
    -------
    PlannedDemo

    Raises
    ------
    PlanningError
        With the stage that failed and why (e.g. an object out of the robot's reach).
    """
    from planboot.experiments.ppb import (  # heavy: pybullet
        collect_demos,
        horizon_line,
        longer_than_horizon,
        training_contexts,
    )
    from planboot.planning.demos import initial_mp_demo  # heavy: pybullet (the planner)
    from planboot.planning.ompl_planner import quiet_ompl  # heavy: pybullet (the planner)

    if export is not None and Path(export).suffix not in (".csv", ".npz"):
        raise DemoFileError(f"--export: got {str(export)!r}; expected a file name ending in .csv or .npz")
    spec = load_task(task, overrides=overrides, engine=engine)
    engine_class(spec.sim.engine)
    root = Path(out) if out is not None else plan_out(spec, overrides)
    quiet_ompl()
    demo = initial_mp_demo(spec, seed=seed, world=suites.of(spec))
    demo.save(root / "demo_0")
    warning = horizon_line(longer_than_horizon([demo], spec.horizon), spec.horizon)
    replay = replay_demo(spec, demo, gui=gui)
    exported = []
    if export is not None:
        # the demos a run's planner arm starts from: all demos.n of them (in every training scene of
        # a varied task), as kept after execution; a varied task's with their scenes' context columns
        alone = seed is not None or (spec.demos.n == 1 and training_contexts(spec) is None)
        exported = [demo] if alone else collect_demos(spec, log=log or (lambda *a: None)).demos
        write_demo_file(export, exported, task=spec)
    return PlannedDemo(spec, demo, replay, root, warning or "", exported)


def import_demo(
    bag: str | PathLike,
    out: str | PathLike,
    task: Any = "drawer",
    *,
    overrides: Sequence[str] = (),
    topic: str = DEFAULT_TOPIC,
    object_topic: str | None = None,
    object_joint: str | None = None,
    rate: float | None = None,
    idle_threshold: float = IDLE_THRESHOLD,
    keep_idle: bool = False,
) -> dict:
    """A ROS bag's recorded demonstration written as a demo file (``planboot demo import``), for
    ``--init demo:FILE`` or ``run_experiment(inits=["demo:FILE"])``.

    Parameters
    ----------
    bag : path
        A ROS 1 ``.bag`` file, a ROS 2 bag directory (with metadata.yaml), an ``.mcap`` or a ``.db3`` file.
    out : path
        The demo file to write, atomically: ``.csv`` or ``.npz``.
    task : task-like
        The task whose arm the joints are mapped onto and checked against (see :func:`load_task`;
        default the drawer's KUKA iiwa 7); ``overrides`` as :func:`load_task` takes them.
    topic, object_topic, object_joint, rate, idle_threshold, keep_idle
        What to read and how to resample and cut it: see ``planboot.robot.bags.import_bag``.

    Returns
    -------
    dict
        The import's report (``planboot.robot.bags.import_line`` words it): the topic, messages,
        durations before and after the idle cut, rate, samples, the joints mapped and ignored.

    Raises
    ------
    BagError
        One line, for a bag that is not one or holds no such demonstration.
    """
    if Path(out).suffix not in (".csv", ".npz"):
        raise DemoFileError(f"--out: got {str(out)!r}; expected a file name ending in .csv or .npz")
    spec = load_task(task, overrides=overrides)
    demos, report = import_bag(
        bag,
        spec,
        topic=topic,
        object_topic=object_topic,
        object_joint=object_joint,
        rate=rate,
        idle_threshold=idle_threshold,
        keep_idle=keep_idle,
    )
    write_demo_file(out, demos)
    return report


# ----------------------------------------------------------------------------------------- envs
def make_env(task: Any, *, standard: bool = False, engine: str | None = None) -> PlanbootEnv | StandardEnv:
    """A gymnasium env of the task.

    The env holds a physics engine: close it (or use it as a context manager).

    Parameters
    ----------
    task : task-like
        See :func:`load_task`.
    standard : bool
        False (default): the paper's units, :class:`~planboot.sim.env.PlanbootEnv` (actions are
        joint velocities in rad/s, observations ``[q_R, q_O]``). True: gymnasium's conventions,
        :class:`~planboot.sim.env.StandardEnv` (float32 actions in [-1, 1] scaled by the velocity
        limits, episodes truncated at the horizon), what ``gymnasium.make("planboot/...")`` gives.
    engine : str, optional
        Another physics engine than the task's.
    """
    spec = load_task(task, engine=engine)
    env = suites.make_env(spec)
    return StandardEnv(env) if standard else env


# ------------------------------------------------------------------------------------- Algorithm 1
@dataclass
class Learned:
    """What :func:`learn` returns: one :class:`~planboot.experiments.ppb.IterationResult` per
    evaluation (iteration 0 is the initial policy) and the learner, holding the final policy
    (``learner.dmp`` for a DMP, ``learner.policy`` for an MLP) and its search."""

    results: list
    learner: Any

    @property
    def final(self) -> IterationResult:
        """The last evaluation's result."""
        return self.results[-1]

    @property
    def policy(self) -> Any:
        """The final policy: a :class:`~planboot.policies.dmp.DMP` (one per joint, with the
        search's parameters) or a :class:`~planboot.policies.mlp.GaussianMLP`; a plugin learner's
        ``current_policy()``, or None if it has none."""
        current = getattr(self.learner, "current_policy", None)
        return current() if callable(current) else None


def learn(
    task: Any,
    init: str = "planner",
    *,
    seed: int = 0,
    iterations: int | None = None,
    rollouts: int | None = None,
    demos: DemoSet | None = None,
    callback: Callable[[IterationResult], Any] | None = None,
    log: Callable[[str], None] | None = None,
) -> Learned:
    """Fit a policy and improve it by policy search (Algorithm 1), in this process.

    Parameters
    ----------
    task : task-like
        See :func:`load_task`; its ``policy`` picks the learner (``"dmp"``: LWR + PI²-CMA,
        ``"mlp"``: BC + DAPG, or one added with :func:`planboot.register_learner`).
    init : {"planner", "random", "expert"} or an SB3 arm ("ppo", "sac", "bc-ppo")
        Fit the policy to demonstrations (``"planner"``; ``"expert"``: the suite's own expert's,
        recorded, as Meta-World's scripted policies), or start from a random one.
    seed : int
        Every random draw derives from it: the same seed gives the same numbers.
    iterations, rollouts : int, optional
        Policy updates E and exploration episodes K per update (default the task's ``[search]``).
    demos : DemoSet, optional
        The demonstrations to fit (default: :func:`plan_demos` for this seed, when ``init`` needs them).
    callback : callable, optional
        ``callback(result)`` after every evaluation, with its
        :class:`~planboot.experiments.ppb.IterationResult` (``iteration``, ``episodes``,
        ``normalized_return``, ``success``, ``object_final`` ...).
    log : callable, optional
        Planning's progress lines (default: silent).

    Returns
    -------
    Learned
        The results and the learner with the final policy.

    Notes
    -----
    While it learns, torch and numpy's BLAS run on one thread (``planboot._threads``: the networks
    and matrices are small); their thread counts are put back when it returns, so the callback runs
    on one thread, and the returned learner's policy on the process's own counts.
    """
    from planboot.experiments.ppb import run_ppb  # heavy: pybullet (Algorithm 1 plans its demos)

    spec = load_task(task)
    if init not in INITS or init == RECORDED:
        raise ConfigError(
            "init",
            init,
            f"one of {', '.join(i for i in INITS if i != RECORDED)} "
            "(recorded demonstrations: pass demos= with init='planner')",
        )
    budgets = {}
    for name, v in (("iterations", iterations), ("rollouts", rollouts)):
        if v is not None:
            if isinstance(v, bool) or not isinstance(v, int) or v < (2 if name == "rollouts" else 1):
                raise ConfigError(name, v, f"an integer >= {2 if name == 'rollouts' else 1}")
            budgets[name] = v
    if budgets:
        spec = dataclasses.replace(spec, search=dataclasses.replace(spec.search, **budgets))
    if demos is None and init == EXPERT:  # the suite's own expert, recorded (Meta-World's scripted policies)
        from planboot.experiments.demo_prep import expert_demos

        demos = expert_demos(spec, log=log or (lambda *a: None))
    elif demos is None and init in DEMO_SOURCE:
        demos = plan_demos(spec, seed=seed, log=log)
    learner = []
    with restored_threads():  # the learners' one torch and one BLAS thread, for this call only
        results = run_ppb(
            spec,
            init,
            seed,
            spec.search.iterations,
            demos,
            on_iteration=(lambda res, ckpt: callback(res)) if callback is not None else None,
            on_learner=learner.append,
        )
    return Learned(results, learner[0])


# ------------------------------------------------------------------------------------ experiments
def run_experiment(
    task: Any,
    *,
    inits: Sequence[str] | None = ("planner", "random"),
    seeds: int = 3,
    iterations: int | None = None,
    rollouts: int | None = None,
    out: str | PathLike | None = None,
    workers: int = 1,
    executor: str | None = None,
    address: str | None = None,
    checkpoints: str | None = None,
    trackers: Sequence[str] | None = None,
    robot: str | None = None,
    overrides: Sequence[str] = (),
    engine: str | None = None,
    gui: bool = False,
    log: Callable[[str], None] | None = print,
) -> Run:
    """Run (or resume) an experiment into a run directory: what ``planboot run`` does.

    Parameters
    ----------
    task : task-like
        See :func:`load_task`; its engine must be installed (checked before anything is written).
    inits : sequence of str
        The arms: ``"planner"``, ``"random"``, ``"demo:FILE"`` (recorded demonstrations), and the
        SB3 baselines ``"ppo"``, ``"sac"``, ``"bc-ppo"`` (the ``sb3`` extra); None: planner and random.
    seeds : int
        Seeds 0..seeds-1 of every arm.
    iterations, rollouts : int, optional
        E and K (default the task's ``[search]``).
    out : path, optional
        The run directory (default ``runs/TASK_INITS_sN_iE_kK``). An existing one with the same
        configuration resumes after its last stored iteration; a different one is refused.
    workers, executor, address
        Where the runs execute (``"serial"``, ``"process"``, ``"ray"``; see
        ``planboot.experiments.executors``). The numbers are the same whichever runs them.
    checkpoints : {"all", "last"}, optional
        Keep every iteration's checkpoint (default for a new directory) or each run's newest.
    trackers : sequence of {"tensorboard", "wandb"}, optional
        Also log every row and update there (``planboot.experiments.tracking``; their extras).
    robot : str, optional
        Run every rollout on a robot: ``"tcp://HOST:PORT"`` of a ``planboot robot-server`` (or any
        server of its protocol, ``planboot.robot.network``), or ``"sim"`` (the simulator behind the
        same interface). A feedback policy (an MLP or SB3 arm) runs there as its exported ONNX
        graph (``planboot.robot.feedback``); see the page "Running on your robot".
    overrides : sequence of str, optional
        ``"section.key=value"`` settings (``planboot run --set``), applied as :func:`load_task`
        applies them, and recorded as given: in config.json and in the default run directory's name
        (``_set-`` and a hash), so other overrides are another configuration.
    engine : {"bullet", "mujoco"}, optional
        Simulate on this engine instead of the task's ``[sim] engine`` (after ``overrides``).
    gui : bool
        Watch the runs in a PyBullet window, one after another in this process (not with ``robot``).
    log : callable or None
        Receives progress lines (default ``print``; None: silent).

    Returns
    -------
    Run
        The run directory, read back (:func:`open_run`); :meth:`Run.failures` lists the runs that
        failed (the others complete).
    """
    from planboot.experiments import runner  # heavy: pybullet (the runner plans the demos)

    spec = load_task(task, overrides=overrides, engine=engine)
    engine_class(spec.sim.engine)  # one line now, not a failure in every worker
    if robot and gui:
        raise PlanbootError("--gui: the rollouts run on --robot; expected one of --gui and --robot")
    exp = make_experiment(
        spec, None if inits is None else list(inits), seeds, iterations, rollouts, overrides=overrides, robot=robot
    )
    res = runner.run_experiment(
        exp,
        None if out is None else Path(out),
        workers=workers,
        gui=gui,
        executor=executor,
        address=address,
        checkpoints=checkpoints,
        trackers=trackers,
        log=log or (lambda *a: None),
    )
    return open_run(res["out"])


@dataclass(frozen=True)
class Run:
    """A run directory, read back as plain Python objects (:func:`open_run`).

    Attributes
    ----------
    path : Path
    config : dict
        config.json: the resolved experiment (``experiment.task`` is the task's ``to_dict()``), the
        versions it ran with, and which checkpoints it keeps.
    """

    path: Path
    config: dict

    @property
    def task(self) -> TaskSpec:
        """The task as the run resolved it (validated again)."""
        return task_from_dict(self.config["experiment"]["task"])

    @property
    def inits(self) -> list[str]:
        return list(self.config["experiment"]["inits"])

    def seeds(self, init: str) -> list[int]:
        """The seeds arm ``init`` runs."""
        exp = self.config["experiment"]
        return list((exp.get("arm_seeds") or {}).get(init, exp["seeds"]))

    def rows(self, init: str | None = None, seed: int | None = None) -> list[dict]:
        """results.csv as dicts (typed: ints, floats, bools), optionally of one arm and seed. A
        malformed row is an error naming its line."""
        return [
            r
            for r in RunStore(self.path).rows()
            if (init is None or r["init"] == init) and (seed is None or r["seed"] == seed)
        ]

    def summary(self) -> dict:
        """summary.json: per arm, iteration-0 and final normalised return with statistics (IQM and
        its bootstrap CI, the tests against the planner arm, samples to 0.8, success)."""
        path = self.path / "summary.json"
        if not path.is_file():
            raise RunDirectoryError(
                f"{str(path)!r}: no summary yet; expected a finished (or interrupted and summarised) run"
            )
        return json.loads(path.read_text())

    def failures(self) -> list[dict]:
        """The runs that failed, from summary.json (:meth:`summary`): per failed (arm, seed) its
        ``init``, ``seed``, ``error`` (one line: the exception's class and message), ``kind`` (the
        exception's class) and ``attempts``. Empty when every run completed."""
        return [{"init": arm["init"], **f} for arm in self.summary().values() for f in arm.get("failed", [])]

    def updates(self, init: str, seed: int) -> list[dict]:
        """updates/*.jsonl of one run: the search's statistics per update."""
        return RunStore(self.path).updates(init, seed)

    def checkpoint(self, init: str, seed: int, iteration: int | None = None) -> dict:
        """The learner's state after ``iteration`` (default the newest stored), as numpy arrays
        (``Learner.load_state_dict`` takes it)."""
        store = RunStore(self.path)
        if iteration is None:
            done = store.completed(self.config["experiment"]["task"]["name"], init, seed)
            if not done:
                raise RunDirectoryError(f"{str(self.path)!r}: no stored iteration of {init} seed {seed}")
            iteration = done[-1]["iteration"]
        ckpt = store.load_checkpoint(init, seed, iteration)
        if ckpt is None:
            raise RunDirectoryError(
                f"{str(self.path)!r}: no checkpoint of {init} seed {seed} iteration {iteration} (kept: {store.keep})"
            )
        return ckpt

    def to_dataframe(self):
        """results.csv as a pandas DataFrame (the ``pandas`` extra), with a ``method`` column (each
        arm's label)."""
        try:
            import pandas as pd  # optional: the pandas extra
        except ImportError:
            raise ConfigError(
                "to_dataframe", "pandas", "an installed pandas (pip install 'planboot[pandas]')"
            ) from None
        rows = self.rows()
        labels = {i: method_label(self.config["experiment"]["task"], i) for i in {r["init"] for r in rows}}
        return pd.DataFrame([{**r, "method": labels[r["init"]]} for r in rows])


def open_run(path: str | PathLike) -> Run:
    """Read a run directory (``planboot run``'s ``--out``) back.

    Raises
    ------
    RunDirectoryError
        When ``path`` holds no readable config.json.
    """
    root = Path(path)
    cfg = root / "config.json"
    try:
        config = json.loads(cfg.read_text())
    except (OSError, ValueError):
        raise RunDirectoryError(f"{str(root)!r}: not a run directory (no readable config.json)") from None
    if not isinstance(config, dict) or not isinstance(config.get("experiment"), dict):
        raise RunDirectoryError(f'{str(cfg)!r}: not a run configuration (no "experiment")')
    return Run(root, config)


def plot_run(path: str | PathLike) -> Path:
    """Redraw a run directory's curves.png from its results.csv (``planboot plot``), its arms named
    by method and its object panel labelled from config.json (plain labels without one).

    Returns
    -------
    Path
        The figure written.

    Raises
    ------
    RunDirectoryError
        When ``path`` has no results.csv, or no rows in it yet.
    """
    root = Path(path)
    store = RunStore(root)
    if not store.results.exists():
        raise RunDirectoryError(f"dir: {str(root)!r} has no results.csv; expected a run directory")
    rows = store.rows()
    if not rows:
        raise RunDirectoryError(f"dir: {str(root / 'results.csv')!r} has no rows yet")
    labels, label, goal, steps = None, None, None, None
    try:  # name the arms by method, the object panel and the steps per episode, from the run's config
        task = json.loads((root / "config.json").read_text())["experiment"]["task"]
        labels = {r["init"]: method_label(task, r["init"]) for r in rows}
        label, goal = object_axis(task)
        steps = task_from_dict(task).n_steps
    except (OSError, KeyError, TypeError, ValueError, PlanbootError):
        pass
    return curves(rows, root / "curves.png", labels=labels, object_label=label, goal=goal, steps_per_episode=steps)


@contextlib.contextmanager
def robot_server(
    task: Any,
    *,
    host: str = "127.0.0.1",
    port: int = 5555,
    effects: HardwareEffects | None = None,
    on_episode: Callable[[int, Any], Any] | None = None,
) -> Iterator[RobotServer]:
    """A task's simulator served as a robot over the network (``planboot robot-server``): a
    stand-in robot for ``run_experiment(robot="tcp://HOST:PORT")``.

    A context manager: the server is bound on entering (``server.endpoint`` is where it listens),
    answers requests while ``server.serve()`` runs (until interrupted, or its ``stop`` event is
    set), and is closed with its simulator on leaving, whatever happened.

    Parameters
    ----------
    task : task-like
        See :func:`load_task`.
    host, port
        The interface and the TCP port to listen on (``"*"``: every interface; port 0: any free one).
    effects : HardwareEffects, optional
        What a real robot adds to each episode: latency, reset time, a lagging and noisy object
        tracker, lost replies, wall-clock pacing (default: none).
    on_episode : callable, optional
        ``on_episode(k, episode)`` after the k-th episode served (``planboot.robot.interface.Episode``).
    """
    spec = load_task(task)
    effects = HardwareEffects() if effects is None else effects
    robot = StandInRobot(spec, effects=effects)
    try:
        server = RobotServer(robot, f"tcp://{host}:{port}", effects, SafetyLimits.from_task(spec), on_episode)
        try:
            server.bind()
            yield server
        finally:
            server.close()
    finally:
        robot.close()


def task_names() -> list[str]:
    """The built-in tasks' names."""
    return list(builtin_tasks())

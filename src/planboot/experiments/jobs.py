"""One (init, seed) run of an experiment, in whatever process runs it (``experiments.executors``).

Each run derives all its randomness from its own seed, writes its rows and checkpoints itself, and
resumes from its last completed iteration, so the results are the same whatever the number of
workers and however often the run was interrupted. A :class:`JobRun` is one run as it executes:
what it runs, the run directory's state it resumes from, and where each new row goes.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from planboot import suites
from planboot.errors import PlanbootError
from planboot.experiments.demo_prep import demo_dir, plan_demos, task_for_seed
from planboot.experiments.executors import Job
from planboot.experiments.ppb import run_ppb
from planboot.experiments.store import COLUMNS, RunStore, format_row
from planboot.experiments.tracking import RunTracker
from planboot.planning.demo import DemoSet
from planboot.planning.ompl_planner import quiet_ompl
from planboot.registry import DEMO_SOURCE, SB3_INITS, install_entries
from planboot.robot.interface import RobotEnv
from planboot.robot.network import connect
from planboot.tasks.spec import TaskSpec


def run_job(job: Job, on_row=None) -> int:
    """Run or resume one job of the executors (in whatever process); returns the iterations evaluated."""
    quiet_ompl()  # a worker plans its seed's demos: OMPL's Info lines must not reach the terminal
    install_entries(dict(job.plugins))
    return run_one(job.task, job.init, job.seed, job.iterations, job.out, on_row=on_row, robot=job.robot)


def run_one(
    task: TaskSpec,
    init: str,
    seed: int,
    iterations: int,
    out: str,
    gui: bool = False,
    on_row=None,
    robot: str | None = None,
) -> int:
    """Run or resume one (init, seed); returns the number of iterations evaluated in this call.

    ``on_row()`` is called after each stored iteration (the serial executor refreshes its progress
    display with it). ``robot``: the rollouts run on it (``Experiment.robot``)."""
    store = RunStore(out)
    with store.job_lock(init, seed):
        done = store.completed(task.name, init, seed)
        # a row lost or torn after its checkpoint was written (killed, power cut) comes back from it
        if store.restore_row(init, seed, done[-1]["iteration"] + 1 if done else 0):
            done = store.completed(task.name, init, seed)
        config = store.config()
        run = JobRun(task, init, seed, iterations, out, store, config, done, gui=gui, robot=robot, on_row=on_row)
        if config.get("trackers"):  # --log: TensorBoard, W&B (experiments.tracking); copies stored rows first
            run.tracker = RunTracker(config["trackers"], store, task.name, init, seed)
        try:
            if done and done[-1]["iteration"] >= iterations:
                return 0
            return _run_from(run)
        finally:
            if run.tracker is not None:
                run.tracker.close()


@dataclass
class JobRun:
    """One (init, seed) run as it executes in this process.

    ``task``, ``init``, ``seed``, ``iterations`` and ``out`` are the job's (``executors.Job``);
    ``store`` is its run directory, ``config`` the directory's config.json and ``done`` the rows of
    this run already stored (in iteration order), which it resumes after. ``gui``: a PyBullet window;
    ``robot``: the rollouts run on it (``Experiment.robot``); ``on_row()`` is called after each stored
    row; ``tracker`` also receives every row and update (``--log``)."""

    task: TaskSpec
    init: str
    seed: int
    iterations: int
    out: str
    store: RunStore
    config: dict
    done: list[dict]
    gui: bool = False
    robot: str | None = None
    on_row: Callable[[], None] | None = None
    tracker: RunTracker | None = None


def _run_from(run: JobRun) -> int:
    """Run ``run`` on from its last stored row (or from its start); returns the iterations evaluated."""
    task, init, seed, out, store, done = run.task, run.init, run.seed, run.out, run.store, run.done
    root = demo_dir(out, task, init, seed)
    if DEMO_SOURCE.get(init) == "planner" and not task.demos.shared:
        with store.job_lock("demos", seed):  # the planner arm and bc-ppo share the seed's demos: planned once
            if not DemoSet.exists(root):
                plan_demos(task_for_seed(task, seed), root, log=lambda *a: None)  # this seed's own (Algorithm 2)
    demos = DemoSet.load(root) if root is not None else None

    last = done[-1]["iteration"] if done else None
    # rows stored without the checkpoint to go on from (a run directory copied without its
    # checkpoints/, e.g. from published results): the run is recomputed from its start, and each
    # stored row must come out again, digit for digit (same seed, same numbers), before any is added
    recheck = {r["iteration"]: r for r in done} if store.restarts(init, seed, last) else {}

    def resume():
        if not done or recheck:
            return None
        ckpt = store.load_checkpoint(init, seed, last)
        if ckpt is None:  # deleted after the check above
            raise PlanbootError(
                f"run directory {out}: results for {init} seed {seed} reach iteration {last} "
                "but its checkpoint is missing"
            )
        return last, ckpt

    count = 0

    def on_iteration(res, ckpt):
        nonlocal count
        row = {
            "task": task.name,
            "init": init,
            "seed": seed,
            "iteration": res.iteration,
            "episodes": res.episodes,
            "return": res.ret,
            "normalized_return": res.normalized_return,
            "success": res.success,
            "object_final": res.object_final,
            "left_tee": res.left_tee,
        }
        if res.iteration in recheck:
            _check_recomputed(out, row, recheck[res.iteration])
            store.save_checkpoint(init, seed, res.iteration, ckpt, row=row)  # the resume state it lacked
            count += 1
            if run.on_row is not None:
                run.on_row()
            return
        store.save_checkpoint(init, seed, res.iteration, ckpt, row=row)
        store.append(row)
        if run.tracker is not None:
            run.tracker.row(row)
        count += 1
        if run.on_row is not None:
            run.on_row()

    robot_seen = [0, 0.0, 0.0, 0]  # a robot's episodes, robot time, wall time, refused, at the last update

    def on_update(it, stats):
        if run.robot is not None:  # what the update cost on the robot (RobotEnv.stats), as a lab plans robot time
            st = env.stats
            now = [st.episodes, st.robot_seconds, st.wall_seconds, st.refused]
            stats = {
                **stats,
                "robot_episodes": now[0] - robot_seen[0],
                "robot_seconds": now[1] - robot_seen[1],
                "robot_wall_seconds": now[2] - robot_seen[2],
                "robot_refused": now[3] - robot_seen[3],
            }
            robot_seen[:] = now
        store.append_update(init, seed, it, stats)
        if run.tracker is not None:
            run.tracker.update(it, stats)

    env = suites.make_env(task, gui=run.gui) if run.gui else None
    if run.robot is not None:
        env = RobotEnv(connect(run.robot, task), task)
    try:
        # an SB3 arm runs with what config.json records for it (whatever this process's defaults are)
        settings = run.config.get("experiment", {}).get("sb3", {}).get(init) if init in SB3_INITS else None
        run_ppb(
            task,
            init,
            seed,
            run.iterations,
            demos,
            env=env,
            resume=resume,
            on_iteration=on_iteration,
            on_update=on_update,
            settings=settings,
        )
    finally:
        if env is not None:
            env.close()
    return count


def _check_recomputed(out, row: dict, stored: dict) -> None:
    """A stored row of a run recomputed from its start (its checkpoint missing) must come out again,
    as results.csv writes it: else the run stops, naming the first column that differs."""
    if format_row(row) == format_row(stored):
        return
    key = next(c for c in COLUMNS if format_row({**stored, c: row[c]}) != format_row(stored))
    raise PlanbootError(
        f"run directory {out}: {row['init']} seed {row['seed']} has rows but not its checkpoint, so it was "
        f"recomputed from its start, and iteration {row['iteration']}'s {key} came out {row[key]!r} where "
        f"results.csv has {stored[key]!r}; expected the same numbers (the same code, on the same kind of machine): "
        "delete that run's rows to start it afresh, or resume where its checkpoint is"
    )

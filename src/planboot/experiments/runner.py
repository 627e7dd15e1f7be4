"""Run an experiment: every (init, seed) of one task, on an executor (``experiments.executors``).

The unit of work is one (init, seed) run of Algorithm 1. Each run derives all its randomness from its
own seed, writes its rows and checkpoints itself, and resumes from its last completed iteration, so
the results are the same whatever the number of workers and however often the run was interrupted.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planboot import __version__
from planboot import suites
from planboot.errors import ConfigError, PlanbootError
from planboot.experiments.executors import Failure, Job, error_text, execute
from planboot.experiments.ppb import run_ppb, success_criterion
from planboot.experiments.stats import estimate_text, summarise
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_json
from planboot.registry import (
    DEFAULT_ENGINE, DEMO_SOURCE, INITS, RECORDED, SB3_INITS, install_entries, method_label, method_labels,
    plugin_entries,
)
from planboot.tasks.spec import TaskSpec, override_texts


@dataclass(frozen=True)
class Experiment:
    task: TaskSpec
    inits: tuple[str, ...]
    seeds: tuple[int, ...]
    iterations: int
    rollouts: int
    demo_file: str | None = None  # the recorded demonstrations of init "demo" (absolute path)
    arm_seeds: tuple[tuple[str, tuple[int, ...]], ...] = ()  # arms run on other seeds than ``seeds``
    overrides: tuple[str, ...] = ()  # the --set KEY=VALUE the task was loaded with, as given (already in ``task``)
    robot: str | None = None  # the robot the rollouts run on (--robot tcp://HOST:PORT, or sim); None: the simulator

    def seeds_of(self, init: str) -> tuple[int, ...]:
        """The seeds arm ``init`` runs (``seeds`` unless ``arm_seeds`` says otherwise)."""
        return dict(self.arm_seeds).get(init, self.seeds)

    def runs(self) -> list[tuple[str, int]]:
        """Every (init, seed) run of the experiment."""
        return [(i, s) for i in self.inits for s in self.seeds_of(i)]

    def resolved_task(self) -> TaskSpec:
        search = dataclasses.replace(self.task.search, iterations=self.iterations, rollouts=self.rollouts)
        return dataclasses.replace(self.task, search=search)

    def to_dict(self) -> dict:
        return {
            "task": self.resolved_task().to_dict(),
            "inits": list(self.inits),
            "seeds": list(self.seeds),
            "iterations": self.iterations,
            "rollouts": self.rollouts,
            **({"demo_file": self.demo_file, "demo_file_sha256": _sha256(self.demo_file)} if self.demo_file else {}),
            **({"arm_seeds": {i: list(s) for i, s in self.arm_seeds}} if self.arm_seeds else {}),
            # only when given: a run directory of before --set (no key) is the same configuration
            **({"overrides": list(self.overrides)} if self.overrides else {}),
            # only when given: where the rollouts ran (the endpoint, not the client's timeouts)
            **({"robot": robot_endpoint(self.robot)} if self.robot else {}),
            **({"sb3": sb3_settings(self.resolved_task(), sb3)} if (sb3 := [i for i in self.inits if i in SB3_INITS])
               else {}),
        }


def robot_endpoint(address: str) -> str:
    """What a run directory records of ``--robot``: ``sim``, or the robot's ``tcp://HOST:PORT``."""
    if address == "sim":
        return address
    from planboot.robot.network import endpoint_of

    return endpoint_of(address)


def sb3_settings(task: TaskSpec, inits) -> dict:
    """What each SB3 arm runs with (config.json): its hyperparameters and the library's version."""
    from importlib.metadata import version

    from planboot.experiments.sb3 import hyperparameters

    return {i: {"algorithm": SB3_INITS[i][0], "stable_baselines3": version("stable-baselines3"),
                **hyperparameters(task, i)} for i in inits}


def _sha256(path: str) -> str:
    """SHA-256 of a demo file; of a directory (a ROS 2 bag), of its files' relative paths and
    contents in path order, so a resume sees any change to any of them."""
    import hashlib

    path = Path(path)
    if not path.is_dir():
        return hashlib.sha256(path.read_bytes()).hexdigest()
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(f.relative_to(path).as_posix().encode() + b"\0" + hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def make_experiment(task: TaskSpec, inits: list[str] | None = None, seeds: int = 3,
                    iterations: int | None = None, rollouts: int | None = None,
                    arm_seeds: dict[str, int] | None = None, overrides=(), robot: str | None = None) -> Experiment:
    """``inits``: "planner", "random", "demo:FILE" (recorded demonstrations: a demo file, see
    ``planning.demo_file``, or a ROS bag, see ``robot.bags``) and the SB3 baselines "ppo", "sac", "bc-ppo" (``experiments.sb3``);
    default planner and random. ``arm_seeds``: init -> a number of seeds other than ``seeds``.
    ``overrides``: the ``--set`` texts ``task`` was loaded with (``load_task``), recorded in
    config.json and in the default run directory's name. ``robot``: run every rollout through a robot
    (``tcp://HOST:PORT`` of a ``planboot robot-server``, or ``sim`` for the simulator behind the same
    interface; ``planboot.robot``): DMP arms only."""
    inits = ["planner", "random"] if inits is None else list(inits)
    demo_file = None
    for k, i in enumerate(inits):
        if i.startswith("demo:"):
            if demo_file is not None:
                raise ConfigError("--init", ",".join(inits), "at most one demo:FILE")
            demo_file = str(Path(i[5:]).resolve())
            if not Path(demo_file).exists():
                raise ConfigError("--init", i, "demo:FILE with an existing .csv or .npz demo file or ROS bag "
                                  "(.bag, .mcap, a ROS 2 bag directory)")
            inits[k] = "demo"
            from planboot.robot.bags import read_demos

            read_demos(demo_file, task)  # validated now, before anything is written
        elif i not in INITS or i == RECORDED:
            raise ConfigError("--init", i, f"a comma-separated list of {', '.join(x for x in INITS if x != RECORDED)} "
                              "and demo:FILE")
        elif i in SB3_INITS:
            from planboot.experiments.sb3 import require_sb3

            require_sb3(i)
    if len(set(inits)) != len(inits) or not inits:
        raise ConfigError("--init", ",".join(inits), "distinct initialisations, at least one")
    if robot is not None:
        check_robot_arms(task, inits, robot)
    for name, v in (("--seeds", seeds), ("--iterations", iterations), ("--rollouts", rollouts)):
        if v is not None and v < 1:
            raise ConfigError(name, v, "an integer >= 1")
    if rollouts is not None and rollouts < 2:
        raise ConfigError("--rollouts", rollouts, "an integer >= 2 (a search update compares at least two rollouts)")
    arm_seeds = dict(arm_seeds or {})
    for i, n in arm_seeds.items():
        if i not in inits:
            raise ConfigError("arm_seeds", i, f"an arm of the experiment ({', '.join(inits)})")
        if not isinstance(n, int) or n < 1:
            raise ConfigError(f"arm_seeds.{i}", n, "an integer >= 1")
    return Experiment(
        task=task,
        inits=tuple(inits),
        arm_seeds=tuple((i, tuple(range(n))) for i, n in arm_seeds.items() if n != seeds),
        seeds=tuple(range(seeds)),
        iterations=task.search.iterations if iterations is None else iterations,
        rollouts=task.search.rollouts if rollouts is None else rollouts,
        demo_file=demo_file,
        overrides=override_texts(overrides),
        robot=robot,
    )


def check_robot_arms(task: TaskSpec, inits, robot: str) -> None:
    """``--robot`` runs episodes the robot executes whole: a DMP (a trajectory it tracks) can, a
    feedback policy that reads the state every step (an MLP, an SB3 arm) cannot. The address is
    checked too (``robot.network.parse_address``)."""
    if robot != "sim":
        from planboot.robot.network import parse_address

        parse_address(robot)
    feedback = [i for i in inits if i in SB3_INITS]
    if feedback:
        raise ConfigError("--init", ",".join(inits), f"DMP arms only with --robot (planner, random, demo:FILE; "
                          f"{feedback[0]} is a feedback policy the robot interface does not stream)")
    if task.policy != "dmp":
        raise ConfigError("policy", task.policy, "'dmp' with --robot (the robot executes whole trajectories; a "
                          "feedback policy reads the state at every step)")


def versions() -> dict:
    import gymnasium
    import scipy
    from importlib.metadata import version

    return {
        "planboot": __version__,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "gymnasium": gymnasium.__version__,
        "pybullet": version("pybullet"),
        "ompl": version("ompl"),
    }


def overrides_suffix(overrides) -> str:
    """What a default output directory adds for ``--set`` overrides: ``_set-`` and 8 hex digits of
    their SHA-256 (in order, as given; ``""`` for none), so other overrides are another directory."""
    import hashlib

    texts = override_texts(overrides)
    return f"_set-{hashlib.sha256(chr(10).join(texts).encode()).hexdigest()[:8]}" if texts else ""


def default_out(exp: Experiment) -> Path:
    """``runs/TASK_INITS_sN_iE_kK``, with ``_ENGINE`` after it for an engine other than the default,
    ``_set-HASH`` for ``--set`` overrides (``overrides_suffix``) and ``_robot`` with ``--robot``."""
    engine = exp.task.sim.engine
    suffix = (f"_{engine}" if engine != DEFAULT_ENGINE else "") + overrides_suffix(exp.overrides) + (
        "_robot" if exp.robot else "")
    return Path("runs") / f"{exp.task.name}_{'-'.join(exp.inits)}_s{len(exp.seeds)}_i{exp.iterations}_k{exp.rollouts}{suffix}"


# ------------------------------------------------------------------------------------------------
# One (init, seed) run, in whatever process
# ------------------------------------------------------------------------------------------------


def run_job(job: Job, on_row=None) -> int:
    """Run or resume one job of the executors (in whatever process); returns the iterations evaluated."""
    from planboot.planning.ompl_planner import quiet_ompl

    quiet_ompl()  # a worker plans its seed's demos: OMPL's Info lines must not reach the terminal
    install_entries(dict(job.plugins))
    return run_one(job.task, job.init, job.seed, job.iterations, job.out, on_row=on_row, robot=job.robot)


def run_one(task: TaskSpec, init: str, seed: int, iterations: int, out: str, gui: bool = False,
            on_row=None, robot: str | None = None) -> int:
    """Run or resume one (init, seed); returns the number of iterations evaluated in this call.

    ``on_row()`` is called after each stored iteration (the serial executor refreshes its progress
    display with it). ``robot``: the rollouts run on it (``Experiment.robot``)."""
    store = RunStore(out)
    with store.job_lock(init, seed):
        return _run_one_locked(task, init, seed, iterations, out, store, gui, on_row, robot)


def _run_one_locked(task, init, seed, iterations, out, store, gui, on_row, robot=None) -> int:
    done = store.completed(task.name, init, seed)
    # a row lost or torn after its checkpoint was written (killed, power cut) comes back from it
    if store.restore_row(init, seed, done[-1]["iteration"] + 1 if done else 0):
        done = store.completed(task.name, init, seed)
    config = store.config()
    tracker = None
    if config.get("trackers"):  # --log: TensorBoard, W&B (experiments.tracking); copies stored rows first
        from planboot.experiments.tracking import RunTracker

        tracker = RunTracker(config["trackers"], store, task.name, init, seed)
    try:
        if done and done[-1]["iteration"] >= iterations:
            return 0
        return _run_from(task, init, seed, iterations, out, store, gui, on_row, done, config, tracker, robot)
    finally:
        if tracker is not None:
            tracker.close()


def _run_from(task, init, seed, iterations, out, store, gui, on_row, done, config, tracker, robot=None) -> int:
    from planboot.planning.demos import DemoSet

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
            raise PlanbootError(f"run directory {out}: results for {init} seed {seed} reach iteration {last} "
                                "but its checkpoint is missing")
        return last, ckpt

    count = 0

    def on_iteration(res, ckpt):
        nonlocal count
        row = {
            "task": task.name, "init": init, "seed": seed, "iteration": res.iteration,
            "episodes": res.episodes, "return": res.ret, "normalized_return": res.normalized_return,
            "success": res.success, "object_final": res.object_final, "left_tee": res.left_tee,
        }
        if res.iteration in recheck:
            _check_recomputed(out, row, recheck[res.iteration])
            store.save_checkpoint(init, seed, res.iteration, ckpt, row=row)  # the resume state it lacked
            count += 1
            if on_row is not None:
                on_row()
            return
        store.save_checkpoint(init, seed, res.iteration, ckpt, row=row)
        store.append(row)
        if tracker is not None:
            tracker.row(row)
        count += 1
        if on_row is not None:
            on_row()

    robot_seen = [0, 0.0, 0.0, 0]  # a robot's episodes, robot time, wall time, refused, at the last update

    def on_update(it, stats):
        if robot is not None:  # what the update cost on the robot (RobotEnv.stats), as a lab plans robot time
            st = env.stats
            now = [st.episodes, st.robot_seconds, st.wall_seconds, st.refused]
            stats = {**stats, "robot_episodes": now[0] - robot_seen[0], "robot_seconds": now[1] - robot_seen[1],
                     "robot_wall_seconds": now[2] - robot_seen[2], "robot_refused": now[3] - robot_seen[3]}
            robot_seen[:] = now
        store.append_update(init, seed, it, stats)
        if tracker is not None:
            tracker.update(it, stats)

    env = suites.make_env(task, gui=gui) if gui else None
    if robot is not None:
        from planboot.robot.interface import RobotEnv
        from planboot.robot.network import connect

        env = RobotEnv(connect(robot, task), task)
    try:
        # an SB3 arm runs with what config.json records for it (whatever this process's defaults are)
        settings = (config.get("experiment", {}).get("sb3", {}).get(init) if init in SB3_INITS else None)
        run_ppb(task, init, seed, iterations, demos, env=env, resume=resume, on_iteration=on_iteration,
                on_update=on_update, settings=settings)
    finally:
        if env is not None:
            env.close()
    return count


def _check_recomputed(out, row: dict, stored: dict) -> None:
    """A stored row of a run recomputed from its start (its checkpoint missing) must come out again,
    as results.csv writes it: else the run stops, naming the first column that differs."""
    from planboot.experiments.store import COLUMNS, format_row

    if format_row(row) == format_row(stored):
        return
    key = next(c for c in COLUMNS if format_row({**stored, c: row[c]}) != format_row(stored))
    raise PlanbootError(
        f"run directory {out}: {row['init']} seed {row['seed']} has rows but not its checkpoint, so it was "
        f"recomputed from its start, and iteration {row['iteration']}'s {key} came out {row[key]!r} where "
        f"results.csv has {stored[key]!r}; expected the same numbers (the same code, on the same kind of machine): "
        "delete that run's rows to start it afresh, or resume where its checkpoint is")


# ------------------------------------------------------------------------------------------------
# The whole experiment
# ------------------------------------------------------------------------------------------------


class Progress:
    """A one-line progress display on stderr (rewritten in place on a terminal)."""

    def __init__(self, total: int, label: str, stream=None):
        self.total = total
        self.label = label
        self.stream = sys.stderr if stream is None else stream  # (the stderr of now, not of import time)
        self.t0 = time.monotonic()
        self.tty = self.stream.isatty()
        self._last_print = -1.0
        self._last_n = -1
        self._w0: float | None = None

    def update(self, n: int, extra: str = "", work_done: float | None = None) -> None:
        """``n`` of ``total`` iterations stored. ``work_done`` (0..1, default n / total) is the
        fraction of the expected work done, for the ETA when iterations differ in cost; it counts
        from where this display started, so a resumed run's ETA is not skewed by earlier work."""
        now = time.monotonic() - self.t0
        frac = n / self.total if self.total else 1.0
        w = frac if work_done is None else work_done
        if self._w0 is None:
            self._w0 = w
        if n == self._last_n:
            return
        if not self.tty and n < self.total and now - self._last_print < 10.0:
            return
        self._last_print, self._last_n = now, n
        eta = (now / (w - self._w0) * (1.0 - w)) if w > self._w0 else float("nan")
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        line = f"{self.label} [{bar}] {n}/{self.total} iterations  {now:6.0f}s elapsed"
        if n < self.total and math.isfinite(eta):
            line += f"  ~{eta:.0f}s left"
        if extra:
            line += f"  {extra}"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


DEMO_DIRS = {"planner": "demos", "demo": "demos_recorded"}  # where each fitted arm's DemoSet lives
SEED_STRIDE = 1000  # planning seeds of run seed s: planning.seed + SEED_STRIDE s + k (k < demos.n <= 1000)


def demo_dir(out: str | Path, task: TaskSpec, init: str, seed: int) -> Path | None:
    """Where the demonstrations of (init, seed) live in run directory ``out``: ``demos/seed_<s>/``
    for the planner arm (each seed plans its own), ``demos/`` when ``demos.shared`` is set,
    ``demos_recorded/`` for recorded ones (``--init demo:FILE``); None for an arm without demos."""
    source = DEMO_SOURCE.get(init)  # bc-ppo clones the planner arm's demos
    if source is None:
        return None
    root = Path(out) / DEMO_DIRS[source]
    return root / f"seed_{seed}" if source == "planner" and not task.demos.shared else root


def task_for_seed(task: TaskSpec, seed: int) -> TaskSpec:
    """The task as run seed ``seed``'s planner sees it: planning seed ``planning.seed + 1000 seed``
    (unchanged for seed 0, and for every seed when ``demos.shared`` is set)."""
    if task.demos.shared or seed == 0:
        return task
    return dataclasses.replace(task, planning=dataclasses.replace(
        task.planning, seed=task.planning.seed + SEED_STRIDE * int(seed)))


def plan_demos(task: TaskSpec, root: Path, log=print) -> "DemoSet":
    """Algorithm 2, ``task.demos.n`` times, each demo executed in the simulator (``ppb.collect_demos``);
    saved into ``root`` (its ``report.json``, written last, marks the set complete)."""
    from planboot.experiments.ppb import collect_demos

    ds = collect_demos(task, log=log)
    ds.save(root)
    return ds


def demo_lines(ds: "DemoSet", label: str = "") -> list[str]:
    """What planning and executing a DemoSet gave, one line per kept demo (``plan`` and ``run`` print it)."""
    lines = []
    for demo, ex in zip(ds.demos, (e for e in ds.report["executed"] if e["demo"] in ds.report["kept"])):
        st = demo.report["stages"]
        lines.append(f"  {label}demo {demo.report['index']}: " + ", ".join(f"{k} {v['seconds']:.2f}s" for k, v in st.items())
                     + f"; reached {100 * demo.report['reached_fraction']:.0f}% of the object path"
                     f" ({demo.report['stop_reason']}), {demo.duration:.2f}s long;"
                     f" executed: object {100 * ex['executed_progress']:.0f}% of the way")
    if ds.report["dropped"]:
        lines.append(f"  {label}kept {len(ds.demos)} of {ds.report['planned']} demonstrations")
    diagnosed = [d for d in ds.demos if d.report.get("diagnosis")]
    if diagnosed:  # why the first of them stopped short, and what to change (the others stop alike)
        d = diagnosed[0]
        lines.append(f"  {label}demo {d.report['index']}: {d.report['diagnosis']}")
    from planboot.experiments.ppb import horizon_line

    warn = horizon_line(ds.report.get("longer_than_horizon", []), ds.report.get("horizon", 0.0), label)
    if warn:
        lines.append(f"  {warn}")
    return lines


def prepare_demos(exp: Experiment, out: Path, log=print) -> None:
    """With ``demos.shared``: plan and execute the demonstrations once, for every seed, and keep them
    in the run directory. (Otherwise each seed's run plans its own: :func:`run_one`.)"""
    from planboot.planning.demos import DemoSet

    task = exp.resolved_task()
    root = demo_dir(out, task, "planner", 0)
    if DemoSet.exists(root):
        return
    log(f"planning {task.demos.n} demonstration{'s' if task.demos.n > 1 else ''} for {task.name}, shared by "
        "every seed (Algorithm 2) ...")
    for line in demo_lines(plan_demos(task, root, log=log)):
        log(line)


def prepare_recorded_demos(exp: Experiment, out: Path, log=print) -> None:
    """Read, validate and execute the recorded demonstrations once (``--init demo:FILE``: a demo
    file, or a ROS bag imported with ``robot.bags``' defaults)."""
    from planboot.experiments.ppb import recorded_demos
    from planboot.planning.demos import DemoSet
    from planboot.robot.bags import import_line, read_demos

    root = out / DEMO_DIRS["demo"]
    if DemoSet.exists(root):
        return
    task = exp.resolved_task()
    demos = read_demos(exp.demo_file, task)
    log(f"recorded demonstrations for {task.name}: {len(demos)} from {exp.demo_file}")
    if "bag" in demos[0].report:  # a ROS bag, imported with the defaults: what the import did
        log(f"  {import_line(demos[0].report['bag'])}")
    recorded_demos(task, demos, log).save(root)


def run_experiment(exp: Experiment, out: Path | None = None, workers: int = 1, gui: bool = False,
                   log=print, executor: str | None = None, address: str | None = None,
                   checkpoints: str | None = None, trackers=None) -> dict:
    """Run (or resume) every (init, seed) of ``exp`` into ``out``; returns the summary.

    ``executor`` (see ``experiments.executors``): default ``"process"`` with more than one worker,
    else ``"serial"``; ``gui`` runs serially in a PyBullet window. ``checkpoints`` (``store.CHECKPOINTS``):
    keep every iteration's or only the newest (default: "all" for a new directory, else its own choice).
    ``trackers``: ``"tensorboard"``, ``"wandb"`` (``experiments.tracking``; default: the directory's own).
    """
    if workers < 1:
        raise ConfigError("--workers", workers, "an integer >= 1")
    executor = executor or ("process" if workers > 1 and not gui else "serial")
    out = Path(out) if out is not None else default_out(exp)
    store = RunStore(out)
    with store.lock():
        jobs, unplanned = jobs_of(exp, out, start_run(exp, store, log, checkpoints, trackers))
        progress = Progress(len(jobs) * (exp.iterations + 1), exp.task.name)
        poll = lambda: progress.update(count_rows([(exp, store)]))  # noqa: E731
        poll()
        if gui:
            failures = []
            for job in jobs:
                run_one(job.task, job.init, job.seed, job.iterations, job.out, gui=True, on_row=poll)
        else:
            failures = execute(jobs, executor, run=run_job, workers=workers, address=address, poll=poll, log=log)
        progress.close()
        return finish_run(exp, store, unplanned + failures)


def start_run(exp: Experiment, store: RunStore, log=print, checkpoints: str | None = None,
              trackers=None) -> dict[str, Exception]:
    """Create or check the run directory and plan the demos once; ``checkpoints`` ("all", "last" or
    None: the directory's own choice, "all" for a new one) is what it keeps of each run's checkpoints.

    Returns the arms that cannot run, with why: the planner arm when Algorithm 2 failed (a
    :class:`PlanningError`: its stage and what went wrong, e.g. the planner's time limit). The
    other arms go on; :func:`jobs_of` turns the failed arm's seeds into reported failures.
    """
    from planboot.errors import PlanningError

    from planboot.experiments.store import CHECKPOINTS

    if checkpoints is not None and checkpoints not in CHECKPOINTS:
        raise ConfigError("--checkpoints", checkpoints, f"one of {', '.join(CHECKPOINTS)}")
    if trackers is not None:
        from planboot.experiments.tracking import check_trackers

        trackers = list(check_trackers(trackers))
    config = {"experiment": exp.to_dict(), "versions": versions(),
              **({"checkpoints": checkpoints} if checkpoints is not None else {}),
              **({"trackers": trackers} if trackers is not None else {})}
    if store.init(config):
        log(f"resuming {store.root}")
    unplanned = {}
    planned = [i for i in exp.inits if DEMO_SOURCE.get(i) == "planner"]
    if planned and not exp.task.demos.shared:
        log(f"{exp.task.name}: each seed plans its own {plural(exp.task.demos.n, 'demonstration')} "
            "(Algorithm 2) in its run")
    elif planned:
        try:
            prepare_demos(exp, store.root, log)
        except PlanningError as e:
            unplanned.update({i: e for i in planned})
            log(f"{exp.task.name}: no planner demonstration, its {len(exp.seeds)} seed(s) fail: {e}")
    if "demo" in exp.inits:
        prepare_recorded_demos(exp, store.root, log)
    return unplanned


def plural(k: int, word: str) -> str:
    """``'1 seed'``, ``'3 seeds'``: a count and its word, for progress and log lines."""
    return f"{k} {word}{'' if k == 1 else 's'}"


def jobs_of(exp: Experiment, out: Path, unplanned: dict[str, Exception] | None = None) -> tuple[list[Job], list[Failure]]:
    """The experiment's (init, seed) runs, and the failures of the arms in ``unplanned`` (from
    :func:`start_run`), which do not run."""
    task = exp.resolved_task()
    unplanned = unplanned or {}
    plugins = tuple(plugin_entries(task.policy, task.search.algorithm).items())
    jobs = [Job(task, init, seed, exp.iterations, str(out), plugins, exp.robot) for init in exp.inits
            for seed in exp.seeds_of(init)]
    return ([j for j in jobs if j.init not in unplanned],
            [Failure(j, error_text(unplanned[j.init]), 0, type(unplanned[j.init]).__name__) for j in jobs
             if j.init in unplanned])


def stored_rows(runs) -> list[dict]:
    """The stored rows that belong to the given (experiment, store) pairs (what progress counts)."""
    return [r for exp, store in runs for r in store.rows() if r["task"] == exp.task.name
            and r["init"] in exp.inits and r["seed"] in exp.seeds_of(r["init"]) and r["iteration"] <= exp.iterations]


def count_rows(runs) -> int:
    return len(stored_rows(runs))


def finish_run(exp: Experiment, store: RunStore, failures=()) -> dict:
    """Write the run's summary.json (failed runs included) and curves.png; returns both."""
    from planboot.experiments.plots import curves, object_axis

    task = exp.resolved_task()
    rows = [r for r in store.rows() if r["task"] == task.name]
    # every arm named, whatever arms exist (method_label gives an unknown init back as itself)
    methods = {**method_labels(task), **{i: method_label(task, i) for i in sorted({*exp.inits, *(r["init"] for r in rows)})}}
    summary = summarise(rows, iteration_final=exp.iterations, methods=methods, steps_per_episode=task.n_steps)
    for arm in summary.values():
        arm["success_criterion"] = success_criterion(task)
    # in (init, seed) order, whatever order the workers finished in: the same summary from any executor
    failed = sorted((f.to_dict() for f in failures if f.job.task.name == task.name),
                    key=lambda f: (f["init"], f["seed"]))
    for f in failed:  # listed with its arm: which seeds failed, and why
        arm = summary.setdefault(f"{task.name}/{f['init']}", {
            "task": task.name, "init": f["init"], "method": methods.get(f["init"], f["init"]), "seeds": 0})
        arm.setdefault("failed", []).append({"seed": f["seed"], "error": f["error"], "kind": f["kind"],
                                             "attempts": f["attempts"]})
    for init in ("planner", "demo"):
        arm = summary.get(f"{task.name}/{init}")
        if arm is not None and init in exp.inits:
            arm["bootstrap"] = bootstrap_summary(store.root, task, init, exp.seeds)
    atomic_write_json(store.root / "summary.json", summary)
    if rows:
        label, goal = object_axis(task.to_dict())
        curves(rows, store.root / "curves.png", labels=methods, object_label=label, goal=goal,
               steps_per_episode=task.n_steps)
    return {"out": str(store.root), "summary": summary, "failures": failed}


def bootstrap_summary(out: Path, task: TaskSpec, init: str, seeds) -> dict:
    """What the bootstrap of an arm fitted to demonstrations cost, per seed and on average: the
    planning wall time (Algorithm 2, all ``demos.n`` attempts; 0 for recorded demos) and the
    simulator episodes spent executing the demos (already in the ``episodes`` column), with how many
    demos were kept and how far they moved the object when executed. ``missing``: the seeds whose
    demonstrations are not in the run directory (one copied without its ``demos/``, e.g. a published
    reproduction's rows in a fresh checkout): what they cost is not known here, and not counted."""
    from planboot.planning.demos import DemoSet

    per_seed, long, missing = [], [], []
    for seed in seeds:
        root = demo_dir(out, task, init, seed)
        if not DemoSet.exists(root):
            missing.append(int(seed))
            continue
        rep = json.loads((root / "report.json").read_text())
        moved = [e["executed_progress"] for e in rep["executed"] if e["demo"] in rep["kept"]]
        long += [{**e, "demo": f"{e['demo']} of seed {seed}"} for e in rep.get("longer_than_horizon", [])]
        per_seed.append({"seed": int(seed), "planning_seed": rep.get("planning_seed"),
                         "planning_seconds": float(rep.get("planning_seconds", 0.0)),
                         "episodes": len(rep["executed"]), "planned": rep["planned"] or len(rep["executed"]), "kept": len(rep["kept"]),
                         "executed_progress_min": min(moved), "executed_progress_max": max(moved)})
    out_d = {"shared": bool(task.demos.shared) if init == "planner" else True, "per_seed": per_seed,
             "horizon": task.horizon, "longer_than_horizon": long, "missing": missing}
    if per_seed:
        out_d.update(bootstrap_means(per_seed))
    return out_d


def bootstrap_means(per_seed: list[dict]) -> dict:
    """A bootstrap block's averages over its ``per_seed`` entries: planning wall time and demo episodes."""
    return {"planning_seconds_mean": float(np.mean([p["planning_seconds"] for p in per_seed])),
            "episodes_mean": float(np.mean([p["episodes"] for p in per_seed]))}


def format_summary(summary: dict) -> str:
    """The table ``planboot run`` prints: normalised return at iteration 0 and at the end, mean ±
    s.e. over seeds, the final interquartile mean with its 95 % stratified-bootstrap CI over seeds
    (``experiments.stats.iqm_ci``), and where the object ended (mean over seeds) with the success rate."""
    w = max([len(s.get("method", s["init"])) for s in summary.values()] + [6])
    free = any(s.get("final_left_tee_rate") is not None for s in summary.values())
    suite = any(str(s.get("success_criterion", "")).startswith("suite") for s in summary.values())
    head = "suite success" if suite else "success"
    lines = [f"{'task':<10} {'method':<{w}} {'seeds':>5}  {'iteration 0':>17}  {'final':>17}  {'IQM [95% CI]':<24}  "
             f"{'object 0 → final':>16} {head:>7}" + (f" {'left tee 0 → final':>18}" if free else "")
             + "   (normalised return, mean ± s.e., final IQM [95 % bootstrap CI over seeds]; "
             "object q_O at the end of the episode, mean)"]
    for s in summary.values():
        if "final_mean" not in s:  # every seed of this arm failed
            lines.append(f"{s['task']:<10} {s.get('method', s['init']):<{w}} {0:>5}  (no completed run)")
            continue
        iqm = estimate_text(s.get("final_iqm"), s.get("final_iqm_ci"))
        line = (
            f"{s['task']:<10} {s.get('method', s['init']):<{w}} {s['seeds']:>5}  "
            f"{s['iteration0_mean']:>8.3f} ± {s['iteration0_se']:<6.3f}  "
            f"{s['final_mean']:>8.3f} ± {s['final_se']:<6.3f}  {iqm:<24}  "
            f"{s['iteration0_object_mean']:>7.3f} → {s['final_object_mean']:<6.3f} {s['final_success_rate']:>{len(head)}.0%}"
        )
        if free:
            a, b = s.get("iteration0_left_tee_rate"), s.get("final_left_tee_rate")
            line += f" {'' if a is None else f'{a:.0%}':>9} → {'' if b is None else f'{b:.0%}':<6}"
        lines.append(line + f"   (iteration {s['final_iteration']})")
    for s in summary.values():
        b = s.get("bootstrap")
        if b and b["per_seed"]:
            where = "one set shared by every seed" if b["shared"] else "each seed its own"
            lines.append(f"{s['task']}/{s['init']} demonstrations ({where}): planning {b['planning_seconds_mean']:.1f} s "
                         f"and {b['episodes_mean']:.3g} executed episodes per seed (counted in `episodes`)")
            for p in (b["per_seed"] if not b["shared"] else b["per_seed"][:1]):
                lines.append(f"  seed {p['seed']}: kept {p['kept']} of {p['planned']}, executed: object "
                             f"{100 * p['executed_progress_min']:.0f}-{100 * p['executed_progress_max']:.0f}% of the way")
            long = b.get("longer_than_horizon", [])
            if long:
                from planboot.experiments.ppb import horizon_line

                shown = long if not b["shared"] else [{**e, "demo": e["demo"].split(" of seed")[0]} for e in long
                                                      if e["demo"].endswith(" of seed 0")]
                lines.append(f"  {horizon_line(shown, b['horizon'])}")
    for s in summary.values():
        for f in s.get("failed", []):
            lines.append(f"FAILED {s['task']}/{s['init']}/seed {f['seed']}: {f['error']}")
    return "\n".join(lines)



"""Run an experiment: every (init, seed) of one task, on an executor (``experiments.executors``).

The unit of work is one (init, seed) run of Algorithm 1 (``experiments.jobs``). This module starts
the run directory (:func:`start_run`: config.json, the demonstrations planned once), turns the
experiment into jobs (:func:`jobs_of`), executes them with a progress display and writes the
summary (``experiments.report.finish_run``). Its neighbours hold the rest:

``run_config``
    :class:`Experiment` and :func:`make_experiment` (what config.json records), and the default
    run directories' names (:func:`default_out`, :func:`overrides_suffix`).
``jobs``
    One (init, seed) run in whatever process (:func:`run_job`, :func:`run_one`).
``demo_prep``
    Where each arm's demonstrations live, each seed's planning seed, planning or reading them.
``progress``
    The one-line progress display and the stored rows it counts.
``report``
    summary.json, curves.png and the table ``planboot run`` prints.

The names callers imported from here before the split (``make_experiment``, ``run_one``,
``demo_dir`` ...: ``__all__``) are importable from this module still.
"""

from __future__ import annotations

from pathlib import Path

from planboot.errors import ConfigError, PlanningError
from planboot.experiments.demo_prep import (
    SEED_STRIDE,
    demo_dir,
    demo_lines,
    prepare_demos,
    prepare_expert_demos,
    prepare_recorded_demos,
    task_for_seed,
)
from planboot.experiments.executors import Failure, Job, error_text, execute
from planboot.experiments.jobs import run_job, run_one
from planboot.experiments.progress import Progress, count_rows, plural
from planboot.experiments.report import bootstrap_summary, finish_run, format_summary
from planboot.experiments.run_config import (
    Experiment,
    default_out,
    make_experiment,
    overrides_suffix,
    provenance,
    versions,
)
from planboot.experiments.store import CHECKPOINTS, RunStore
from planboot.experiments.tracking import check_trackers
from planboot.registry import DEMO_SOURCE, EVALUATION_ONLY, EXPERT, plugin_entries

__all__ = [
    "run_experiment",
    "start_run",
    "jobs_of",  # this module's own
    # its neighbours' that callers (tests, ablation, render, sweep) import from here, as before the split
    "Experiment",
    "make_experiment",
    "default_out",
    "overrides_suffix",
    "run_job",
    "run_one",
    "Progress",
    "count_rows",
    "finish_run",
    "format_summary",
    "bootstrap_summary",
    "SEED_STRIDE",
    "demo_dir",
    "demo_lines",
    "task_for_seed",
]


def run_experiment(
    exp: Experiment,
    out: Path | None = None,
    workers: int = 1,
    gui: bool = False,
    log=print,
    executor: str | None = None,
    address: str | None = None,
    checkpoints: str | None = None,
    trackers=None,
) -> dict:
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


def start_run(
    exp: Experiment, store: RunStore, log=print, checkpoints: str | None = None, trackers=None
) -> dict[str, Exception]:
    """Create or check the run directory and plan the demos once; ``checkpoints`` ("all", "last" or
    None: the directory's own choice, "all" for a new one) is what it keeps of each run's checkpoints.

    Returns the arms that cannot run, with why: the planner arm when Algorithm 2 failed (a
    :class:`PlanningError`: its stage and what went wrong, e.g. the planner's time limit). The
    other arms go on; :func:`jobs_of` turns the failed arm's seeds into reported failures.
    """
    if checkpoints is not None and checkpoints not in CHECKPOINTS:
        raise ConfigError("--checkpoints", checkpoints, f"one of {', '.join(CHECKPOINTS)}")
    if trackers is not None:
        trackers = list(check_trackers(trackers))
    config = {
        "experiment": exp.to_dict(),
        "versions": versions(),
        "provenance": provenance(),
        **({"checkpoints": checkpoints} if checkpoints is not None else {}),
        **({"trackers": trackers} if trackers is not None else {}),
    }
    if store.init(config):
        log(f"resuming {store.root}")
    unplanned = {}
    planned = [i for i in exp.inits if DEMO_SOURCE.get(i) == "planner"]
    if planned and not exp.task.demos.shared:
        log(
            f"{exp.task.name}: each seed plans its own {plural(exp.task.demos.n, 'demonstration')}"
            + (
                f" in each of {exp.task.demos.contexts} scenes"
                if exp.task.variation.varied and exp.task.demos.contexts
                else ""
            )
            + " (Algorithm 2) in its run"
        )
    elif planned:
        try:
            prepare_demos(exp, store.root, log)
        except PlanningError as e:
            unplanned.update({i: e for i in planned})
            log(f"{exp.task.name}: no planner demonstration, its {len(exp.seeds)} seed(s) fail: {e}")
    if "demo" in exp.inits:
        prepare_recorded_demos(exp, store.root, log)
    if EXPERT in exp.inits:
        prepare_expert_demos(exp, store.root, log)
    return unplanned


def jobs_of(
    exp: Experiment, out: Path, unplanned: dict[str, Exception] | None = None
) -> tuple[list[Job], list[Failure]]:
    """The experiment's (init, seed) runs, and the failures of the arms in ``unplanned`` (from
    :func:`start_run`), which do not run."""
    task = exp.resolved_task()
    unplanned = unplanned or {}
    plugins = tuple(plugin_entries(task.policy, task.search.algorithm).items())
    jobs = [
        Job(task, init, seed, 0 if init in EVALUATION_ONLY else exp.iterations, str(out), plugins, exp.robot)
        for init in exp.inits
        for seed in exp.seeds_of(init)
    ]
    return (
        [j for j in jobs if j.init not in unplanned],
        [
            Failure(j, error_text(unplanned[j.init]), 0, type(unplanned[j.init]).__name__)
            for j in jobs
            if j.init in unplanned
        ],
    )

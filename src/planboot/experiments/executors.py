"""Where the runs of an experiment execute: in this process, on a local process pool, or on Ray.

The unit of work is a :class:`Job`, one (task, init, seed) run of Algorithm 1, and ``execute`` is
told what runs it (``run``: ``runner.run_job``; this module imports nothing of the runner). A job derives all its randomness from its own seed, writes its own rows and checkpoints into its run
directory and resumes after its last stored iteration, so

* the results are the same number for number whichever executor runs it, on however many workers;
* a job whose worker died is simply run again (``retries``): it continues where the dead one stopped.

A job that *raises* (a bug, a missing checkpoint, a planning failure) is not retried -- it would fail
the same way -- but reported as a :class:`Failure` with its (task, init, seed) while the other jobs go
on.

``serial`` runs the jobs one after the other in this process. ``process`` (the default) runs them on
a pool of ``workers`` local processes (spawned, so each has a fresh PyBullet and torch). ``ray`` submits
them to a Ray cluster: ``address=None`` starts a local Ray instance for the duration of the call,
``address="ray://host:10001"`` (or ``"auto"``) connects to a running cluster; every node must see the
run directory at the same path (a shared filesystem).

Rollouts inside an update are not spread over workers. Measured on the 2-core development machine,
one drawer update's 10 rollouts take 0.83 s in one process and 0.63 s split over two persistent
worker processes (1.3×: the simulation of a rollout is short next to the messaging and the
straggler), while a reproduction's 18 runs on 2 process workers keep both cores busy (1.9× CPU time
over wall time in ``planboot reproduce --quick``). Rollout-level workers would only help when there
are fewer runs than cores.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from planboot.errors import ConfigError
from planboot.tasks.spec import TaskSpec

EXECUTORS = ("serial", "process", "ray")


@dataclass(frozen=True)
class Job:
    """One (task, init, seed) run of ``iterations`` updates into run directory ``out``."""

    task: TaskSpec
    init: str
    seed: int
    iterations: int
    out: str
    # the learners and searches registered in the submitting process that the task uses
    # (registry.plugin_entries), registered again in the worker before it runs
    plugins: tuple = ()

    @property
    def name(self) -> str:
        return f"{self.task.name}/{self.init}/seed {self.seed}"


@dataclass(frozen=True)
class Failure:
    job: Job
    error: str
    attempts: int
    kind: str = ""  # the class name of what the run raised ("PlanningError", ...); "" if its worker died

    def to_dict(self) -> dict:
        return {"task": self.job.task.name, "init": self.job.init, "seed": self.job.seed,
                "error": self.error, "kind": self.kind, "attempts": self.attempts}


# What runs a job, in whatever process: ``run(job, on_row=None)`` runs or resumes it and returns the
# iterations it evaluated, calling ``on_row()`` after each stored one. A module-level function, so
# that a process pool and Ray can send it to their workers (by reference).
RunJob = Callable[..., int]


def execute(jobs: Sequence[Job], executor: str = "process", *, run: RunJob, workers: int = 1,
            address: str | None = None, poll: Callable[[], None] = lambda: None, retries: int = 1,
            log=print) -> list[Failure]:
    """Run every job with ``run`` (see :data:`RunJob`); returns the jobs that failed (empty when
    all completed).

    ``poll()`` is called about once a second while jobs run (and after each stored iteration in the
    serial executor), for a progress display. ``retries`` is how often a job whose worker died is
    started again. Ctrl-C (KeyboardInterrupt) stops every worker at once and propagates.
    """
    if executor not in EXECUTORS:
        raise ConfigError("--executor", executor, f"one of {', '.join(EXECUTORS)}")
    if workers < 1:
        raise ConfigError("--workers", workers, "an integer >= 1")
    if address is not None and executor != "ray":
        raise ConfigError("--address", address, "no address unless --executor ray")
    if not jobs:
        return []
    if executor == "serial":
        return _serial(run, jobs, poll, log)
    if executor == "process":
        return _process(run, jobs, workers, poll, retries, log)
    return _ray(run, jobs, workers, address, poll, retries, log)


def error_text(e: BaseException) -> str:
    """How a failed run's error is reported (summary.json, the printed table)."""
    return f"{type(e).__name__}: {e}"


def _serial(run, jobs, poll, log) -> list[Failure]:
    failures = []
    for job in jobs:
        try:
            run(job, on_row=poll)
        except Exception as e:  # isolate the run: report it and go on with the others
            failures.append(Failure(job, error_text(e), 1, type(e).__name__))
            log(f"run {job.name} failed: {error_text(e)}")
        poll()
    return failures


def _die_with_parent() -> None:
    """Worker initialiser: on Linux, the kernel kills the worker when the process that started it
    dies (even by SIGKILL), so no orphan keeps computing a run that a rerun also computes."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            PR_SET_PDEATHSIG = 1
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        except OSError:  # pragma: no cover - no libc: the per-run lock still prevents double writes
            pass
    # Ctrl-C goes to the whole process group; the parent decides what happens to the workers
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _process(run, jobs, workers, poll, retries, log) -> list[Failure]:
    ctx = mp.get_context("spawn")
    attempts = {job: 0 for job in jobs}
    todo = list(jobs)
    failures = []
    while todo:
        pool = ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx, initializer=_die_with_parent)
        broken = []
        try:
            futures = {}
            for job in todo:
                attempts[job] += 1
                futures[pool.submit(run, job)] = job
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for f in finished:
                    e = f.exception()
                    if e is None:
                        continue
                    job = futures[f]
                    if isinstance(e, BrokenProcessPool):
                        broken.append(job)
                    else:
                        failures.append(Failure(job, error_text(e), attempts[job], type(e).__name__))
                        log(f"run {job.name} failed: {error_text(e)}")
                poll()
        except BaseException:
            # Interrupted (Ctrl-C, SIGTERM): stop the workers now rather than waiting for their runs
            # to finish. What they wrote is safe: rows are appended whole and checkpoints renamed
            # into place, and a torn last row is cut off before the next append or on resume.
            _stop_workers(pool)
            raise
        pool.shutdown(wait=True)
        todo = []
        for job in broken:  # a worker died (killed, out of memory): every run it took down restarts
            if attempts[job] <= retries:
                log(f"run {job.name}: its worker process died; restarting it from its last stored "
                    f"iteration (attempt {attempts[job] + 1} of {retries + 1})")
                todo.append(job)
            else:
                failures.append(Failure(job, "its worker process died", attempts[job]))
                log(f"run {job.name} failed: its worker process died {attempts[job]} times")
    return failures


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    # the executor forgets its processes on shutdown: take them first (no public API lists them)
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.join(timeout=10)


def _ray(run, jobs, workers, address, poll, retries, log) -> list[Failure]:
    try:
        import ray
    except ImportError:
        raise ConfigError("--executor", "ray", "an installed Ray (pip install 'planboot[ray]')") from None
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    started = False
    if not ray.is_initialized():
        if address is None:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     configure_logging=False, runtime_env={"env_vars": {"RAY_USAGE_STATS_ENABLED": "0"}})
        else:
            ray.init(address=address, log_to_driver=False, configure_logging=False)
        started = True
    # max_retries restarts a job whose worker process died; an exception the job raises is final
    remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(run)
    refs = {remote.remote(job): job for job in jobs}
    failures = []
    try:
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            for ref in done:
                try:
                    ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    job = refs[ref]
                    cause = e.cause if getattr(e, "cause", None) is not None else e
                    failures.append(Failure(job, error_text(cause), 1, type(cause).__name__))
                    log(f"run {job.name} failed: {error_text(cause)}")
                except ray.exceptions.RayError as e:  # worker or node died, retries exhausted
                    job = refs[ref]
                    failures.append(Failure(job, error_text(e).splitlines()[0], retries + 1))
                    log(f"run {job.name} failed: {error_text(e).splitlines()[0]}")
            poll()
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
    return failures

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
them to a Ray cluster: ``address=None`` starts a local Ray instance of this process's own for the
duration of the call (whatever else runs on the machine: not the cluster ``ray start`` started
last, nor ``RAY_ADDRESS``'s), with what Ray reads set in ``os.environ`` only meanwhile
(:func:`ray_environment`),
``address="ray://host:10001"`` (a Ray Client server: the ``ray[client]`` extra, as in ``planboot[ray]``),
``"host:6379"`` (a head's GCS, from a node of the cluster) or ``"auto"`` (the cluster of ``RAY_ADDRESS``,
else the one ``ray start`` left on this machine) connects to a running cluster. The jobs get the run
directory as an absolute path: every node must see it at that path (a shared filesystem), and import
the same planboot (the workers take the environment of ``ray start``, e.g. its ``PYTHONPATH``). An
address that cannot be reached is a one-line :class:`~planboot.errors.ConfigError` within
:data:`CONNECT_TIMEOUT` seconds: its host and port are tried with a plain TCP connection before Ray,
whose client would retry for half a minute and whose core logs each attempt to stderr (kept off the
terminal while Ray connects). A cluster of ``ray start`` (Ray >= 2.59) requires token authentication:
this process needs ``RAY_AUTH_MODE=token`` and the cluster's token, and the line says so.

Rollouts inside an update are not spread over workers. Measured on the 2-core development machine,
one drawer update's 10 rollouts take 0.83 s in one process and 0.63 s split over two persistent
worker processes (1.3×: the simulation of a rollout is short next to the messaging and the
straggler), while a reproduction's 18 runs on 2 process workers keep both cores busy (1.9× CPU time
over wall time in ``planboot reproduce --quick``). Rollout-level workers would only help when there
are fewer runs than cores.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import importlib.util
import multiprocessing as mp
import os
import signal
import socket
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from urllib.parse import urlsplit

from planboot._environ import restored_environ
from planboot._threads import restored_threads
from planboot.errors import ConfigError
from planboot.tasks.spec import TaskSpec

EXECUTORS = ("serial", "process", "ray")

# seconds to wait for the TCP connection to a Ray cluster's address before calling it unreachable
CONNECT_TIMEOUT = 5.0
# a Ray Client connection the cluster's proxy accepted but whose server (one process per client,
# started by the head) did not start: tried this many times in all, a second more apart each time
CLIENT_START_ATTEMPTS = 3

RAY_ADDRESSES = "the address of a running Ray cluster: ray://HEAD:10001 (its Ray Client server) or auto"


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
    # the robot the rollouts run on (``planboot run --robot``: robot.network.connect); None: the simulator
    robot: str | None = None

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
        return {
            "task": self.job.task.name,
            "init": self.job.init,
            "seed": self.job.seed,
            "error": self.error,
            "kind": self.kind,
            "attempts": self.attempts,
        }


# What runs a job, in whatever process: ``run(job, on_row=None)`` runs or resumes it and returns the
# iterations it evaluated, calling ``on_row()`` after each stored one. A module-level function, so
# that a process pool and Ray can send it to their workers (by reference).
RunJob = Callable[..., int]


def execute(
    jobs: Sequence[Job],
    executor: str = "process",
    *,
    run: RunJob,
    workers: int = 1,
    address: str | None = None,
    poll: Callable[[], None] = lambda: None,
    retries: int = 1,
    log=print,
) -> list[Failure]:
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


@restored_threads()  # this process's: the learners' one torch and one BLAS thread are put back after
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
                log(
                    f"run {job.name}: its worker process died; restarting it from its last stored "
                    f"iteration (attempt {attempts[job] + 1} of {retries + 1})"
                )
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


# what planboot sets in os.environ while Ray works for it (each only where the user set nothing):
# no usage statistics; and, for a local instance started by a process that has not imported Ray yet,
# token authentication said explicitly (see ray_environment)
RAY_ENV = {"RAY_USAGE_STATS_ENABLED": "0"}
RAY_LOCAL_ENV = {"RAY_AUTH_MODE": "token"}
# what Ray itself sets in this process's os.environ (Ray 2.60): ray.init, the debugger hook that
# breakpoint() calls; import ray, its client mode (read at import only; "0" is its default)
RAY_SETS = ("PYTHONBREAKPOINT", "RAY_CLIENT_MODE")


@contextlib.contextmanager
def ray_environment(address: str | None, extra: dict[str, str] | None = None):
    """For the duration, set what Ray reads (so enter before ``import ray``): :data:`RAY_ENV`, and,
    for a local instance (``address=None``), :data:`RAY_LOCAL_ENV`, then ``extra`` (a caller's: Tune's
    ``RAY_AIR_NEW_OUTPUT``), each only where the environment has no value. Afterwards each of these
    names, and each of :data:`RAY_SETS`, has its value from before again, also where Ray set it
    while it started (a local ``ray.init`` sets ``RAY_AUTH_MODE`` and ``RAY_USAGE_STATS_ENABLED``
    itself, and every ``ray.init`` the ``PYTHONBREAKPOINT`` of Ray's debugger): the process's
    environment is left as it was found.

    ``RAY_AUTH_MODE=token`` is ``ray.init``'s own default for a local instance since Ray 2.59; said,
    Ray does not print its line announcing it. It is set only before Ray is imported: an imported
    Ray has read its mode, and a local instance started with another would refuse this very process.
    Where Ray is imported already (the second local instance of a process, or a caller's ``import
    ray``), Ray sets the mode itself and prints that line (a warning on stderr)."""
    env = {**RAY_ENV, **(RAY_LOCAL_ENV if address is None else {}), **(extra or {})}
    with restored_environ((*env, *RAY_SETS)):
        for name, value in env.items():
            if not (name in RAY_LOCAL_ENV and "ray" in sys.modules):
                os.environ.setdefault(name, value)
        yield


@contextlib.contextmanager
def ray_session(workers: int, address: str | None, extra_env: dict[str, str] | None = None):
    """Ray for the duration, in :func:`ray_environment`: yields the ``ray`` module, started or connected
    by :func:`start_ray` (and shut down afterwards if this call started it), or raises a one-line
    :class:`ConfigError` when Ray is not installed."""
    with ray_environment(address, extra_env):
        try:
            import ray  # optional: the ray extra (planboot[ray]), imported after ray_environment set its variables
        except ImportError:
            raise ConfigError("--executor", "ray", "an installed Ray (pip install 'planboot[ray]')") from None
        started = start_ray(ray, workers, address)
        try:
            yield ray
        finally:
            if started:
                ray.shutdown()


def _ray(run, jobs, workers, address, poll, retries, log) -> list[Failure]:
    with ray_session(workers, address) as ray:
        # max_retries restarts a job whose worker process died; an exception the job raises is final
        remote = ray.remote(num_cpus=1, max_retries=retries, retry_exceptions=False)(run)
        # a worker's working directory is not this process's (a Ray Client's never is): absolute paths
        refs = {remote.remote(dataclasses.replace(job, out=os.path.abspath(job.out))): job for job in jobs}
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
    return failures


def start_ray(ray, workers: int, address: str | None) -> bool:
    """Connect to the cluster at ``address`` (:func:`connect_ray`), or, for ``address=None``, start a
    local Ray instance of ``workers`` CPUs for this process: its own (``address="local"``), never the
    cluster that ``RAY_ADDRESS`` or ``ray start``'s record in Ray's temporary directory
    (``ray_current_cluster``, left behind when that cluster stops) names, which ``ray.init()`` would
    join; quietly (no dashboard; see :func:`ray_environment`, which must be entered before Ray is
    imported). Returns whether this call started or connected it (then the caller shuts it down);
    False when Ray was already initialised in this process."""
    if ray.is_initialized():
        return False
    if address is None:
        ray.init(
            address="local",
            num_cpus=workers,
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
            runtime_env={"env_vars": dict(RAY_ENV)},
        )
    else:
        connect_ray(ray, address)
    return True


def connect_ray(ray, address: str) -> None:
    """``ray.init(address)``, or a one-line :class:`ConfigError` naming ``--address`` and why Ray is
    not there (see the module docstring): the address is checked first (:func:`check_address`).

    While Ray connects, file descriptor 2 goes to a temporary file: Ray's C++ core logs every retry
    there (``gcs_client.cc: Failed to get cluster ID ...``), which the one line replaces. A cluster
    that refuses this process's authentication (``ray start`` enables token authentication by
    default since Ray 2.59, a client only with ``RAY_AUTH_MODE=token``) is named as such."""
    check_address(address)
    for attempt in range(1, CLIENT_START_ATTEMPTS + 1):
        try:
            with _stderr_to_file() as log, warnings.catch_warnings():
                warnings.simplefilter("ignore")  # the client's "connection timed out" warning: said below, once
                ray.init(address=address, log_to_driver=False, configure_logging=False)
            return
        except (ConnectionError, TimeoutError, RuntimeError, ValueError) as e:
            ray.shutdown()
            if attempt < CLIENT_START_ATTEMPTS and _server_not_started(e):
                time.sleep(float(attempt))
                continue
            raise UnreachableAddress(address, _why_not_connected(address, e, "".join(log))) from None


def _server_not_started(e: Exception) -> bool:
    """Whether a Ray Client connection failed on the cluster's side after it was accepted: the head's
    proxy starts a server process per client, and on a loaded head that start can fail once and
    succeed the next time (seen on a 2-core CI machine). Another connection is worth trying."""
    return isinstance(e, ConnectionAbortedError) and "Initialization failure from server" in str(e)


def _why_not_connected(address: str, e: Exception, log: str) -> str:
    mode = os.environ.get("RAY_AUTH_MODE", "").lower()
    token = (
        "set RAY_AUTH_MODE=token in this environment, with the cluster's token in RAY_AUTH_TOKEN or "
        "~/.ray/auth_token (ray get-auth-token prints it)"
    )
    if "Unauthenticated" in log or "InvalidAuthToken" in log:
        if mode == "token":
            return "the cluster refused this process's authentication token: give it the cluster's (RAY_AUTH_TOKEN)"
        return f"the cluster requires token authentication: {token}"
    if address == "auto" and not os.environ.get("RAY_ADDRESS"):
        return "no running Ray cluster found: RAY_ADDRESS is not set and ray start left none on this machine"
    if _server_not_started(e):  # the server's traceback: its last line says what failed
        lines = [line.strip() for line in str(e).splitlines() if line.strip()]
        return (
            f"the cluster accepted the connection but could not start its Ray Client server for it, "
            f"{CLIENT_START_ATTEMPTS} times ({lines[-1][:200]}); see ray_client_server_*.err in the head's Ray logs"
        )
    reason = " ".join(str(e).split())[:200] or type(e).__name__
    if mode != "token":  # the Ray Client's timeout says nothing of why: the likeliest cause since Ray 2.59
        reason += f"; if the cluster uses token authentication (ray start's default), {token}"
    return reason


@contextlib.contextmanager
def _stderr_to_file():
    """Send file descriptor 2 (C++ libraries write there directly) to a temporary file for the
    duration; yields a list that receives the file's text afterwards."""
    sys.stderr.flush()
    saved = os.dup(2)
    text: list[str] = []
    with tempfile.TemporaryFile() as f:
        os.dup2(f.fileno(), 2)
        try:
            yield text
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            f.seek(0)
            text.append(f.read(1 << 20).decode(errors="replace"))


def check_address(address: str) -> None:
    """Fail fast, before anything is planned or written: a one-line :class:`ConfigError` if
    ``address`` (or, for ``"auto"``, ``RAY_ADDRESS``) is not a Ray address, needs the Ray Client
    that is not installed, or names a host and port that take no TCP connection
    (:func:`check_reachable`). ``"auto"`` without ``RAY_ADDRESS`` is left to ``ray.init``."""
    target = (os.environ.get("RAY_ADDRESS") or None) if address == "auto" else address  # what Ray connects to
    if target is None or target == "auto":
        return
    if target.startswith("ray://") and importlib.util.find_spec("grpc") is None:
        raise ConfigError(
            "--address",
            address,
            "Ray Client installed for a ray:// address: pip install 'planboot[ray]' (it installs ray[client])",
        )
    check_reachable(address, target)


def check_reachable(address: str, target: str, timeout: float = CONNECT_TIMEOUT) -> None:
    """Raise a one-line :class:`ConfigError` unless a TCP connection to ``target``'s host and port
    (``ray://HOST[:PORT]``, port 10001 by default, or ``HOST:PORT``) opens within ``timeout`` seconds."""
    client = target.startswith("ray://")
    try:
        parts = urlsplit(target if client else f"//{target}")
        host, port = parts.hostname, parts.port or (10001 if client else None)
    except ValueError:  # a port that is not a number in 0..65535
        host = port = None
    if not host or port is None:
        raise ConfigError("--address", address, RAY_ADDRESSES) from None
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError) as e:
        raise UnreachableAddress(address, f"unknown host {host!r}: {getattr(e, 'strerror', None) or e}") from None
    try:
        family, kind, proto, _, sockaddr = infos[0]
        with socket.socket(family, kind, proto) as sock:
            sock.settimeout(timeout)
            sock.connect(sockaddr)
    except ConnectionRefusedError:
        raise UnreachableAddress(address, f"{host}:{port} refused the connection") from None
    except TimeoutError:
        raise UnreachableAddress(address, f"no answer from {host}:{port} within {timeout:g} s") from None
    except OSError as e:
        raise UnreachableAddress(address, f"{host}:{port}: {e.strerror or e}") from None


class UnreachableAddress(ConfigError):
    """``--address`` names no Ray cluster that answers: the address, why, and what is accepted."""

    def __init__(self, address: str, reason: str):
        super().__init__("--address", address, RAY_ADDRESSES)
        self.reason = reason
        self.args = (
            f"--address: got {address!r}; cannot connect to a Ray cluster there ({reason}); expected {RAY_ADDRESSES}",
        )

    def __str__(self) -> str:
        return self.args[0]

    def __reduce__(self):
        return type(self), (self.value, self.reason)

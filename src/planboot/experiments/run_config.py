"""An experiment's configuration and the name of its run directory.

An :class:`Experiment` is what ``planboot run`` was asked for: a task, its arms (inits) and seeds,
the budgets E and K, recorded demonstrations, ``--set`` overrides and a robot. Its ``to_dict()`` is
what config.json records, so a resume (or another configuration) is recognised. :func:`default_out`
and the ``*_suffix`` functions name the default run directories of every command.
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import json
import platform
import subprocess
import sys
from dataclasses import dataclass
from importlib.metadata import PackageNotFoundError, version
from importlib.util import find_spec
from pathlib import Path

import gymnasium
import numpy as np

from planboot import suites
from planboot.cpu_kind import cpu_kind
from planboot.errors import ConfigError
from planboot.experiments.sb3 import hyperparameters, require_sb3
from planboot.registry import DEFAULT_ENGINE, EXPERT, INITS, RECORDED, SB3_INITS
from planboot.robot.bags import read_demos
from planboot.robot.network import endpoint_of, parse_address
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
            **(
                {"sb3": sb3_settings(self.resolved_task(), sb3)}
                if (sb3 := [i for i in self.inits if i in SB3_INITS])
                else {}
            ),
        }


def robot_endpoint(address: str) -> str:
    """What a run directory records of ``--robot``: ``sim``, or the robot's ``tcp://HOST:PORT``."""
    if address == "sim":
        return address
    return endpoint_of(address)


def sb3_settings(task: TaskSpec, inits) -> dict:
    """What each SB3 arm runs with (config.json): its hyperparameters and the library's version."""
    return {
        i: {"algorithm": SB3_INITS[i][0], "stable_baselines3": version("stable-baselines3"), **hyperparameters(task, i)}
        for i in inits
    }


def _sha256(path: str) -> str:
    """SHA-256 of a demo file; of a directory (a ROS 2 bag), of its files' relative paths and
    contents in path order, so a resume sees any change to any of them."""
    path = Path(path)
    if not path.is_dir():
        return hashlib.sha256(path.read_bytes()).hexdigest()
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file()):
        h.update(f.relative_to(path).as_posix().encode() + b"\0" + hashlib.sha256(f.read_bytes()).digest())
    return h.hexdigest()


def make_experiment(
    task: TaskSpec,
    inits: list[str] | None = None,
    seeds: int = 3,
    iterations: int | None = None,
    rollouts: int | None = None,
    arm_seeds: dict[str, int] | None = None,
    overrides=(),
    robot: str | None = None,
) -> Experiment:
    """``inits``: "planner", "random", "demo:FILE" (recorded demonstrations: a demo file, see
    ``planning.demo_file``, or a ROS bag, see ``robot.bags``) and the SB3 baselines "ppo", "sac", "bc-ppo" (``experiments.sb3``);
    default planner and random. ``arm_seeds``: init -> a number of seeds other than ``seeds``.
    ``overrides``: the ``--set`` texts ``task`` was loaded with (``load_task``), recorded in
    config.json and in the default run directory's name. ``robot``: run every rollout through a robot
    (``tcp://HOST:PORT`` of a ``planboot robot-server``, or ``sim`` for the simulator behind the same
    interface; ``planboot.robot``): a feedback policy runs there as its exported ONNX graph."""
    inits = ["planner", "random"] if inits is None else list(inits)
    demo_file = None
    for k, i in enumerate(inits):
        if i.startswith("demo:"):
            if demo_file is not None:
                raise ConfigError("--init", ",".join(inits), "at most one demo:FILE")
            demo_file = str(Path(i[5:]).resolve())
            if not Path(demo_file).exists():
                raise ConfigError(
                    "--init",
                    i,
                    "demo:FILE with an existing .csv or .npz demo file or ROS bag (.bag, .mcap, a ROS 2 bag directory)",
                )
            inits[k] = "demo"
            read_demos(demo_file, task)  # validated now, before anything is written
        elif i not in INITS or i == RECORDED:
            raise ConfigError(
                "--init", i, f"a comma-separated list of {', '.join(x for x in INITS if x != RECORDED)} and demo:FILE"
            )
        elif i in SB3_INITS:
            require_sb3(i)
        elif i == EXPERT and suites.of(task).expert_source(task) is None:
            raise ConfigError(
                "--init",
                i,
                f"an arm of a task whose suite has an expert of its own (Meta-World); {task.name!r} has none",
            )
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
    """``--robot`` runs a DMP's episodes as trajectories the robot tracks, and a feedback policy's
    (an MLP, an SB3 arm's actor) as the exported policy the robot runs in its own control loop
    (``robot.feedback``), which needs the robot extra's ONNX packages. The address is checked too
    (``robot.network.parse_address``)."""
    if robot != "sim":
        parse_address(robot)
    feedback = [i for i in inits if i in SB3_INITS] + ([] if task.policy == "dmp" else [f"policy {task.policy}"])
    if feedback:
        for module in ("onnx", "onnxscript", "onnxruntime"):
            if find_spec(module) is None:
                raise ConfigError(
                    "--robot",
                    robot,
                    f"{module} installed for {feedback[0]} (a feedback policy runs on the robot as an ONNX "
                    "graph: pip install 'planboot[robot]'), or DMP arms only",
                )


def versions() -> dict:
    """The versions an experiment ran with (config.json's ``versions``): those of the optional
    packages (the MuJoCo engine, torch, Stable-Baselines3, Gymnasium-Robotics) None where not
    installed, read from the installed distributions without importing them."""
    return {
        "planboot": version("planboot"),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "numpy": np.__version__,
        "scipy": version("scipy"),  # (the installed distribution's: importing scipy here would cost ~0.5 s)
        "gymnasium": gymnasium.__version__,
        "pybullet": version("pybullet"),
        "ompl": version("ompl"),
        **{key: _installed(dist) for key, dist in OPTIONAL_DISTRIBUTIONS.items()},
    }


# config.json's ``versions`` key -> the distribution whose version it records, None where not installed
OPTIONAL_DISTRIBUTIONS = {
    "mujoco": "mujoco",
    "torch": "torch",
    "stable_baselines3": "stable-baselines3",
    "gymnasium_robotics": "gymnasium-robotics",
    "onnxruntime": "onnxruntime",  # what runs a feedback policy on a robot (--robot: robot.feedback)
}


def _installed(dist: str) -> str | None:
    try:
        return version(dist)
    except PackageNotFoundError:
        return None


def provenance() -> dict:
    """What computes this session's rows beyond the versions (config.json's ``provenance``, and each
    entry of ``resumed``): the UTC time it started, the git checkout planboot runs from
    (:func:`git_state`) and the CPU kind (``planboot.cpu_kind``: same seed, same numbers holds on one
    kind)."""
    return {
        "started": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "git": git_state(),
        "cpu": cpu_kind(),
    }


def git_state(package_dir: Path | None = None, timeout: float = 5.0) -> dict | None:
    """``{"commit": SHA, "dirty": bool}`` of the git checkout planboot is imported from, ``dirty``
    when ``git status --porcelain`` lists any change or untracked file (not ignored ones); None when
    planboot does not run from a checkout (an installed wheel, no git, git too slow). Never raises:
    a run does not fail over its record. The checkout is the one whose ``src/planboot`` is
    ``package_dir`` (default: this package's), so a wheel installed inside another project's checkout
    records None, not that project's commit."""
    pkg = (package_dir or Path(__file__).resolve().parents[1]).resolve()

    def git(*args) -> str:
        done = subprocess.run(
            ["git", "-C", str(pkg), *args], capture_output=True, text=True, timeout=timeout, check=True
        )
        return done.stdout

    try:
        top = Path(git("rev-parse", "--show-toplevel").strip()).resolve()
        if (top / "src" / pkg.name).resolve() != pkg:
            return None
        commit = git("rev-parse", "HEAD").strip()
        dirty = bool(git("status", "--porcelain").strip())
    except (OSError, subprocess.SubprocessError, ValueError):
        return None
    return {"commit": commit, "dirty": dirty}


def overrides_suffix(overrides) -> str:
    """What a default output directory adds for ``--set`` overrides: ``_set-`` and 8 hex digits of
    their SHA-256 (in order, as given; ``""`` for none), so other overrides are another directory."""
    texts = override_texts(overrides)
    return f"_set-{hashlib.sha256(chr(10).join(texts).encode()).hexdigest()[:8]}" if texts else ""


def engine_suffix(engine: str | None) -> str:
    """What a default output directory adds for an engine other than the default one: ``_mujoco``
    (``""`` for the default engine or None)."""
    return f"_{engine}" if engine not in (None, DEFAULT_ENGINE) else ""


def default_out(exp: Experiment) -> Path:
    """``runs/TASK_INITS_sN_iE_kK``, with ``_ENGINE`` after it for an engine other than the default,
    ``_set-HASH`` for ``--set`` overrides (``overrides_suffix``) and ``_robot`` with ``--robot``."""
    suffix = engine_suffix(exp.task.sim.engine) + overrides_suffix(exp.overrides) + ("_robot" if exp.robot else "")
    return (
        Path("runs")
        / f"{exp.task.name}_{'-'.join(exp.inits)}_s{len(exp.seeds)}_i{exp.iterations}_k{exp.rollouts}{suffix}"
    )


def plan_out(task: TaskSpec, overrides=()) -> Path:
    """``planboot plan``'s default directory: ``runs/plan_TASK``, with ``_set-HASH`` for overrides."""
    return Path("runs") / f"plan_{task.name}{overrides_suffix(overrides)}"


def reproduction_out(suite: str | None = None, engine: str | None = None, overrides=()) -> Path:
    """``planboot reproduce``'s default directory: ``runs/reproduce``, with ``_SUITE`` for a suite's
    tasks, ``_ENGINE`` for an engine other than the default and ``_set-HASH`` for overrides."""
    return Path("runs") / (
        "reproduce" + (f"_{suite}" if suite else "") + engine_suffix(engine) + overrides_suffix(overrides)
    )


def ablation_out(task: TaskSpec, overrides=()) -> Path:
    """``planboot ablate noise``'s default directory: ``runs/ablate_noise_TASK``, with ``_ENGINE``
    and ``_set-HASH`` as :func:`default_out` adds them."""
    return Path("runs") / f"ablate_noise_{task.name}{engine_suffix(task.sim.engine)}{overrides_suffix(overrides)}"


def sweep_out(task: TaskSpec, grid, inits, seeds: int, iterations: int | None, rollouts: int | None) -> Path:
    """``planboot sweep``'s default directory: ``runs/sweep_TASK_HASH``, HASH the first 8 hex digits
    of the SHA-256 of the grid, the arms, the budgets and the resolved task."""
    key = json.dumps([list(grid), inits, seeds, iterations, rollouts, task.to_dict()], sort_keys=True)
    return Path("runs") / f"sweep_{task.name}_{hashlib.sha256(key.encode()).hexdigest()[:8]}"

"""The ``planboot`` command.

    planboot tasks                       list the tasks
    planboot plan TASK [--out DIR]       Algorithm 2 only: plan, save and replay the demonstration
    planboot run TASK [...]              Algorithm 1: planner vs random init over seeds
    planboot reproduce [--quick] [...]   the paper's Figure 3: every task, both inits, many seeds
    planboot render DIR --seed S [...]   a video of a planner demo or a learned policy
    planboot export DIR --format F --out OUT   a planner demo or a learned policy as a joint
                                         trajectory for a robot (ROS 1 bag, ROS 2 MCAP bag, CSV, JSON)

    planboot plot DIR                    redraw DIR/curves.png from DIR/results.csv
    planboot demo import BAG --out FILE  a ROS bag's joint states as a demo file (--init demo:FILE)
    planboot robot-server TASK [...]     a task's simulator served as a robot (for run --robot tcp://...)

``--engine bullet|mujoco`` (plan, run, reproduce, ablate, render, bench, robot-server) overrides the task file's
``[sim] engine``. ``--set SECTION.KEY=VALUE`` (plan, run, reproduce, ablate, render, robot-server,
demo import; repeatable)
sets any key of the task file, as if the file said so (``tasks.spec.apply_overrides``): reproduce
sets it in every task, render in the run's task; ``--engine`` goes after it.

Each command parses its arguments and prints; the work is ``planboot.api``'s (tasks, plan, run, plot,
demo import, robot-server) or, for reproduce, ablate, sweep, render, export and bench, their modules'
entry points.

A user error (bad argument, bad task file, a planning failure) prints one line and exits with
status 2; an interrupted run (Ctrl-C) exits with status 130 and keeps every completed iteration.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from importlib.util import find_spec
from pathlib import Path

from planboot import api, suites
from planboot.errors import ConfigError, PlanbootError, TaskError
from planboot.experiments.executors import EXECUTORS, check_address
from planboot.experiments.run_config import ablation_out, reproduction_out, sweep_out
from planboot.experiments.tracking import check_trackers
from planboot.registry import ENGINES, INITS, RECORDED, SB3_INITS
from planboot.robot.bags import import_line
from planboot.robot.interface import HardwareEffects
from planboot.robot.network import check_reachable, parse_address
from planboot.sim.engine import engine_class
from planboot.tasks.spec import AT_MOST, parse_override

# The planner's modules (and those that plan: the runner's report, reproduce, ablate, bench) load
# PyBullet and SciPy, about 1.5 s: the commands that need them import them ("# heavy: pybullet, scipy"),
# so that ``planboot --help`` and a bad argument answer at once (planboot.api keeps them lazy likewise).


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, status 2, no usage dump
        # argparse prefixes "argument --x: "; our type checks already name the field
        if message.startswith("argument ") and ": " in message:
            head, rest = message.split(": ", 1)
            if rest.startswith(head.split()[-1].split("/")[0]):
                message = rest
        sys.stderr.write(
            f"planboot: error: {message} (see planboot {' '.join(self.prog.split()[1:])} --help)\n"
            if " " in self.prog
            else f"planboot: error: {message} (see planboot --help)\n"
        )
        sys.exit(2)


# Upper bounds of the counts: far above any sensible experiment, low enough that a typo (an extra
# digit or three) is caught before anything is allocated or written.
def _max_count() -> dict[str, int]:
    # a task file's own bounds (AT_MOST), for the options that override it
    return {
        "--seeds": 10_000,
        "--baseline-seeds": 10_000,
        "--iterations": AT_MOST["search.iterations"],
        "--rollouts": AT_MOST["search.rollouts"],
        "--workers": 1024,
        "--fps": 240,
        "--seed": 2**31 - 1,
        "--iteration": AT_MOST["search.iterations"],
        "--contexts": AT_MOST["variation.final_contexts"],
    }


def _int_in(name: str, low: int):
    return _int_range(name, low, _max_count()[name])


def _int_range(name: str, low: int, high: int):
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name}: got {text!r}; expected a whole number in {low}..{high}"
            ) from None
        if not low <= v <= high:
            raise argparse.ArgumentTypeError(f"{name}: got {v}; expected a whole number in {low}..{high}")
        return v

    return parse


def _robot_address(text: str) -> str:
    """``--robot``: ``sim`` or a robot-server's
    ``tcp://HOST:PORT[?timeout=S&retries=N&handshake=S&handshake_retries=N]``."""
    if text == "sim":
        return text
    try:
        parse_address(text)
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def _positive_int(name: str):
    return _int_in(name, 1)


def _seed_int(name: str):
    return _int_in(name, 0)


def _path(name: str):
    def parse(text: str) -> Path:
        if not text.strip():
            raise argparse.ArgumentTypeError(f"{name}: got {text!r}; expected a path")
        return Path(text)

    return parse


def _number(name: str, low: float, high: float, low_open: bool = False, unit: str = ""):
    """A float in [low, high] (``low_open``: (low, high]), finite."""
    what = f"a number{' of ' + unit if unit else ''} {'>' if low_open else '>='} {low:g} and <= {high:g}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: got {text!r}; expected {what}") from None
        if not (math.isfinite(v) and (v > low if low_open else v >= low) and v <= high):
            raise argparse.ArgumentTypeError(f"{name}: got {text!r}; expected {what}")
        return v

    return parse


def _inits(text: str) -> list[str]:
    vals = [t.strip() for t in text.split(",") if t.strip()]
    bad = [v for v in vals if (v not in INITS or v == RECORDED) and not (v.startswith(f"{RECORDED}:") and len(v) > 5)]
    if bad or not vals:
        raise argparse.ArgumentTypeError(
            f"--init: got {text!r}; expected a comma-separated list of planner, random and demo:FILE"
        )
    if len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"--init: got {text!r}; expected each initialisation once")
    return vals


def _engine(text: str) -> str:
    if text not in ENGINES:
        raise argparse.ArgumentTypeError(f"--engine: got {text!r}; expected one of {', '.join(ENGINES)}")
    return text


def _engine_arg(p, what: str = "the task file's [sim] engine") -> None:
    p.add_argument("--engine", type=_engine, default=None, help=f"physics engine: bullet or mujoco (default: {what})")


def _override(text: str) -> str:
    """A ``--set`` value of the form SECTION.KEY=VALUE (its key and value are checked with the task)."""
    try:
        parse_override(text)
    except TaskError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def _set_arg(p, where: str = "the task file") -> None:
    p.add_argument(
        "--set",
        type=_override,
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help=f"set a key of {where} (repeatable; a TOML value, or a bare word: --set search.rollouts=3 "
        "--set sim.mujoco.collision=primitive --set mlp.hidden=[64,64])",
    )


def _task(args):
    """The task of ``args.task`` with ``args.set``'s overrides, on ``args.engine`` (if given), its
    engine checked to be installed."""
    task = api.load_task(args.task, overrides=getattr(args, "set", ()), engine=getattr(args, "engine", None))
    engine_class(task.sim.engine)  # one line now, not a failure in every worker
    return task


def _tasks(text: str) -> list[str]:
    vals = [t.strip() for t in text.split(",") if t.strip()]
    if not vals:
        raise argparse.ArgumentTypeError(f"--tasks: got {text!r}; expected a comma-separated list of task names")
    return vals


def _baselines(text: str) -> tuple[str, ...]:
    vals = [t.strip() for t in text.split(",") if t.strip()]
    bad = [v for v in vals if v not in SB3_INITS]
    if not vals or bad or len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(
            f"--baselines: got {text!r}; expected a comma-separated list of distinct {', '.join(SB3_INITS)}"
        )
    return tuple(vals)


def _levels(text: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--levels: got {text!r}; expected comma-separated numbers >= 0 (metres)"
        ) from None
    if not vals or any(not math.isfinite(v) or v < 0 for v in vals) or len(set(vals)) != len(vals):
        raise argparse.ArgumentTypeError(f"--levels: got {text!r}; expected distinct numbers >= 0 (metres)")
    return vals


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--size: got {text!r}; expected WIDTHxHEIGHT, e.g. 480x360") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise argparse.ArgumentTypeError(f"--size: got {text!r}; expected each side in 16..4096 pixels")
    return w, h


def _budget_args(p, scope: str = "") -> None:
    """--iterations, --rollouts and --workers, the same for every command that runs experiments."""
    p.add_argument(
        "--iterations",
        type=_positive_int("--iterations"),
        default=None,
        help=f"policy updates E per run (default: the task file's{scope})",
    )
    p.add_argument(
        "--rollouts",
        type=_positive_int("--rollouts"),
        default=None,
        help=f"exploration rollouts K per update (default: the task file's{scope})",
    )
    p.add_argument(
        "--workers",
        type=_positive_int("--workers"),
        default=None,
        help="worker processes, or Ray tasks at once (default: number of cores)",
    )


def _log_arg(p) -> None:
    p.add_argument(
        "--log",
        default=None,
        metavar="TRACKERS",
        help="also log every row and update to tensorboard and/or wandb (comma-separated; their extras; "
        "'none' stops; default: the run directory's own choice, none for a new one)",
    )


def _executor_args(p) -> None:
    p.add_argument(
        "--executor",
        choices=EXECUTORS,
        default=None,
        help="where runs execute: serial, process (local pool, the default) or ray",
    )
    p.add_argument(
        "--address", default=None, help="Ray cluster address (with --executor ray; default: start a local Ray instance)"
    )


def _stored_episode_args(p, verb: str) -> None:
    """Which stored episode of a run directory (render, export: ``experiments.render.stored_episode``)."""
    p.add_argument(
        "dir", type=_path("dir"), help="a run directory (planboot run, or a task's under planboot reproduce)"
    )
    p.add_argument("--seed", type=_seed_int("--seed"), default=0, help="the run's seed (default 0)")
    p.add_argument("--init", choices=INITS, default="planner", help="which arm (default planner)")
    p.add_argument(
        "--iteration",
        type=_seed_int("--iteration"),
        default=None,
        help="the policy after this iteration (default: the newest stored with a checkpoint)",
    )
    p.add_argument("--demo", action="store_true", help=f"{verb} the planner's demonstration instead of a policy")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="planboot", description="Bootstrapping motor skill learning with motion planning.")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    sub.add_parser("tasks", help="list the built-in tasks")

    pl = sub.add_parser("plan", help="run Algorithm 2, save the demo and replay it in the simulator")
    pl.add_argument("task", help="a built-in task name or a path to a task .toml file")
    pl.add_argument("--out", type=_path("--out"), default=None, help="directory for the demo (default runs/plan_TASK)")
    pl.add_argument("--seed", type=_seed_int("--seed"), default=None, help="planning seed (default: the task file's)")
    pl.add_argument("--gui", action="store_true", help="watch the replay in a PyBullet window")
    _engine_arg(pl)
    _set_arg(pl)
    pl.add_argument(
        "--export",
        type=_path("--export"),
        default=None,
        help="also write the task's planner demos as a demo file (.csv or .npz) for --init demo:FILE",
    )

    rn = sub.add_parser("run", help="plan, fit and improve policies; planner vs random init")
    rn.add_argument("task", help="a built-in task name or a path to a task .toml file")
    rn.add_argument(
        "--init",
        type=_inits,
        default=None,
        help="comma-separated: planner, random, demo:FILE (recorded demonstrations: a demo file or a "
        "ROS bag; default planner,random)",
    )
    rn.add_argument("--seeds", type=_positive_int("--seeds"), default=3, help="number of seeds, 0..N-1 (default 3)")
    _budget_args(rn)
    rn.add_argument("--out", type=_path("--out"), default=None, help="run directory (default under runs/)")
    _executor_args(rn)
    rn.add_argument("--gui", action="store_true", help="watch in a PyBullet window (runs serially)")
    rn.add_argument(
        "--robot",
        type=_robot_address,
        default=None,
        help="run every rollout on a robot: tcp://HOST:PORT of a planboot robot-server "
        "(?timeout=SECONDS&retries=N&handshake=SECONDS&handshake_retries=N: a reply's and the first "
        "connection's timeouts and retries), or sim (the simulator behind the same interface); "
        "an MLP or SB3 arm runs there as its exported ONNX policy; one worker unless --workers says otherwise",
    )
    rn.add_argument(
        "--checkpoints",
        choices=("all", "last"),
        default=None,
        help="keep every iteration's checkpoint (default for a new --out: any iteration's policy can be "
        "rendered) or only each run's newest (what resume needs)",
    )
    _log_arg(rn)
    _engine_arg(rn)
    _set_arg(rn)

    rs = sub.add_parser(
        "robot-server",
        help="serve a task's simulator as a robot over the network (a stand-in robot for planboot run --robot)",
    )
    rs.add_argument("task", help="a built-in task name or a path to a task .toml file")
    rs.add_argument("--host", default="127.0.0.1", help="the interface to listen on (default 127.0.0.1; * for all)")
    rs.add_argument(
        "--port",
        type=_int_range("--port", 0, 65535),
        default=5555,
        help="TCP port (default 5555; 0: any free port, printed)",
    )
    rs.add_argument(
        "--latency",
        type=_number("--latency", 0.0, 10.0, unit="seconds"),
        default=0.0,
        help="seconds before every reply: the network and the robot's driver (default 0)",
    )
    rs.add_argument(
        "--reset-time",
        type=_number("--reset-time", 0.0, 600.0, unit="seconds"),
        default=0.0,
        help="seconds an episode's reset takes (default 0)",
    )
    rs.add_argument(
        "--object-delay",
        type=_int_range("--object-delay", 0, 1000),
        default=0,
        help="control steps by which the tracked q_O lags (default 0)",
    )
    rs.add_argument(
        "--object-noise",
        type=_number("--object-noise", 0.0, 10.0, unit="the object joint's units"),
        default=0.0,
        help="standard deviation of Gaussian noise on each tracked q_O (the object joint's units; default 0)",
    )
    rs.add_argument(
        "--object-window",
        type=_int_range("--object-window", 1, 1000),
        default=1,
        help="the tracker's moving average over this many samples (default 1: none)",
    )
    rs.add_argument(
        "--drop",
        type=_number("--drop", 0.0, 0.9),
        default=0.0,
        help="probability that a reply is lost (a flaky link; the client retries; default 0)",
    )
    rs.add_argument(
        "--real-time",
        action="store_true",
        help="pace the control loop to the wall clock: every control step takes at least 1/control_hz, "
        "as on a robot (the numbers do not change)",
    )
    rs.add_argument(
        "--latency-steps",
        type=_int_range("--latency-steps", 0, 1000),
        default=0,
        help="actuation latency: a command reaches the motors this many control steps late (default 0; "
        "fewer than the task's steps per episode)",
    )
    rs.add_argument(
        "--seed",
        type=_seed_int("--seed"),
        default=0,
        help="seed of the noise and the drops (drawn per command: a retried episode measures the same)",
    )
    _engine_arg(rs)
    _set_arg(rs)

    rp = sub.add_parser("reproduce", help="the paper's Figure 3: every task, planner vs random, many seeds")
    rp.add_argument(
        "--quick",
        action="store_true",
        help="3 seeds and shorter searches instead of 20 seeds",
    )
    rp.add_argument(
        "--seeds",
        type=_positive_int("--seeds"),
        default=None,
        help="number of seeds, 0..N-1 (default 20; 3 with --quick)",
    )
    rp.add_argument(
        "--tasks",
        type=_tasks,
        default=None,
        help="comma-separated (default microwave,microwave-near,drawer,tball, or the --suite's)",
    )
    rp.add_argument(
        "--baselines",
        type=_baselines,
        default=(),
        help="SB3 arms to add beside planner and random: a comma-separated list of ppo, sac, bc-ppo (the sb3 extra)",
    )
    rp.add_argument(
        "--baseline-seeds",
        type=_positive_int("--baseline-seeds"),
        default=None,
        help="seeds of each --baselines arm (default 5, at most --seeds)",
    )
    rp.add_argument(
        "--contexts",
        type=_positive_int("--contexts"),
        default=None,
        help="held-out scenes a varied task's final policies are evaluated on, drawn with evaluation seed 0 "
        "(default each task's [variation] final_contexts)",
    )
    rp.add_argument(
        "--suite",
        choices=("kitchen", "metaworld"),
        default=None,
        help="a benchmark suite's tasks instead: kitchen (FrankaKitchen's microwave, slide cabinet, "
        "hinge cabinet, light switch) or metaworld (Meta-World v3's drawer-open, door-open, window-open, "
        "faucet-open, lever-pull, handle-pull, with the expert arm: its scripted policies)",
    )
    _budget_args(rp, " of every task; fewer with --quick")
    rp.add_argument(
        "--out",
        type=_path("--out"),
        default=None,
        help="output directory (default runs/reproduce, runs/reproduce_ENGINE with --engine)",
    )
    rp.add_argument(
        "--checkpoints",
        choices=("all", "last"),
        default="last",
        help="keep every iteration's checkpoint or only each run's newest (default last: what resume needs)",
    )
    rp.add_argument(
        "--report",
        action="store_true",
        help="run nothing: write summary.md/.json and figure3 from the rows --out already holds (arms "
        "with no rows listed as not run, unfinished runs listed)",
    )
    _log_arg(rp)
    _executor_args(rp)
    _engine_arg(rp, "each task file's [sim] engine")
    _set_arg(rp, "every task")

    ab = sub.add_parser("ablate", help="the planner init against the error of the kinematic estimate")
    ab.add_argument("what", choices=("noise",), help="what to ablate (noise: Gaussian errors of the object model)")
    ab.add_argument("task", help="a built-in task name or a path to a task .toml file")
    ab.add_argument(
        "--levels",
        type=_levels,
        default=[0.0, 0.01, 0.02, 0.05],
        help="comma-separated noise σ in metres (angles 2σ rad; default 0,0.01,0.02,0.05)",
    )
    ab.add_argument(
        "--seeds", type=_positive_int("--seeds"), default=3, help="seeds (model draws) per level (default 3)"
    )
    _budget_args(ab)
    ab.add_argument(
        "--out", type=_path("--out"), default=None, help="output directory (default runs/ablate_noise_TASK)"
    )
    _executor_args(ab)
    _engine_arg(ab)
    _set_arg(ab, "the task file (not noise.*: the ablation sets it)")

    sw = sub.add_parser("sweep", help="a parameter study on Ray Tune: a grid of task-file settings x seeds")
    sw.add_argument("task", help="a built-in task name or a path to a task .toml file")
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2,...",
        help="a swept key and its values (repeatable: the grid is their product), e.g. "
        "--grid npg.dapg_lambda0=0,0.01,0.1 --grid search.rollouts=10,20",
    )
    sw.add_argument(
        "--init",
        type=_inits,
        default=None,
        help="the arms of every point: comma-separated planner, random, ... (default planner)",
    )
    sw.add_argument("--seeds", type=_positive_int("--seeds"), default=3, help="seeds 0..N-1 of every point (default 3)")
    _budget_args(sw)
    sw.add_argument(
        "--out",
        type=_path("--out"),
        default=None,
        help="the sweep's directory (default runs/sweep_TASK_HASH, HASH of the grid and settings)",
    )
    sw.add_argument(
        "--address",
        default=None,
        help="a Ray cluster to run the trials on: ray://HEAD:10001 or auto (default: a local Ray instance)",
    )
    sw.add_argument(
        "--checkpoints",
        choices=("all", "last"),
        default="last",
        help="each trial keeps every iteration's checkpoint or only each run's newest (default last)",
    )
    _log_arg(sw)
    _engine_arg(sw)
    _set_arg(sw, "the task file (under every point)")

    bn = sub.add_parser("bench", help="measure where the time goes (ratios measured side by side)")
    bn.add_argument("--json", type=_path("--json"), default=None, help="also write the figures to this JSON file")
    bn.add_argument("--quick", action="store_true", help="fewer repeats and rollouts (about a minute)")
    _engine_arg(bn, "each task file's [sim] engine")

    rd = sub.add_parser("render", help="write a video of a planner demo or of a learned policy")
    _stored_episode_args(rd, "render")
    rd.add_argument(
        "--out", type=_path("--out"), default=None, help="video file, .mp4 or .gif (default in DIR/videos/)"
    )
    rd.add_argument("--fps", type=_positive_int("--fps"), default=30, help="frames per second (default 30)")
    rd.add_argument("--size", type=_size, default=(480, 360), help="WIDTHxHEIGHT (default 480x360)")
    _engine_arg(rd, "the run's; another evaluates the stored policy on that engine")
    _set_arg(
        rd,
        "the run's task, to evaluate the stored policy in another world (not policy, dmp, mlp, demos, "
        "planning, noise, name)",
    )

    ex = sub.add_parser(
        "export",
        help="write a planner demo or a learned policy as a joint trajectory for a robot "
        "(trajectory_msgs/JointTrajectory: ROS 1 bag, ROS 2 MCAP bag, CSV or JSON), or a feedback policy as ONNX",
    )
    _stored_episode_args(ex, "export")
    ex.add_argument(
        "--format",
        choices=("bag", "mcap", "csv", "json", "onnx"),
        required=True,
        help="bag: ROS 1 .bag; mcap: a ROS 2 bag (a directory) in MCAP storage; csv; json; onnx: an MLP or "
        "SB3 arm's policy itself (OUT.onnx, its document beside it as OUT.onnx.json; docs/robot.md)",
    )
    ex.add_argument(
        "--out",
        type=_path("--out"),
        required=True,
        help="the file (.bag, .csv, .json, .onnx), or for mcap the bag's directory (must not exist); a DMP "
        "policy's parameters go beside it as OUT.dmp.json",
    )
    ex.add_argument(
        "--time-scale",
        type=_number("--time-scale", 1.0, 100.0, unit="times slower than the simulated episode"),
        default=1.0,
        help="play the trajectory this many times slower than simulated (1..100, default 1): the same "
        "path within the velocity and acceleration limits",
    )

    dm = sub.add_parser("demo", help="recorded demonstrations: import a ROS bag as a demo file")
    dsub = dm.add_subparsers(
        dest="action", metavar="ACTION", parser_class=_Parser, help="import: a ROS bag's joint states as a demo file"
    )
    dsub.required = True
    im = dsub.add_parser(
        "import",
        help="a ROS bag's sensor_msgs/JointState messages as a demo file for --init demo:FILE (planboot.robot.bags)",
    )
    im.add_argument(
        "bag",
        type=_path("bag"),
        help="a ROS 1 .bag file, a ROS 2 bag directory (with metadata.yaml), an .mcap or a .db3 file",
    )
    im.add_argument(
        "--out", type=_path("--out"), required=True, metavar="FILE", help="the demo file to write: .csv or .npz"
    )
    im.add_argument(
        "--topic",
        default="/joint_states",
        metavar="TOPIC",
        help="the arm's sensor_msgs/JointState topic (default /joint_states)",
    )
    im.add_argument(
        "--task",
        default="drawer",
        metavar="TASK",
        help="the task whose arm the joints are mapped onto: a built-in task name or a path to a task "
        ".toml file (default drawer: the KUKA iiwa 7)",
    )
    im.add_argument(
        "--object-topic",
        default=None,
        metavar="TOPIC",
        help="the object's configuration q_O: a std_msgs/Float64 or sensor_msgs/JointState topic "
        "(default: none, q_O is the task's start)",
    )
    im.add_argument(
        "--object-joint",
        default=None,
        metavar="NAME",
        help="the object's joint in a JointState --object-topic (or in --topic without one)",
    )
    im.add_argument(
        "--rate",
        type=_number("--rate", 0, 10_000, True, "Hz"),
        default=None,
        metavar="HZ",
        help="Hz of the resampled demonstration (default: the task's sim.control_hz)",
    )
    im.add_argument(
        "--idle-threshold",
        type=_number("--idle-threshold", 0, 1.0, False, "rad"),
        default=1e-3,
        metavar="RAD",
        help="rad a joint must move for the arm to count as moving, for cutting idle time at the start "
        "and the end (default 0.001)",
    )
    im.add_argument("--keep-idle", action="store_true", help="keep the whole recording (no idle cut)")
    _set_arg(im)

    ev = sub.add_parser(
        "evaluate",
        help="a varied task's final policies on scenes they never trained on (writes DIR/evaluation.json)",
    )
    ev.add_argument("dir", type=_path("dir"), help="the run directory")
    ev.add_argument(
        "--contexts",
        type=_contexts,
        default=None,
        help="N scenes drawn from the task's ranges with --seed, or FILE.json: a list of contexts, each an "
        'object of [variation] keys, e.g. {"object_position": [0.1, -0.1, 0.0], "object_yaw": 0.3} '
        "(default: the task's variation.final_contexts, drawn)",
    )
    ev.add_argument(
        "--seed",
        type=_seed_int("--seed"),
        default=1,
        help="the evaluation seed of drawn contexts (default 1; the run's own final evaluation uses 0)",
    )
    _set_arg(ev, "the task's [variation] ranges (variation.KEY only): contexts outside them are flagged")

    pt = sub.add_parser("plot", help="redraw DIR/curves.png from DIR/results.csv")
    pt.add_argument("dir", type=_path("dir"))
    return ap


def cmd_tasks(args) -> int:
    tasks = {name: api.load_task(name) for name in api.task_names()}
    w = max(len(n) for n in tasks)
    for name, t in tasks.items():
        where = t.env_id or suites.of(t).source(t)
        print(f"{name:<{w}} {where:<33} {t.policy:<4} {t.description}")
    return 0


def cmd_plan(args) -> int:
    _check_gui(args)
    res = api.plan_demo(
        args.task,
        overrides=args.set,
        engine=args.engine,
        seed=args.seed,
        out=args.out,
        gui=args.gui,
        export=args.export,
        log=print,
    )
    demo, r = res.demo, res.demo.report
    for name, st in r["stages"].items():
        print(f"{name:<15} {st['seconds']:7.3f} s")
    print(
        f"robot path: reached {100 * r['reached_fraction']:.0f}% of the object path ({r['stop_reason']}); "
        f"demo {demo.duration:.2f} s, {len(demo.t)} samples"
    )
    grasp = r["stages"]["estimate_grasp"]
    if "candidates" in grasp:  # approach = "auto": what was tried, and why each lost
        print(
            f"approach (auto): {grasp['approach_label']} = {[round(v, 3) for v in grasp['approach']]} in the grasp "
            "link's frame; " + "; ".join(f"{c['approach']} {c['lost']}" for c in grasp["candidates"] if "lost" in c)
        )
    if r.get("diagnosis"):
        print(f"robot path: {r['diagnosis']}")
    if res.horizon_warning:
        print(res.horizon_warning)
    rep, o = res.replay, res.task.object
    print(
        f"replay: object moved {rep['object_final'] - o.start:+.3f} (goal {o.goal - o.start:+.3f}, "
        f"{100 * rep['fraction_of_goal']:.0f}% of the way; max {rep['object_max_fraction'] * 100:.0f}%), "
        f"normalised return {rep['normalized_return']:.3f}"
    )
    print(f"saved {res.path / 'demo_0.npz'} and {res.path / 'demo_0.json'}")
    if args.export is not None:
        n = len(res.exported)
        print(f"exported {n} demonstration{'s' if n > 1 else ''} to {args.export}")
    return 0


def _check_gui(args) -> None:
    """--gui opens a PyBullet window in this process: it needs a display and the serial executor."""
    if not args.gui:
        return
    if getattr(args, "executor", None) not in (None, "serial"):
        raise PlanbootError(
            f"--gui: got it with --executor {args.executor}; expected --gui alone (it runs "
            "serially in this process) or no --gui"
        )
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise PlanbootError(
            "--gui: no display (DISPLAY is not set); expected a desktop session, or no --gui "
            "(planboot render writes a video headless)"
        )


def cmd_run(args) -> int:
    from planboot.experiments.report import format_summary  # heavy: the planner (pybullet, scipy)

    _check_gui(args)
    _check_address(args)
    if args.robot is not None:  # the handshake, before anything is planned or written: a wrong address in seconds
        check_reachable(args.robot)
    # one robot runs one episode at a time: one worker unless asked (a robot-server serves several in turn)
    workers = args.workers if args.workers is not None else (1 if args.robot else (os.cpu_count() or 1))
    run = api.run_experiment(
        args.task,
        inits=args.init,
        seeds=args.seeds,
        iterations=args.iterations,
        rollouts=args.rollouts,
        out=args.out,
        workers=workers,
        executor=args.executor,
        address=args.address,
        checkpoints=args.checkpoints,
        trackers=_trackers(args),
        robot=args.robot,
        overrides=args.set,
        engine=args.engine,
        gui=args.gui,
    )
    print(format_summary(run.summary()))
    if not run.failures():  # a varied task: every arm's final policy on the held-out scenes
        from planboot.experiments.evaluate import final_evaluation, format_evaluation, run_dir_task
        from planboot.registry import method_labels

        ev = final_evaluation(run.path)
        if ev is not None:
            print(format_evaluation(ev, method_labels(run_dir_task(run.path))))
    print(f"run directory: {run.path} (results.csv, curves.png, summary.json, config.json, demos/, checkpoints/)")
    return 1 if run.failures() else 0


def cmd_robot_server(args) -> int:
    task = _task(args)
    effects = HardwareEffects(
        args.latency,
        args.reset_time,
        args.object_delay,
        args.object_noise,
        args.object_window,
        args.drop,
        args.seed,
        args.real_time,
        args.latency_steps,
    )
    if args.latency_steps >= task.n_steps:
        raise PlanbootError(
            f"--latency-steps: got {args.latency_steps}; expected fewer than the task's {task.n_steps} control "
            "steps per episode (else no command reaches the motors)"
        )
    t0 = time.monotonic()
    last = [t0]

    def on_episode(k, ep):
        now = time.monotonic()
        if now - last[0] >= 10.0 or k == 1:  # a line now and then, not one per episode
            last[0] = now
            print(f"robot-server: {k} episode{'s' if k > 1 else ''} served ({now - t0:.0f} s)", flush=True)

    with api.robot_server(task, host=args.host, port=args.port, effects=effects, on_episode=on_episode) as server:
        added = [
            text
            for on, text in (
                (args.latency, f"latency {args.latency:g} s"),
                (args.reset_time, f"reset time {args.reset_time:g} s"),
                (args.object_delay, f"q_O delay {args.object_delay} steps"),
                (args.object_noise, f"q_O noise {args.object_noise:g}"),
                (args.object_window > 1, f"q_O moving average of {args.object_window}"),
                (args.drop, f"drop {args.drop:g}"),
                (args.real_time, "real time (each control step at least 1/control_hz)"),
                (args.latency_steps, f"actuation latency {args.latency_steps} steps"),
            )
            if on
        ]
        try:  # (from here on, a Ctrl-C or SIGTERM is the way to stop)
            print(
                f"robot-server: serving {task.name} ({task.sim.engine}) on {server.endpoint}; "
                f"{', '.join(added) if added else 'no added latency or tracker effects'}; Ctrl-C stops",
                flush=True,
            )
            server.serve()
        except KeyboardInterrupt:
            n = server.episodes
            print(f"robot-server: stopped after {n} episode{'s' if n != 1 else ''}", flush=True)
    return 0


def _trackers(args):
    """--log as the runner takes it: None (the run directory's own choice) or the trackers, checked
    before anything runs."""
    if args.log is None:
        return None
    return list(check_trackers(args.log))


def _check_address(args) -> None:
    """--address only with --executor ray, and a cluster that answers there: checked before the run
    directory is written or anything planned (the executor connects later)."""
    if args.address is None:
        return
    if args.executor != "ray":
        raise PlanbootError(f"--address: got {args.address!r}; expected it only with --executor ray")
    check_address(args.address)


def cmd_reproduce(args) -> int:
    from planboot.experiments.reproduce import (  # heavy: the planner (pybullet, scipy)
        plan_reproduction,
        report,
        reproduce,
        summary_markdown,
    )

    _check_address(args)
    out = args.out if args.out is not None else reproduction_out(args.suite, args.engine, args.set)
    plan = plan_reproduction(
        args.tasks or None,
        args.seeds,
        args.quick,
        args.iterations,
        args.rollouts,
        out,
        engine=args.engine,
        suite=args.suite,
        baselines=args.baselines,
        baseline_seeds=args.baseline_seeds,
        overrides=args.set,
        contexts=args.contexts,
    )
    for name in sorted({e.task.sim.engine for e in plan.experiments}):
        engine_class(name)
    if args.report:
        summary = report(plan)
        print(summary_markdown(summary), end="")
        print(f"wrote {plan.out}/figure3.png (.pdf), summary.md and summary.json from the rows it holds (nothing run)")
        return 0
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    summary = reproduce(
        plan,
        executor=args.executor or "process",
        workers=workers,
        address=args.address,
        checkpoints=args.checkpoints,
        trackers=_trackers(args),
    )
    print(summary_markdown(summary), end="")
    print(f"wrote {plan.out}/figure3.png (.pdf), summary.md, summary.json and a run directory per task")
    return 1 if summary["failed"] else 0


def cmd_sweep(args) -> int:
    from planboot.experiments.sweep import (  # heavy: the planner (pybullet, scipy)
        parse_grid,
        plan_sweep,
        run_sweep,
        sweep_markdown,
    )

    if find_spec("ray") is None or find_spec("pyarrow") is None:  # (not imported here: see ray_environment)
        raise PlanbootError("sweep: Ray Tune is not installed; expected pip install -c constraints.txt -e '.[ray]'")
    if args.address is not None:
        check_address(args.address)
    task = _task(args)
    parse_grid(args.grid)  # (its one-line error before anything else)
    out = (
        args.out
        if args.out is not None
        else sweep_out(task, args.grid, args.init, args.seeds, args.iterations, args.rollouts)
    )
    sweep = plan_sweep(
        task,
        args.grid,
        args.init,
        args.seeds,
        args.iterations,
        args.rollouts,
        out,
        checkpoints=args.checkpoints,
        trackers=_trackers(args),
    )
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    rows = run_sweep(sweep, workers=workers, address=args.address)
    print(sweep_markdown(sweep, rows), end="")
    print(
        f"wrote {sweep.out}/sweep.png, sweep.md, sweep.csv, sweep.json and a run directory per point under "
        f"{sweep.out}/trials/"
    )
    return 1 if any(r["failed"] or r["final_mean"] is None for r in rows) else 0


def cmd_ablate(args) -> int:
    from planboot.experiments.ablation import ablate_noise  # heavy: the planner (pybullet, scipy)

    _check_address(args)
    task = _task(args)
    out = args.out if args.out is not None else ablation_out(task, args.set)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    summary = ablate_noise(
        task,
        args.levels,
        args.seeds,
        args.iterations,
        args.rollouts,
        out,
        executor=args.executor or "process",
        workers=workers,
        address=args.address,
        overrides=args.set,
    )
    print(f"{'noise σ (m)':>11} {'planned':>8} {'iteration 0':>17} {'final':>17}   (normalised return, mean ± s.e.)")
    for e in summary["levels"]:
        f = lambda m, se: "nan" if m is None else f"{m:8.3f} ± {se:<6.3f}"  # noqa: E731
        print(
            f"{e['level']:>11g} {e['planned']:>4}/{e['seeds']:<3} {f(e['iteration0_mean'], e['iteration0_se']):>17} "
            f"{f(e['final_mean'], e['final_se']):>17}"
        )
    print(f"wrote {out}/ablation.png, ablation.csv, summary.json and a run directory per level and seed")
    return 1 if summary["failed_runs"] else 0


def cmd_bench(args) -> int:
    from planboot import benchmarks  # heavy: the planner (pybullet, scipy)

    if args.json is not None and args.json.suffix != ".json":
        raise PlanbootError(f"--json: got {str(args.json)!r}; expected a file name ending in .json")
    if args.engine is not None:
        engine_class(args.engine)
    r = benchmarks.run(quick=args.quick, log=lambda m: print(m, file=sys.stderr), engine=args.engine)
    print(benchmarks.format_table(r))
    if args.json is not None:
        benchmarks.write_json(r, args.json)
        print(f"wrote {args.json}")
    return 0


def cmd_render(args) -> int:
    from planboot.experiments.render import render_run  # heavy: the planner (pybullet, scipy)

    path, info = render_run(
        args.dir,
        seed=args.seed,
        init=args.init,
        iteration=args.iteration,
        demo=args.demo,
        out=args.out,
        fps=args.fps,
        size=args.size,
        engine=args.engine,
        overrides=args.set,
    )
    print(f"wrote {path} ({info})")
    return 0


def cmd_export(args) -> int:
    from planboot.experiments.export import export_run  # heavy: the planner (pybullet, scipy)

    paths, info = export_run(
        args.dir,
        fmt=args.format,
        out=args.out,
        seed=args.seed,
        init=args.init,
        iteration=args.iteration,
        demo=args.demo,
        time_scale=args.time_scale,
    )
    print(f"wrote {', '.join(str(p) for p in paths)} ({info})")
    return 0


def _contexts(text: str):
    """``--contexts``: a whole number > 0 (contexts drawn), or a path to a JSON file."""
    if text.strip().isdigit():
        n = int(text)
        if n < 1:
            raise argparse.ArgumentTypeError(f"--contexts: got {text!r}; expected a number of scenes >= 1 or FILE.json")
        return n
    if not text.strip():
        raise argparse.ArgumentTypeError(f"--contexts: got {text!r}; expected a number of scenes or FILE.json")
    return Path(text)


def cmd_evaluate(args) -> int:
    from planboot.experiments.evaluate import evaluate_run, format_evaluation, read_contexts, run_dir_task  # heavy
    from planboot.registry import method_labels
    from planboot.tasks import variation

    task = run_dir_task(args.dir, args.set)
    if isinstance(args.contexts, Path):
        contexts = read_contexts(args.contexts, task)
        source = f"from {args.contexts}"
    else:
        n = args.contexts or task.variation.final_contexts
        contexts = variation.evaluation_contexts(task.variation, n, args.seed)
        source = f"{n} drawn from the task's ranges with evaluation seed {args.seed}"
    ev = evaluate_run(args.dir, contexts, source=source, overrides=args.set)
    print(format_evaluation(ev, method_labels(task)))
    print(f"wrote {Path(args.dir) / 'evaluation.json'}")
    return 0


def cmd_plot(args) -> int:
    print(f"wrote {api.plot_run(args.dir)}")
    return 0


def cmd_demo(args) -> int:
    """``planboot demo import``: a ROS bag's demonstration written as a demo file, atomically."""
    report = api.import_demo(
        args.bag,
        args.out,
        args.task,
        overrides=args.set,
        topic=args.topic,
        object_topic=args.object_topic,
        object_joint=args.object_joint,
        rate=args.rate,
        idle_threshold=args.idle_threshold,
        keep_idle=args.keep_idle,
    )
    print(f"{import_line(report)}; wrote {args.out}")
    return 0


def _interrupt_on_sigterm() -> None:
    """SIGTERM (a scheduler's or ``kill``'s stop) ends a run as Ctrl-C does: status 130, nothing lost."""

    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, handler)
    except ValueError:  # pragma: no cover - not the main thread
        pass


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # after parsing, so that --help and a bad argument answer at once
    from planboot.planning.ompl_planner import quiet_ompl  # heavy: the planner (pybullet, scipy)

    quiet_ompl()
    _interrupt_on_sigterm()
    handlers = {
        "tasks": cmd_tasks,
        "plan": cmd_plan,
        "run": cmd_run,
        "reproduce": cmd_reproduce,
        "ablate": cmd_ablate,
        "sweep": cmd_sweep,
        "bench": cmd_bench,
        "render": cmd_render,
        "export": cmd_export,
        "plot": cmd_plot,
        "evaluate": cmd_evaluate,
        "demo": cmd_demo,
        "robot-server": cmd_robot_server,
    }
    try:
        return handlers[args.command](args)
    except PlanbootError as e:
        sys.stderr.write(f"planboot: error: {e}\n")
        return 2
    except OSError as e:  # the file system refused (permissions, a missing parent, a full disk)
        what = f"{e.filename!r}: " if e.filename else ""
        sys.stderr.write(f"planboot: error: {what}{e.strerror or e}; expected a path planboot can write\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("planboot: interrupted; completed iterations are kept, rerun the same command to resume\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

"""The paper's hardware protocol, run against the stand-in robot (``planboot robot-server``).

    python scripts/hardware_protocol.py --out runs/hardware_protocol [--seeds 3] [--tasks microwave,tball]

The paper's hardware experiments (a 7-DoF Jaco, ROS and MoveIt): DMPs with 10 basis functions,
PI²-CMA with every rollout executed on the robot, the planner's demonstration against a human's
teleoperated one, three seeds. Here, for each task:

1. a robot-server serves the task's simulator with what hardware adds: a tracker's delay, noise and
   moving average on q_O (the paper used AR tags and OptiTrack, smoothed), and network latency;
2. a "teleoperated" demonstration is a ROS bag from ``scripts/synthetic_teleop.py`` (the planner's
   path followed imperfectly and recorded in simulation: a stand-in, **not** a human's), imported
   with ``planboot demo import``;
3. ``planboot run TASK --init planner,demo:FILE --robot tcp://...`` with ``[dmp] n_basis = 10``
   (and ``policy = "dmp"``, one planned demonstration) learns through the network.

Writes under ``--out``: each task's run directory, the bags, and ``summary.md`` / ``summary.json``:
final normalised return per arm (mean ± s.e. over seeds), episodes refused by the safety check,
and the wall time per update measured on the stand-in, beside what it would take on a robot that
runs in real time (``(rollouts + 1) x (horizon + reset)`` with ``--reset-seconds``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from planboot.experiments.stats import standard_error

ROOT = Path(__file__).resolve().parents[1]
# the tracker: (noise sd in the object joint's units, moving-average window, delay in control steps)
TRACKER = {"microwave": (0.02, 5, 2), "tball": (0.005, 5, 2)}  # 1.1 degrees of door angle; 5 mm of ball travel
SETTINGS = ["policy=dmp", "dmp.n_basis=10", "demos.n=1", "search.algorithm=pi2cma"]


def planboot(*args, **kw):
    return subprocess.run([sys.executable, "-m", "planboot.cli", *args], text=True, **kw)


def serve(task: str, noise, window, delay, latency: float, seed: int):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "robot-server",
            task,
            "--port",
            "0",
            "--object-noise",
            str(noise),
            "--object-window",
            str(window),
            "--object-delay",
            str(delay),
            "--latency",
            str(latency),
            "--seed",
            str(seed),
            *[x for s in SETTINGS for x in ("--set", s)],
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    if "serving" not in line:
        raise SystemExit(f"robot-server for {task} did not start: {line}")
    return proc, line.split(" on ")[1].split(";")[0]


def summarise(run: Path, task: str, rollouts: int, horizon: float, reset: float) -> dict:
    import csv

    rows = list(csv.DictReader(open(run / "results.csv")))
    out = {}
    for arm in sorted({r["init"] for r in rows}):
        mine = [r for r in rows if r["init"] == arm]
        last = max(int(r["iteration"]) for r in mine)
        first = np.array([float(r["normalized_return"]) for r in mine if int(r["iteration"]) == 0])
        final = np.array([float(r["normalized_return"]) for r in mine if int(r["iteration"]) == last])
        success = np.array([r["success"] in ("1", "True") for r in mine if int(r["iteration"]) == last])
        updates = [
            json.loads(x)
            for f in sorted((run / "updates").glob(f"{arm}_seed*.jsonl"))
            for x in f.read_text().splitlines()
        ]
        wall = np.array([u["robot_wall_seconds"] for u in updates])
        refused = sum(u["robot_refused"] for u in updates)
        sent = sum(u["robot_episodes"] for u in updates)
        out[arm] = {
            "seeds": len(final),
            "iterations": last,
            "iteration0": [float(first.mean()), standard_error(first)],
            "final": [float(final.mean()), standard_error(final)],
            "success": float(success.mean()),
            "episodes_sent": sent,
            "episodes_refused": refused,
            "wall_seconds_per_update": float(wall.mean()) if len(wall) else None,
            "real_time_seconds_per_update": (rollouts + 1) * (horizon + reset),
        }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", type=Path, default=Path("runs/hardware_protocol"))
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--tasks", default="microwave,tball")
    p.add_argument("--iterations", type=int, default=None, help="default: the task file's")
    p.add_argument("--rollouts", type=int, default=10, help="rollouts per update (default 10)")
    p.add_argument("--latency", type=float, default=0.005, help="the stand-in's reply latency, s (default 5 ms)")
    p.add_argument(
        "--reset-seconds",
        type=float,
        default=15.0,
        help="a real robot's reset between episodes, s, for the real-time projection (default 15)",
    )
    args = p.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    from planboot.tasks.spec import load_task

    summary = {}
    for task in args.tasks.split(","):
        spec = load_task(task, SETTINGS)
        noise, window, delay = TRACKER[task]
        bag = args.out / f"{task}_teleop.bag"
        demo = args.out / f"{task}_teleop.csv"
        if not bag.exists():
            subprocess.run(
                [
                    sys.executable,
                    str(ROOT / "scripts" / "synthetic_teleop.py"),
                    task,
                    "--out",
                    str(bag),
                    *[x for s in SETTINGS for x in ("--set", s)],
                ],
                check=True,
            )
        if not demo.exists():
            planboot(
                "demo",
                "import",
                str(bag),
                "--task",
                task,
                "--object-topic",
                "/object_state",
                "--out",
                str(demo),
                *[x for s in SETTINGS for x in ("--set", s)],
                check=True,
            )
        server, endpoint = serve(task, noise, window, delay, args.latency, 0)
        t0 = time.monotonic()
        try:
            budget = ["--rollouts", str(args.rollouts)] + (
                ["--iterations", str(args.iterations)] if args.iterations else []
            )
            planboot(
                "run",
                task,
                "--init",
                f"planner,demo:{demo}",
                "--seeds",
                str(args.seeds),
                *budget,
                *[x for s in SETTINGS for x in ("--set", s)],
                "--robot",
                endpoint,
                "--out",
                str(args.out / task),
                check=True,
            )
        finally:
            server.send_signal(signal.SIGTERM)
            server.communicate(timeout=30)
        summary[task] = {
            "tracker": {"noise": noise, "window": window, "delay_steps": delay},
            "wall_seconds": time.monotonic() - t0,
            "arms": summarise(args.out / task, task, args.rollouts, spec.horizon, args.reset_seconds),
        }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    lines = [
        "| task | arm | seeds | iteration 0 | final (it) | success | episodes sent / refused | "
        "wall s per update (stand-in) | s per update in real time |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    label = {
        "planner": "planner → LWR → PI²-CMA (DMP, 10 basis functions)",
        "demo": "demo (the synthetic teleop bag) → LWR → PI²-CMA (DMP, 10 basis functions)",
    }
    for task, s in summary.items():
        for arm, a in s["arms"].items():
            lines.append(
                f"| {task} | {label.get(arm, arm)} | {a['seeds']} | {a['iteration0'][0]:.3f} ± "
                f"{a['iteration0'][1]:.3f} | {a['final'][0]:.3f} ± {a['final'][1]:.3f} ({a['iterations']}) | "
                f"{100 * a['success']:.0f}% | {a['episodes_sent']} / {a['episodes_refused']} | "
                f"{a['wall_seconds_per_update']:.2f} | {a['real_time_seconds_per_update']:.0f} |"
            )
    (args.out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    sys.exit(main())

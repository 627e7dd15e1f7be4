"""A stand-in for a teleoperation recording: a ROS bag of /joint_states made without a robot or a human.

    python scripts/synthetic_teleop.py microwave --out teleop.bag            # ROS 1 bag
    python scripts/synthetic_teleop.py tball --out teleop_bag --seed 3       # ROS 2 bag (MCAP), a directory

On a robot you would record a teleoperated demonstration with ``rosbag record /joint_states`` (or
``ros2 bag record``). Here there is neither, so this makes one that has what such a recording has,
and says how it was made: it is **not** a human demonstration.

1. The planner's demonstration of the task (Algorithm 2, ``planning.seed`` + ``--seed``) is the path.
2. A "teleoperator" follows it imperfectly: ``--time-scale`` times slower on average, at a varying
   speed (a monotone time warp), with a smooth deviation of ``--deviation`` rad RMS per joint (three
   half-sine modes, zero at both ends), after and before ``--idle`` seconds standing still.
3. That motion is executed in the simulator by contact (the tracking controller of every rollout);
   the arm's joint encoders, as the simulator measured them, are published as
   ``sensor_msgs/JointState`` on ``/joint_states`` at ``--rate`` Hz with 1 ms of timing jitter, with
   the driver's own joint order (reversed) and two gripper finger joints the task does not use;
   the object's joint value, as a tracker would report it, on ``/object_state``.

The bag's ``/planboot/provenance`` topic (``std_msgs/String``) records all of this.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def teleop_motion(demo, dt: float, time_scale: float, deviation: float, idle: float, rng):
    """The imperfect follower's desired (y, ẏ) at the control rate: idle, the warped and deviated
    path, idle."""
    duration = demo.duration * time_scale
    n_move = int(round(duration / dt))
    n_idle = int(round(idle / dt))
    u = np.linspace(0.0, 1.0, n_move)
    a = rng.uniform(-0.5, 0.5)  # speed variation; |a| < 1 keeps the warp monotone
    s = (u + a * np.sin(2 * np.pi * u) / (2 * np.pi)) * demo.duration
    y, _ = demo.sample(demo.t[0] + s)
    d = y.shape[1]
    modes = np.stack([np.sin(np.pi * k * u) for k in (1, 2, 3)], axis=1)  # (n, 3), zero at both ends
    amp = rng.normal(0.0, 1.0, (3, d))
    dev = modes @ amp
    rms = np.sqrt(np.mean(dev**2, axis=0))
    y = y + dev * (deviation / np.where(rms > 0, rms, 1.0))
    y = np.vstack([np.repeat(y[:1], n_idle, axis=0), y, np.repeat(y[-1:], n_idle, axis=0)])
    yd = np.gradient(y, dt, axis=0)
    return y, yd


def write_bag(path: Path, t, q, names, q_object, object_joint: str, provenance: dict, rate: float, rng) -> None:
    """Publish the recording into a ROS 1 bag (``.bag``) or a ROS 2 bag with MCAP storage (a directory)."""
    from rosbags.typesys import Stores, get_typestore

    ros1 = path.suffix == ".bag"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    String = ts.types["std_msgs/msg/String"]
    stamps = (
        np.arange(t[0], t[-1], 1.0 / rate)
        + rng.normal(0.0, 0.001, int(np.ceil((t[-1] - t[0]) * rate)))[: len(np.arange(t[0], t[-1], 1.0 / rate))]
    )
    stamps = np.sort(np.clip(stamps, t[0], t[-1]))
    t0_ns = 1_766_000_000 * 10**9  # a wall-clock epoch, as a robot's stamps are
    order = list(range(len(names)))[::-1]
    fingers = ["finger_joint_1", "finger_joint_2"]

    def header(ns: int, seq: int):
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        return Header(seq=seq, stamp=stamp, frame_id="") if ros1 else Header(stamp=stamp, frame_id="")

    def ser(msg, kind):
        return ts.serialize_ros1(msg, kind) if ros1 else ts.serialize_cdr(msg, kind)

    if ros1:
        from rosbags.rosbag1 import Writer

        writer = Writer(path)
    else:
        from rosbags.rosbag2 import StoragePlugin, Writer

        writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    with writer:
        js = writer.add_connection("/joint_states", JointState.__msgtype__, typestore=ts)
        ob = writer.add_connection("/object_state", JointState.__msgtype__, typestore=ts)
        pv = writer.add_connection("/planboot/provenance", String.__msgtype__, typestore=ts)
        writer.write(pv, t0_ns, ser(String(data=json.dumps(provenance)), String.__msgtype__))
        qd = np.gradient(q, t, axis=0)
        for k, s in enumerate(stamps):
            ns = t0_ns + int(round(s * 1e9))
            pos = [float(np.interp(s, t, q[:, j])) for j in order] + [0.04, 0.04]
            vel = [float(np.interp(s, t, qd[:, j])) for j in order] + [0.0, 0.0]
            msg = JointState(
                header=header(ns, k),
                name=[names[j] for j in order] + fingers,
                position=np.array(pos),
                velocity=np.array(vel),
                effort=np.zeros(0),
            )
            writer.write(js, ns, ser(msg, JointState.__msgtype__))
            if k % 2 == 0:  # the tracker at half the rate
                o = JointState(
                    header=header(ns, k // 2),
                    name=[object_joint],
                    position=np.array([float(np.interp(s, t[1:], q_object))]),
                    velocity=np.zeros(0),
                    effort=np.zeros(0),
                )
                writer.write(ob, ns, ser(o, JointState.__msgtype__))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("task")
    p.add_argument("--out", type=Path, required=True, help="a .bag file (ROS 1) or a new directory (ROS 2, MCAP)")
    p.add_argument("--seed", type=int, default=0, help="the planning seed offset and the follower's randomness")
    p.add_argument("--time-scale", type=float, default=1.15, help="how much slower than the plan (default 1.15)")
    p.add_argument("--deviation", type=float, default=0.03, help="RMS deviation from the path, rad (default 0.03)")
    p.add_argument("--idle", type=float, default=0.5, help="seconds standing still before and after (default 0.5)")
    p.add_argument("--rate", type=float, default=125.0, help="/joint_states rate, Hz (default 125)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = p.parse_args(argv)
    if args.out.exists():
        sys.stderr.write(f"synthetic_teleop: --out {str(args.out)!r} exists; expected a new path\n")
        return 2

    import dataclasses

    from planboot.experiments.ppb import collect_demos
    from planboot.experiments.rollouts import track
    from planboot.planning.model import arm_joints
    from planboot.planning.ompl_planner import quiet_ompl
    from planboot.sim.env import PlanbootEnv
    from planboot.tasks.spec import load_task

    quiet_ompl()
    task = load_task(args.task, args.set)
    task = dataclasses.replace(
        task,
        demos=dataclasses.replace(task.demos, n=1),
        planning=dataclasses.replace(task.planning, seed=task.planning.seed + args.seed),
    )
    demo = collect_demos(task, log=lambda *a: None).demos[0]
    rng = np.random.default_rng([args.seed, 7])
    y, yd = teleop_motion(demo, task.control_dt, args.time_scale, args.deviation, args.idle, rng)
    with PlanbootEnv(task) as env:
        tr = track(env, y, yd, task.sim.tracking_gain, start={"q_robot": y[0]})
        d = env.n_joints
        q = np.vstack([tr.obs[:, :d], env._last_obs[None, :d]])
    t = np.arange(len(q)) * task.control_dt
    names, _, _ = arm_joints(task)
    provenance = {
        "made_by": "scripts/synthetic_teleop.py (not a human demonstration)",
        "task": task.name,
        "path": f"the planner's demo, planning seed {task.planning.seed}",
        "time_scale": args.time_scale,
        "deviation_rad_rms": args.deviation,
        "idle_s": args.idle,
        "rate_hz": args.rate,
        "executed_in": f"simulation ({task.sim.engine}), by contact",
        "object_final": float(tr.q_object[-1]),
    }
    write_bag(args.out, t, q, names, tr.q_object, task.object.joint, provenance, args.rate, rng)
    print(
        f"wrote {args.out}: {t[-1]:.2f} s of /joint_states at {args.rate:g} Hz ({args.time_scale:g}x the plan's "
        f"{demo.duration:.2f} s, {args.deviation:g} rad RMS off its path); the object ended at "
        f"{tr.q_object[-1]:.3f} (goal {task.object.goal:g})"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

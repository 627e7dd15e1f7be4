"""Plans and policies out to a robot: one episode of a run directory as a ``trajectory_msgs/JointTrajectory``.

``planboot export RUN_DIR`` (:func:`planboot.experiments.export.export_run`, which reads the run
directory) replays, in the run's simulator, the episode ``planboot render`` would show (the
planner's demonstration tracked by the tracking controller, or a stored policy's noise-free
evaluation episode: :func:`planboot.experiments.render.stored_episode`; here :func:`replay`) and
writes what the arm did as one joint trajectory (:func:`write_export`):

* one point per control step and one for the state after the last step, ``t_i = i · dt · S``
  (``dt = 1 / sim.control_hz``, ``S`` the ``--time-scale``, 1 by default);
* positions: the executed arm configuration q_R(t_i), as the simulator reported it;
* velocities: the central differences of those positions, ``(q_{i+1} - q_{i-1}) / (2 dt S)``,
  with the arm at rest before the start (``q_{-1} = q_0``), and 0 at the last point (the
  trajectory ends at rest, which ros2_control's joint_trajectory_controller demands by default).
  They are the executed motion's, consistent with the positions, so a spline through the points
  (what a joint_trajectory_controller interpolates) follows the executed path. In free motion
  they equal the mean of the velocities commanded over the steps on either side (to 1e-3 rad/s
  on PyBullet, 4e-2 on MuJoCo); where the arm could not follow (the motors' effort limits, the
  drawer against its stop) they say what it did, where the command says what it was told
  (measured in docs/export.md). The CSV has the commanded velocities too (``JOINT.command``);
* no accelerations (the controller then interpolates cubic splines, not quintic ones from
  accelerations that would only be finite differences of the above).

Before anything is written the trajectory as sent is checked against the hardware's limits, the
ones every command sent to a robot is checked against (``robot.safety.SafetyLimits``, the task's
``[safety]``): every position within the joint's limits (the URDF's), every velocity within
``[safety] velocity_limits`` and every acceleration, the finite difference
``(v_i - v_{i-1}) / (t_i - t_{i-1})`` (from rest before the first point), within ``[safety]
acceleration_limits`` (both default to ``[safety] margin`` x the robot's planning limits), and the end
effector within ``[safety]``'s workspace box if it has one (:meth:`SafetyLimits.violations
<planboot.robot.safety.SafetyLimits.violations>`, the one check). A violation is refused in one line
(:class:`~planboot.robot.safety.SafetyViolation`) naming the joint, the time, the value and the limit, and the
smallest ``--time-scale`` that passes. For a DMP policy the DMP's parameters are written beside the
trajectory, as ``OUT.dmp.json`` (:func:`dmp_export`), with what a runner on the robot needs to
regenerate the desired trajectory from another start (``docs/export.md`` has a reference rollout
in plain Python).

Needs the ``robot`` extra (rosbags) for ``bag`` and ``mcap``.
"""

from __future__ import annotations

import csv
import io
import json
import math
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planboot import suites
from planboot.errors import ConfigError, PlanbootError
from planboot.io import atomic_new_path, atomic_write_bytes, atomic_write_json
from planboot.policies.dmp import auto_substeps
from planboot.robot.safety import SafetyLimits, SafetyViolation, accelerations
from planboot.sim.env import RecordingEnv

__all__ = [
    "FORMATS",
    "TOPIC",
    "JointTrajectory",
    "Replayed",
    "check_limits",
    "check_request",
    "dmp_export",
    "dmp_path",
    "episode_trajectory",
    "executed_violations",
    "read_trajectory",
    "replay",
    "trajectory_csv",
    "trajectory_json",
    "write_export",
]

TRAJECTORY_FORMATS = ("bag", "mcap", "csv", "json")
FORMATS = (*TRAJECTORY_FORMATS, "onnx")  # onnx: a feedback policy itself (robot.feedback), not a trajectory
TOPIC = "/planboot/joint_trajectory"
MSGTYPE = "trajectory_msgs/msg/JointTrajectory"
ROSBAG2_VERSION = 8  # rosbags writes rosbag2 metadata version 8 (Iron) or 9 (Jazzy): the older one
DMP_EXPORT_FORMAT = "planboot.dmp-export"
DMP_EXPORT_VERSION = 1
MAX_TIME_SCALE = 100.0
_SUFFIX = {"bag": ".bag", "csv": ".csv", "json": ".json", "onnx": ".onnx"}


@dataclass(frozen=True)
class JointTrajectory:
    """A ``trajectory_msgs/JointTrajectory`` in numbers: ``P`` points of ``d`` joints."""

    joint_names: tuple[str, ...]
    times: np.ndarray  # (P,) time_from_start, s
    positions: np.ndarray  # (P, d)
    velocities: np.ndarray  # (P, d)
    commands: np.ndarray | None = None  # (P, d): the velocity commanded from each point to the next (CSV only)

    def accelerations(self) -> np.ndarray:
        """(P, d): ``(v_i - v_{i-1}) / (t_i - t_{i-1})``, with ``v_{-1} = 0`` one step before the
        first point (the arm starts from rest): ``robot.safety.accelerations``."""
        return accelerations(self.velocities, self.times)

    def nanoseconds(self) -> list[int]:
        """``time_from_start`` of each point in whole nanoseconds (rounded)."""
        return [int(round(t * 1e9)) for t in self.times.tolist()]


def episode_trajectory(
    joint_names, positions: np.ndarray, actions: np.ndarray, dt: float, time_scale: float = 1.0
) -> JointTrajectory:
    """The trajectory of an episode of ``N`` control steps: ``positions`` (N + 1, d) the arm's
    configuration before each step and after the last, ``actions`` (N, d) the joint velocities
    commanded over each step (clipped: what the arm was sent). Points at ``t_i = i · dt · S``
    (``S = time_scale``); velocities the central differences of the positions,
    ``(q_{i+1} - q_{i-1}) / (t_{i+1} - t_{i-1})``, the arm at rest before the start
    (``q_{-1} = q_0``), and 0 at the last point (the trajectory ends at rest); ``commands`` the
    commanded velocities divided by ``S`` (0 at the last point)."""
    positions = np.asarray(positions, dtype=float)
    actions = np.asarray(actions, dtype=float)
    n, d = actions.shape
    if positions.shape != (n + 1, d):
        raise ValueError(f"positions {positions.shape}: expected ({n + 1}, {d}) for {n} actions")
    step = dt * time_scale
    padded = np.vstack([positions[:1], positions, positions[-1:]])  # at rest before and after
    vel = (padded[2:] - padded[:-2]) / (2.0 * step)
    vel[-1] = 0.0
    commands = np.vstack([actions, np.zeros((1, d))]) / time_scale
    return JointTrajectory(tuple(joint_names), np.arange(n + 1) * step, positions.copy(), vel, commands)


def executed_violations(limits: SafetyLimits, positions: np.ndarray, dt: float) -> list:
    """What :func:`check_limits` finds in an executed motion: ``positions`` (N + 1, d), the arm
    before each of N control steps of ``dt`` and after the last, as :func:`episode_trajectory`
    makes it a trajectory (central differences, at rest before the start and at the end), checked by
    :meth:`SafetyLimits.violations` at the points' times (``[safety] learning``'s reflex,
    ``experiments.learners.reflex``)."""
    q = np.asarray(positions, dtype=float)
    traj = episode_trajectory(limits.joint_names, q, np.zeros((len(q) - 1, q.shape[1])), dt)
    return limits.violations(traj.velocities, traj.positions, times=traj.times)


def _needed_scale(ratio_v: float, ratio_a: float, scale: float) -> float:
    """The smallest time scale (to 0.01, rounded up) at which velocities ``ratio_v`` and
    accelerations ``ratio_a`` times their limits at ``scale`` come within them."""
    need = scale * max(ratio_v, math.sqrt(ratio_a), 1.0)
    s = math.ceil(need * 100.0 - 1e-9) / 100.0
    return s + 0.01 if s <= need else s


def check_limits(traj: JointTrajectory, limits: SafetyLimits, time_scale: float = 1.0) -> None:
    """Refuse ``traj`` if it breaks the hardware's limits, ``limits`` (the ones every command sent to
    a robot is checked against: :meth:`SafetyLimits.violations`, at the points' own times): a
    :class:`~planboot.robot.safety.SafetyViolation` of one line naming the worst point (joint name
    and index, time, value, limit) of the positions if any is out, else of the velocities or the
    accelerations, whichever needs the larger slow-down; how many points are beyond that limit (and
    the other one); and the smallest ``--time-scale`` that passes the velocity and acceleration
    checks (``time_scale``: the one ``traj`` was made with). Else the first non-finite point, or the
    first point whose end effector leaves the workspace box, which no time scale changes."""
    found = limits.violations(traj.velocities, traj.positions, times=traj.times)
    by: dict[str, list] = {}
    for v in found:
        by.setdefault(v.kind, []).append(v)
    if "finite" in by:
        raise SafetyViolation(f"export: {by['finite'][0]}; nothing written", found)
    if "position" in by:
        w = max(by["position"], key=lambda v: v.excess)  # the first of the worst
        j = w.joint
        raise SafetyViolation(
            f"export: joint {w.name!r} (index {j}) at t = {w.time:.3f} s: position {w.value:.6g} is outside "
            f"its limits [{limits.lower[j]:.6g}, {limits.upper[j]:.6g}] (the URDF's) by {w.excess:.3g}"
            f"{_worst_of(_points(by['position']))}; nothing written (no --time-scale changes a position)",
            found,
        )
    if not ("velocity" in by or "acceleration" in by):
        if "workspace" in by:
            raise SafetyViolation(
                f"export: {by['workspace'][0]}; nothing written (no --time-scale moves the path)", found
            )
        return
    worst = {k: max(by.get(k, ()), key=lambda v: v.ratio, default=None) for k in ("velocity", "acceleration")}
    rv, ra = (w.ratio if w is not None else 0.0 for w in worst.values())
    # name the kind that needs the larger slow-down (a velocity scales with 1/S, an acceleration 1/S²)
    kind = "velocity" if rv >= math.sqrt(ra) else "acceleration"
    other = "acceleration" if kind == "velocity" else "velocity"
    w, i, j = worst[kind], worst[kind].step, worst[kind].joint
    if kind == "velocity":
        when = f"t = {w.time:.3f} s"
    else:  # the change from the point before (or from rest, one step before the first)
        before = traj.times[i - 1] if i else traj.times[0] - (traj.times[1] - traj.times[0])
        when = f"t = {before:.3f}..{w.time:.3f} s"
    key = {"velocity": "velocity_limits", "acceleration": "acceleration_limits"}
    also = _points(by.get(other, ()))
    also_text = f"; {also} points beyond [safety] {key[other]} too" if also else ""
    s = _needed_scale(rv, ra, time_scale)
    raise SafetyViolation(
        f"export: joint {w.name!r} (index {j}) at {when}: {kind} {w.value:.6g} exceeds [safety] {key[kind]}[{j}] = "
        f"{w.limit:.6g}{_worst_of(_points(by[kind]))}{also_text}; nothing written; --time-scale {s:.2f} passes every "
        f"velocity and acceleration check (the same path, {s:.2f} times slower)",
        found,
    )


def _points(violations) -> int:
    """How many points (steps) ``violations`` are at."""
    return len({v.step for v in violations})


def _worst_of(count: int) -> str:
    return f" (the worst of {count} points beyond it)" if count > 1 else ""


@dataclass(frozen=True)
class Replayed:
    """The episode :func:`replay` executed: the arm's configuration before each step and after the
    last (N + 1, d), the velocities commanded (N, d), the rewards and the object's value after each
    step, the learner (None for a demonstration) and the episode (``render.StoredEpisode``)."""

    joint_names: tuple[str, ...]
    positions: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    q_object: np.ndarray
    learner: object
    episode: object

    def trajectory(self, time_scale: float = 1.0) -> JointTrajectory:
        """The episode as a joint trajectory (:func:`episode_trajectory`)."""
        return episode_trajectory(
            self.joint_names, self.positions, self.actions, self.episode.task.control_dt, time_scale
        )


def replay(stored) -> Replayed:
    """Execute ``stored`` (an episode a run directory stores, ``experiments.render.StoredEpisode``:
    its ``task``, ``what`` and ``execute(env)``) once in its task's simulator, recording it
    (:class:`~planboot.sim.env.RecordingEnv`); a failed simulation is refused (nothing sensible to
    send a robot)."""
    names, _, _ = suites.of(stored.task).arm_joints(stored.task)
    with suites.make_env(stored.task, cls=RecordingEnv) as env:
        executed = stored.execute(env)
        recordings = env.recordings
    if len(recordings) != 1:  # evaluate() and demo_transitions() run one episode: anything else is a bug
        raise RuntimeError(f"expected one episode to record, got {len(recordings)}")
    rec = recordings[0]
    if rec.fault is not None:
        raise PlanbootError(f"export: the simulation of {stored.what} failed ({rec.fault}); nothing written")
    if len(names) != len(rec.positions[0]):
        raise RuntimeError(f"{len(names)} arm joint names for {len(rec.positions[0])} joints")
    return Replayed(
        tuple(names),
        np.array(rec.positions),
        np.array(rec.sent),
        np.array(rec.rewards),
        np.array(rec.q_object[1:]),
        executed.learner,
        stored,
    )


# ------------------------------------------------------------------------------------------- DMP
def dmp_path(out: str | Path) -> Path:
    """Where the DMP's parameters go beside trajectory ``out``: ``OUT.dmp.json`` (the whole name,
    suffix included: ``traj.bag`` -> ``traj.bag.dmp.json``; a ROS 2 bag directory ``traj`` ->
    ``traj.dmp.json`` beside it)."""
    out = Path(out)
    return out.with_name(out.name + ".dmp.json")


def dmp_export(dmp, task, joint_names, time_scale: float = 1.0, source: dict | None = None) -> dict:
    """The JSON document of a DMP policy for a runner on the robot: ``dmp`` (:meth:`DMP.to_dict`:
    weights, goal, start ``y0``, duration ``tau``, forcing amplitudes, the constants), the basis the
    weights belong to (``centres``, ``widths``), how planboot rolled it out (``dt``, ``steps``, RK4
    ``substeps`` per step), the tracking controller that executed it (gain, velocity limits), the
    ``time_scale`` of the trajectory file written with it and where it came from."""
    dt = float(task.control_dt)
    return {
        "format": DMP_EXPORT_FORMAT,
        "version": DMP_EXPORT_VERSION,
        "joint_names": list(joint_names),
        "dmp": dmp.to_dict(),
        "basis": {"centres": dmp.centres.tolist(), "widths": dmp.widths.tolist()},
        "rollout": {
            "dt": dt,
            "steps": int(task.n_steps),
            "substeps": auto_substeps(dt, dmp.config.max_step),
            "scheme": "classic RK4 from rest at y0, substeps equal steps per dt; phase in closed form",
        },
        "controller": {
            "law": "a = clip(yd + k (y - q), -velocity_limits, velocity_limits)",
            "tracking_gain": float(task.sim.tracking_gain),
            "velocity_limits": [float(v) for v in task.robot.velocity_limits],
        },
        "time_scale": float(time_scale),
        "source": source or {},
    }


# ----------------------------------------------------------------------------------------- formats
def _ros_messages(traj: JointTrajectory, typestore):
    """The trajectory as a rosbags message of ``typestore``'s JointTrajectory."""
    t = typestore.types
    Time, Duration = t["builtin_interfaces/msg/Time"], t["builtin_interfaces/msg/Duration"]
    Header, Point = t["std_msgs/msg/Header"], t["trajectory_msgs/msg/JointTrajectoryPoint"]
    Traj = t[MSGTYPE]
    header_fields = {"stamp": Time(sec=0, nanosec=0), "frame_id": ""}
    if "seq" in Header.__dataclass_fields__:  # ROS 1
        header_fields["seq"] = 0
    empty = np.zeros(0, dtype=np.float64)
    points = [
        Point(
            positions=np.ascontiguousarray(p, dtype=np.float64),
            velocities=np.ascontiguousarray(v, dtype=np.float64),
            accelerations=empty,
            effort=empty,
            time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000),
        )
        for p, v, ns in zip(traj.positions, traj.velocities, traj.nanoseconds())
    ]
    return Traj(header=Header(**header_fields), joint_names=list(traj.joint_names), points=points)


def _write_bag(traj: JointTrajectory, path: Path, topic: str) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as writer:
        conn = writer.add_connection(topic, MSGTYPE, typestore=ts)
        writer.write(conn, 0, ts.serialize_ros1(_ros_messages(traj, ts), MSGTYPE))


def _write_mcap(traj: JointTrajectory, path: Path, topic: str) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    with Writer(path, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(topic, MSGTYPE, typestore=ts)
        writer.write(conn, 0, ts.serialize_cdr(_ros_messages(traj, ts), MSGTYPE))


def trajectory_json(traj: JointTrajectory) -> dict:
    """The trajectory as the JSON object of a JointTrajectory message (ROS 2 field names)."""
    points = [
        {
            "positions": p.tolist(),
            "velocities": v.tolist(),
            "accelerations": [],
            "effort": [],
            "time_from_start": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
        }
        for p, v, ns in zip(traj.positions, traj.velocities, traj.nanoseconds())
    ]
    return {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""},
        "joint_names": list(traj.joint_names),
        "points": points,
    }


def trajectory_csv(traj: JointTrajectory) -> bytes:
    """One row per point: ``t`` (s), then ``JOINT.position``, ``JOINT.velocity`` and (if the
    trajectory has them) ``JOINT.command``, the velocity commanded from this point to the next, per
    joint; floats written to round-trip exactly."""
    names = traj.joint_names
    cols = [traj.positions, traj.velocities] + ([traj.commands] if traj.commands is not None else [])
    kinds = ["position", "velocity", "command"][: len(cols)]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["t", *(f"{n}.{k}" for k in kinds for n in names)])
    for i, t in enumerate(traj.times.tolist()):
        w.writerow([repr(t), *(repr(x) for c in cols for x in c[i].tolist())])
    return buf.getvalue().encode()


def read_trajectory(path: str | Path, fmt: str) -> JointTrajectory:
    """Read back what :func:`write_export` wrote (the one message of a bag, or the CSV / JSON file)."""
    path = Path(path)
    if fmt == "json":
        doc = json.loads(path.read_text())
        pts = doc["points"]
        return JointTrajectory(
            tuple(doc["joint_names"]),
            np.array([p["time_from_start"]["sec"] + p["time_from_start"]["nanosec"] * 1e-9 for p in pts]),
            np.array([p["positions"] for p in pts]),
            np.array([p["velocities"] for p in pts]),
        )
    if fmt == "csv":
        rows = list(csv.reader(path.read_text().splitlines()))
        head, data = rows[0], np.array(rows[1:], dtype=float)
        names = tuple(h[: -len(".position")] for h in head[1:] if h.endswith(".position"))
        d = len(names)
        return JointTrajectory(
            names,
            data[:, 0],
            data[:, 1 : 1 + d],
            data[:, 1 + d : 1 + 2 * d],
            data[:, 1 + 2 * d : 1 + 3 * d] if len(head) > 1 + 2 * d else None,
        )
    if fmt in ("bag", "mcap"):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            msgs = [reader.deserialize(raw, conn.msgtype) for conn, _, raw in reader.messages()]
        if len(msgs) != 1:
            raise ValueError(f"{path}: {len(msgs)} messages; expected the one planboot export writes")
        m = msgs[0]
        return JointTrajectory(
            tuple(m.joint_names),
            np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in m.points]),
            np.array([p.positions for p in m.points]),
            np.array([p.velocities for p in m.points]),
        )
    raise ConfigError("format", fmt, f"one of {', '.join(TRAJECTORY_FORMATS)}")


def _check_out(fmt: str, out: Path) -> None:
    if fmt not in FORMATS:
        raise ConfigError("--format", fmt, f"one of {', '.join(FORMATS)}")
    if fmt == "mcap":
        if out.suffix in (".mcap", ".bag", ".csv", ".json", ".db3"):
            raise ConfigError(
                "--out",
                str(out),
                "a directory name for the ROS 2 bag (it holds metadata.yaml and "
                f"{out.stem}.mcap), without a file suffix",
            )
        if out.exists() or out.is_symlink():
            raise ConfigError(
                "--out", str(out), "a path that does not exist yet (a ROS 2 bag is a directory: it is not overwritten)"
            )
    elif out.suffix != _SUFFIX[fmt]:
        raise ConfigError("--out", str(out), f"a file name ending in {_SUFFIX[fmt]} for --format {fmt}")
    if out.is_dir() and fmt != "mcap":
        raise ConfigError("--out", str(out), "a file name, not a directory")


def check_request(fmt: str, out: str | Path, time_scale: float) -> Path:
    """Refuse (:class:`~planboot.errors.ConfigError`) an export to ``out`` in ``fmt`` at
    ``time_scale`` before anything is executed: a format of :data:`FORMATS` and an ``out`` that suits
    it, a time scale in 1..``MAX_TIME_SCALE``, rosbags installed for ``bag`` and ``mcap``. Returns
    ``out`` as a Path."""
    out = Path(out)
    _check_out(fmt, out)
    if fmt == "onnx":
        if time_scale != 1.0:
            raise ConfigError(
                "--time-scale", time_scale, "1 with --format onnx (a feedback policy acts at the control rate)"
            )
        for module in ("onnx", "onnxscript"):
            try:
                __import__(module)
            except ImportError:
                raise ConfigError(
                    "--format", fmt, f"{module} installed (pip install 'planboot[robot]'), or a trajectory format"
                ) from None
        return out
    if isinstance(time_scale, bool) or not (1.0 <= float(time_scale) <= MAX_TIME_SCALE):
        raise ConfigError(
            "--time-scale",
            time_scale,
            f"a number in 1..{MAX_TIME_SCALE:g} (how many times slower than the simulated episode)",
        )
    if fmt in ("bag", "mcap"):
        try:
            import rosbags  # noqa: F401  (optional: the robot extra; only its presence is checked here)
        except ImportError:
            raise ConfigError(
                "--format", fmt, "rosbags installed (pip install 'planboot[robot]'), or --format csv or json"
            ) from None
    return out


def policy_doc_path(out: str | Path) -> Path:
    """Where an ONNX policy's document goes beside it: ``OUT.json`` (``policy.onnx`` ->
    ``policy.onnx.json``)."""
    out = Path(out)
    return out.with_name(out.name + ".json")


def write_policy(exported, out: str | Path) -> list[Path]:
    """Write an exported feedback policy (``robot.feedback.ExportedPolicy``): the graph to ``out``
    and its document to :func:`policy_doc_path` (``out``), the pair whole or not at all."""
    out = Path(out)
    side = policy_doc_path(out)
    atomic_write_bytes(out, exported.onnx)
    try:
        atomic_write_json(side, exported.doc)
    except BaseException:
        out.unlink(missing_ok=True)
        raise
    return [out, side]


def write_export(
    rep: Replayed,
    *,
    fmt: str,
    out: str | Path,
    time_scale: float = 1.0,
    topic: str = TOPIC,
    dmp=None,
    source: dict | None = None,
) -> tuple[list[Path], str]:
    """Write the replayed episode ``rep`` (:func:`replay`) to ``out`` in format ``fmt``
    (:data:`FORMATS`; checked by :func:`check_request`) at ``time_scale``, and, with ``dmp`` (the
    policy that ran, a ``policies.dmp.DMP``), its parameters to :func:`dmp_path` (``out``)
    (:func:`dmp_export`, with ``source``). Returns the paths written and a sentence about them.
    Nothing is written if the trajectory fails :func:`check_limits`; each file appears whole or not
    at all (an earlier export's DMP beside ``out`` is removed when there is none)."""
    out = Path(out)
    task = rep.episode.task
    names = rep.joint_names
    traj = rep.trajectory(time_scale)
    check_limits(traj, SafetyLimits.from_task(task), time_scale)
    doc = None if dmp is None else dmp_export(dmp, task, names, time_scale, source)
    side = dmp_path(out)
    if fmt == "json":
        atomic_write_json(out, trajectory_json(traj))
    elif fmt == "csv":
        atomic_write_bytes(out, trajectory_csv(traj))
    else:
        writer = _write_bag if fmt == "bag" else _write_mcap
        with atomic_new_path(out) as tmp:
            writer(traj, tmp, topic)
    written = [out]
    try:
        if doc is not None:
            atomic_write_json(side, doc)
            written.append(side)
        elif side.is_file():  # an earlier export's DMP beside this name would describe another trajectory
            side.unlink()
    except BaseException:  # the pair is written whole or not at all
        if out.is_dir():
            shutil.rmtree(out, ignore_errors=True)
        else:
            out.unlink(missing_ok=True)
        raise
    n = len(traj.times)
    what = (
        f"{rep.episode.what}: {n} points of {len(names)} joints over {traj.times[-1]:.3f} s"
        + (f" ({time_scale:g} times slower than simulated)" if time_scale != 1.0 else "")
        + f"; object ended at {rep.q_object[-1]:.3f}; return {rep.rewards.sum():.6g}"
    )
    return written, what

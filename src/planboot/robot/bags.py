"""Demonstrations in from a robot: ROS bags read with the pure-Python ``rosbags`` library (no ROS install).

Accepted bags: a ROS 1 ``.bag`` file, a ROS 2 bag directory (with ``metadata.yaml``; sqlite3 or
MCAP storage), a bare ``.mcap`` file and a bare ``.db3`` (sqlite3) file. Messages are decoded with
the bag's own message definitions where it has them (ROS 1 bags and MCAP always do), else with
rosbags' ROS 2 Humble (ROS 1 Noetic for a ``.bag``) definitions.

Importing a demonstration (:func:`import_bag`, ``planboot demo import``, ``--init demo:BAG``):

1. the ``sensor_msgs/JointState`` messages of a topic (default ``/joint_states``) are read; each
   message's joints are mapped by name onto the task's arm chain (``planning.model.arm_joints``,
   base to ``ee_link``): the bag may list them in any order, the order may change from message to
   message, and other joints (gripper fingers) are ignored;
2. each message's time is its ``header.stamp`` when every message has a nonzero one, else the time
   the bag received it; the times must increase strictly;
3. the positions (and velocities, when every message has one per joint) are checked as a demo
   file's are (``planning.demo_file.demos_from_arrays``: finite, within the joint limits), errors
   naming the message by its index among the topic's messages (from 0);
4. idle time is cut (unless ``keep_idle``): the demonstration starts at the last message before any
   arm joint has moved more than ``idle_threshold`` (rad) from its first recorded position, and ends
   at the first message after which no joint moves more than that from its final position;
5. the kept span is resampled onto a uniform grid ``t = k / rate`` (default: the task's control
   rate ``sim.control_hz``) by linear interpolation of the positions, the grid's last sample at or
   just after the span's end (holding the final position); velocities are the recorded ones
   resampled the same way, else finite differences (``np.gradient``) of the resampled positions;
6. the object's configuration q_O, if an object topic is given, is interpolated onto the same grid
   (held before its first and after its last message): a ``std_msgs/Float64`` (its ``data``, at
   the bag's receive time) or a ``sensor_msgs/JointState`` (its single position, or that of the
   joint ``object_joint``; timed as in step 2). Without one, q_O is the task's start. Stamps of the
   two topics are compared as they are: both should be on the robot's clock (ROS time).

A bag that is not one, or does not hold such a demonstration, raises :class:`BagError` (a
``DemoFileError``): one line naming the bag, the topic, message or joint, the value found and what
is accepted. Needs the ``robot`` extra (rosbags).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from planboot import suites
from planboot.planning.demo_file import DemoFileError, demos_from_arrays, read_demo_file

BAG_SUFFIXES = (".bag", ".mcap", ".db3")
ACCEPTED = "a ROS 1 .bag file, a ROS 2 bag directory (with metadata.yaml), an .mcap or a .db3 file"
JOINT_STATE = "sensor_msgs/msg/JointState"
FLOAT64 = "std_msgs/msg/Float64"
DEFAULT_TOPIC = "/joint_states"
IDLE_THRESHOLD = 1e-3  # rad
MAX_SAMPLES = 10_000_000  # of the resampled demonstration: far above any demo, below a MemoryError

__all__ = [
    "BagError",
    "DEFAULT_TOPIC",
    "IDLE_THRESHOLD",
    "JOINT_STATE",
    "FLOAT64",
    "idle_span",
    "import_bag",
    "import_line",
    "is_bag",
    "joint_series",
    "object_series",
    "read_demos",
    "resample",
    "uniform_grid",
]


class BagError(DemoFileError):
    """A ROS bag is unreadable or does not hold a demonstration of the task's arm."""


def is_bag(path: str | Path) -> bool:
    """Whether ``path`` is to be read as a ROS bag (a ``.bag``, ``.mcap`` or ``.db3`` name, or a
    directory: a ROS 2 bag) rather than as a demo file."""
    path = Path(path)
    return path.suffix in BAG_SUFFIXES or path.is_dir()


def read_demos(path: str | Path, task) -> list:
    """The recorded demonstrations in ``path`` for ``task``: a ROS bag (:func:`is_bag`) imported
    with the defaults (topic ``/joint_states``, the task's control rate, idle time cut), else a
    demo file (``planning.demo_file.read_demo_file``). The one reader behind ``--init demo:FILE``."""
    if is_bag(path):
        return import_bag(path, task)[0]
    return read_demo_file(path, task, joints=suites.of(task).arm_joints(task))


def _where(path: Path) -> str:
    return f"bag {str(path)!r}"


def _type_name(msgtype: str | None) -> str:
    """A message type as ROS users write it (``sensor_msgs/JointState``); rosbags says ``.../msg/...``."""
    return msgtype.replace("/msg/", "/") if msgtype else "messages of several types"


def _one_line(e: BaseException) -> str:
    return " ".join(str(e).split())


def _stamp(ns: int) -> str:
    """A time stamp in ns as ``sec.nanosec``, the way ROS prints one."""
    return f"{ns // 10**9}.{ns % 10**9:09d}"


def _messages(path: Path, wanted: dict[str, tuple[str, tuple[str, ...]]]) -> tuple[dict[str, list], dict[str, str]]:
    """The messages of each topic of ``wanted`` (topic -> the option that named it, the accepted
    message types in rosbags' names), as (receive time in ns, message) in the bag's order, and the
    type of each of those topics."""
    where = _where(path)
    if not path.exists():
        raise BagError(f"{where}: not found; expected {ACCEPTED}")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise BagError(f"{where}: a directory without metadata.yaml; expected {ACCEPTED}")
    if not path.is_dir() and path.suffix not in BAG_SUFFIXES:
        raise BagError(f"{where}: not a ROS bag (suffix {path.suffix!r}); expected {ACCEPTED}")
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise BagError(
            f"{where}: reading ROS bags needs the robot extra (rosbags); expected "
            "pip install -c constraints.txt -e '.[robot]'"
        ) from None
    default = get_typestore(Stores.ROS1_NOETIC if path.suffix == ".bag" else Stores.ROS2_HUMBLE)
    try:
        reader = AnyReader([path], default_typestore=default)
        reader.open()
    except Exception as e:  # rosbags' reader errors, a corrupt database or YAML, a short file ...
        raise _unreadable(path, e) from None
    try:
        topics = {name: info.msgtype for name, info in reader.topics.items()}
        for topic, (option, accepted) in wanted.items():
            if topic not in topics:
                have = ", ".join(f"{t} ({_type_name(m)})" for t, m in sorted(topics.items())) or "none"
                raise BagError(f"{where}: no topic {topic!r} ({option}); expected one of the bag's topics: {have}")
            if topics[topic] not in accepted:
                raise BagError(
                    f"{where}: topic {topic!r} ({option}) holds {_type_name(topics[topic])}; expected "
                    f"{' or '.join(_type_name(a) for a in accepted)}"
                )
        out: dict[str, list] = {t: [] for t in wanted}
        stream = reader.messages(connections=[c for c in reader.connections if c.topic in wanted])
        while True:
            try:
                conn, t, raw = next(stream)
            except StopIteration:
                break
            except Exception as e:  # a storage damaged past what opening it reads (a cut sqlite3 file)
                raise _unreadable(path, e) from None
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as e:
                raise BagError(
                    f"{where}: message {len(out[conn.topic])} of topic {conn.topic!r} is not a readable "
                    f"{_type_name(conn.msgtype)} ({type(e).__name__}: {_one_line(e)}); expected an "
                    "intact bag"
                ) from None
            out[conn.topic].append((int(t), msg))
        return out, {t: topics[t] for t in wanted}
    finally:
        reader.close()


def _unreadable(path: Path, e: Exception) -> BagError:
    """The one line for a bag rosbags cannot read, with its reason."""
    hint = (
        "; a ROS 1 bag whose recording was cut short needs 'rosbag reindex' first"
        if path.suffix == ".bag" and "index" in str(e).lower()
        else ""
    )
    return BagError(
        f"{_where(path)}: not a readable ROS bag ({type(e).__name__}: {_one_line(e)}); expected {ACCEPTED}{hint}"
    )


def _times(received: np.ndarray, stamps: np.ndarray | None, where: str) -> tuple[np.ndarray, str]:
    """The messages' times (ns): their header stamps when every one is nonzero, else (or without
    stamps) their receive times; and which it was. Raises BagError unless they increase strictly."""
    use = stamps is not None and bool(np.all(stamps != 0))
    t, clock = (stamps, "header.stamp") if use else (received, "receive time")
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        i = int(back[0]) + 1
        raise BagError(
            f"{where}: {clock} of message {i} is {_stamp(int(t[i]))} after {_stamp(int(t[i - 1]))} "
            f"(message {i - 1}); expected strictly increasing time stamps"
        )
    return t, clock


def _header_ns(msg) -> int:
    return int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec)


def joint_series(messages: list, arm: list[str], where: str, robot: str = "the robot") -> dict:
    """The arm joints' positions in ``JointState`` messages, mapped by name onto ``arm``'s order.

    Parameters
    ----------
    messages:
        (receive time in ns, ``sensor_msgs/JointState``) pairs, in the bag's order.
    arm:
        the arm joint names, in the order of the arm chain.
    where:
        the start of every error (the bag and the topic).
    robot:
        how errors name the robot the joints are of.

    Returns
    -------
    dict with ``t`` (m,) int64 times in ns (see :func:`_times`), ``clock`` (``"header.stamp"`` or
    ``"receive time"``), ``q`` (m, n) positions in ``arm``'s order, ``qd`` (m, n) velocities or None
    unless every message has one per joint name, and ``ignored``: the other joint names seen, sorted.
    """
    m, n = len(messages), len(arm)
    q, qd = np.empty((m, n)), np.empty((m, n))
    received, stamps = np.empty(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    velocities, seen = True, set()
    for i, (t, msg) in enumerate(messages):
        names, pos = list(msg.name), np.asarray(msg.position, dtype=float)
        if len(pos) != len(names):
            raise BagError(
                f"{where}, message {i}: {len(names)} joint names and {len(pos)} positions; "
                "expected one position per name"
            )
        index = {}
        for k, name in enumerate(names):
            index.setdefault(name, k)
        missing = [a for a in arm if a not in index]
        if missing:
            raise BagError(
                f"{where}, message {i}: no joint {', '.join(missing)}; expected the {n} arm joints of "
                f"{robot} ({', '.join(arm)}) among the message's joints: {', '.join(names) or 'none'}"
            )
        cols = [index[a] for a in arm]
        q[i] = pos[cols]
        vel = np.asarray(msg.velocity, dtype=float)
        if velocities and len(vel) == len(names):
            qd[i] = vel[cols]
        else:
            velocities = False
        seen.update(names)
        received[i], stamps[i] = t, _header_ns(msg)
    times, clock = _times(received, stamps, where)
    return {"t": times, "clock": clock, "q": q, "qd": qd if velocities else None, "ignored": sorted(seen - set(arm))}


def object_series(messages: list, msgtype: str, joint: str | None, where: str) -> dict:
    """The object's configuration q_O in an object topic's messages.

    Parameters
    ----------
    messages:
        (receive time in ns, message) pairs, in the bag's order.
    msgtype:
        their type: ``std_msgs/msg/Float64`` (``data``, at the receive time) or
        ``sensor_msgs/msg/JointState`` (the position of ``joint``, or the message's only one; timed
        by header stamps when every one is nonzero, else by receive time).
    joint:
        the object joint's name in a JointState; None for a single-joint message.
    where:
        the start of every error (the bag and the topic).

    Returns
    -------
    dict with ``t`` (m,) int64 times in ns, ``clock`` and ``q`` (m,) the object's configurations.
    Raises BagError for a missing joint, a non-finite value or times that do not increase strictly.
    """
    m = len(messages)
    if m == 0:
        raise BagError(f"{where}: no messages; expected at least one with the object's configuration")
    q = np.empty(m)
    received, stamps = np.empty(m, dtype=np.int64), np.zeros(m, dtype=np.int64)
    for i, (t, msg) in enumerate(messages):
        received[i] = t
        if msgtype == FLOAT64:
            q[i] = float(msg.data)
            continue
        names, pos = list(msg.name), np.asarray(msg.position, dtype=float)
        if joint is None and len(pos) != 1:
            raise BagError(
                f"{where}, message {i}: {len(pos)} positions (joints {', '.join(names) or 'none'}); "
                "expected one, or --object-joint NAME to choose"
            )
        if joint is not None:
            if joint not in names or len(pos) != len(names):
                raise BagError(
                    f"{where}, message {i}: no position of joint {joint!r} (--object-joint); expected "
                    f"one of the message's joints: {', '.join(names) or 'none'}"
                )
            q[i] = pos[names.index(joint)]
        else:
            q[i] = pos[0]
        stamps[i] = _header_ns(msg)
    bad = np.flatnonzero(~np.isfinite(q))
    if len(bad):
        raise BagError(f"{where}: q_object of message {int(bad[0])} is {float(q[bad[0]])!r}; expected finite numbers")
    times, clock = _times(received, None if msgtype == FLOAT64 else stamps, where)
    return {"t": times, "clock": clock, "q": q}


def idle_span(q: np.ndarray, threshold: float) -> tuple[int, int] | None:
    """The first and last sample of ``q`` (m, n) to keep when idle time is cut: the last sample before
    any joint is more than ``threshold`` from its first value, and the first sample after which no
    joint is more than ``threshold`` from its final value (at least the first sample that moved).
    None when no joint ever moves more than ``threshold``."""
    moved = np.flatnonzero(np.max(np.abs(q - q[0]), axis=1) > threshold)
    if len(moved) == 0:
        return None
    away = np.flatnonzero(np.max(np.abs(q - q[-1]), axis=1) > threshold)
    last = len(q) - 1 if len(away) == 0 else min(int(away[-1]) + 1, len(q) - 1)
    return max(int(moved[0]) - 1, 0), max(last, int(moved[0]))


def uniform_grid(duration: float, rate: float) -> np.ndarray:
    """``k / rate`` for k = 0 .. K, K the least with ``K / rate >= duration`` (so the grid covers
    ``[0, duration]``, its last sample less than one step past the end)."""
    k = max(math.ceil(duration * rate - 1e-9), 1)
    return np.arange(k + 1) / rate


def resample(t: np.ndarray, q: np.ndarray, qd: np.ndarray | None, rate: float):
    """Positions ``q`` (m, n) at times ``t`` (m,), s, from 0, strictly increasing, on the uniform
    grid :func:`uniform_grid` (``t[-1]``, ``rate``) by linear interpolation (held after ``t[-1]``).

    Returns (grid, positions, velocities): the velocities are ``qd`` interpolated the same way when
    given, else finite differences (``np.gradient``, second order inside) of the resampled positions.
    """
    grid = uniform_grid(float(t[-1]), rate)
    qg = np.stack([np.interp(grid, t, q[:, j]) for j in range(q.shape[1])], axis=1)
    if qd is not None:
        qdg = np.stack([np.interp(grid, t, qd[:, j]) for j in range(q.shape[1])], axis=1)
    else:
        qdg = np.gradient(qg, grid, axis=0)
    return grid, qg, qdg


def import_bag(
    path: str | Path,
    task,
    topic: str = DEFAULT_TOPIC,
    object_topic: str | None = None,
    object_joint: str | None = None,
    rate: float | None = None,
    idle_threshold: float = IDLE_THRESHOLD,
    keep_idle: bool = False,
) -> tuple[list, dict]:
    """One demonstration of ``task``'s arm from the ROS bag ``path`` (the steps of the module docstring).

    Parameters
    ----------
    path:
        the bag: a ``.bag`` file, a ROS 2 bag directory, an ``.mcap`` or ``.db3`` file.
    task:
        the task whose arm chain the joints are mapped onto and whose limits they are checked against.
    topic:
        the arm's ``sensor_msgs/JointState`` topic.
    object_topic, object_joint:
        the object's configuration q_O (see the module docstring); ``object_joint`` alone reads it
        from ``topic``. None: q_O is the task's start throughout.
    rate:
        Hz of the resampled demonstration (default: ``task.sim.control_hz``).
    idle_threshold:
        rad a joint must move for the arm to count as moving (the idle cut).
    keep_idle:
        keep the whole recording (no idle cut).

    Returns
    -------
    ([``planning.demo.Demo``], report): the demonstration (t from 0 at ``rate``, q, qd, q_O; its
    report holds ``source`` and the import's report under ``bag``) and the report: the bag, topic,
    messages, clock, durations before and after the cut (s), what was cut at each end (s), rate,
    samples, the arm joints mapped, the other joints ignored, where velocities and q_O came from.
    Raises :class:`BagError` (one line) for a bag that is not one or holds no such demonstration.
    """
    path = Path(path)
    rate = float(task.sim.control_hz if rate is None else rate)
    if not (math.isfinite(rate) and rate > 0):
        raise BagError(f"--rate: got {rate!r}; expected a number of Hz > 0")
    if not (math.isfinite(idle_threshold) and idle_threshold >= 0):
        raise BagError(f"--idle-threshold: got {idle_threshold!r}; expected a number of rad >= 0")
    if object_joint is not None and object_topic is None:
        object_topic = topic
    wanted = {topic: ("--topic", (JOINT_STATE,))}
    if object_topic is not None:
        wanted.setdefault(object_topic, ("--object-topic", (JOINT_STATE, FLOAT64)))
    msgs, types = _messages(path, wanted)
    where = f"{_where(path)} topic {topic!r}"
    if len(msgs[topic]) < 2:
        raise BagError(
            f"{where}: {len(msgs[topic])} message{'' if len(msgs[topic]) == 1 else 's'}; "
            "expected at least 2 sensor_msgs/JointState messages"
        )
    suite = suites.of(task)
    joints = suite.arm_joints(task)
    arm = joints[0]
    js = joint_series(msgs[topic], arm, where, robot=str(task.robot.urdf or suite.source(task)))
    t_ns, q, qd = js["t"], js["q"], js["qd"]
    rel = (t_ns - t_ns[0]) / 1e9
    demos_from_arrays(
        {"t": rel, "q": q, **({"qd": qd} if qd is not None else {})}, task, where, row="message", joints=joints
    )
    if keep_idle:
        i0, i1 = 0, len(q) - 1
    else:
        span = idle_span(q, idle_threshold)
        if span is None:
            raise BagError(
                f"{where}: no arm joint moves more than {idle_threshold:g} rad from its first position "
                f"in {len(q)} messages ({rel[-1]:.3f} s); expected a recording in which the arm moves "
                "(or a smaller --idle-threshold, or --keep-idle)"
            )
        i0, i1 = span
    t_kept = (t_ns[i0 : i1 + 1] - t_ns[i0]) / 1e9
    samples = math.ceil(t_kept[-1] * rate - 1e-9) + 1
    if samples > MAX_SAMPLES:
        raise BagError(
            f"{where}: {t_kept[-1]:.1f} s at --rate {rate:g} Hz would be {samples} samples; expected "
            f"at most {MAX_SAMPLES} (a lower --rate)"
        )
    grid, qg, qdg = resample(t_kept, q[i0 : i1 + 1], None if qd is None else qd[i0 : i1 + 1], rate)
    arrays = {"t": grid, "q": qg, "qd": qdg}
    obj = None
    if object_topic is not None:
        owhere = f"{_where(path)} topic {object_topic!r}"
        if object_topic == topic and object_joint is None:
            raise BagError(
                f"{owhere}: the arm's topic as --object-topic; expected another topic, or "
                "--object-joint NAME for the object's joint in it"
            )
        os_ = object_series(msgs[object_topic], types[object_topic], object_joint, owhere)
        arrays["q_object"] = np.interp(grid, (os_["t"] - t_ns[i0]) / 1e9, os_["q"])
        obj = {
            "topic": object_topic,
            "joint": object_joint,
            "type": _type_name(types[object_topic]),
            "messages": len(os_["q"]),
            "clock": os_["clock"],
        }
    report = {
        "bag": str(path),
        "topic": topic,
        "messages": len(q),
        "clock": js["clock"],
        "duration_recorded": float(rel[-1]),
        "cut_start": float(rel[i0]),
        "cut_end": float(rel[-1] - rel[i1]),
        "idle_threshold": None if keep_idle else float(idle_threshold),
        "duration": float(grid[-1]),
        "rate": rate,
        "samples": len(grid),
        "joints": list(arm),
        "ignored": js["ignored"],
        "velocities": "recorded" if qd is not None else "finite differences",
        "object": obj,
    }
    demos = demos_from_arrays(arrays, task, where, {"source": str(path.resolve()), "bag": report}, joints=joints)
    return demos, report


def import_line(report: dict) -> str:
    """What an import gave, in one line (``planboot demo import`` and ``--init demo:BAG`` print it)."""
    r = report
    cut = (
        "idle kept (--keep-idle)"
        if r["idle_threshold"] is None
        else f"cut {r['cut_start']:.3f} s idle at the start and {r['cut_end']:.3f} s at the end "
        f"(threshold {r['idle_threshold']:g} rad)"
    )
    o = r["object"]
    obj = (
        "q_object: the task's start"
        if o is None
        else f"q_object from {o['topic']}{'[' + o['joint'] + ']' if o['joint'] else ''} ({o['messages']} messages)"
    )
    ignored = f"; ignored {', '.join(r['ignored'])}" if r["ignored"] else ""
    return (
        f"imported {r['samples']} samples at {r['rate']:g} Hz ({r['duration']:.3f} s) from {r['messages']} "
        f"messages of {r['topic']} ({r['duration_recorded']:.3f} s, {r['clock']}); {cut}; arm joints "
        f"{', '.join(r['joints'])}{ignored}; velocities {r['velocities']}; {obj}"
    )

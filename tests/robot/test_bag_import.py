"""ROS bags in (issue 19): ``planboot demo import`` and ``--init demo:BAG``.

Every bag is written here, with rosbags' own writers, from a known trajectory of the drawer task's
KUKA iiwa: idle at ``QA`` for ``IDLE_START`` s, a cosine blend to ``QB`` over ``MOVE`` s, idle for
``IDLE_END`` s; recorded at a jittery 100-200 Hz, the joints shuffled in every message and two
finger joints among them, header stamps 2 ms before the bag's receive times. The imported file must
give back that trajectory, on the task's control rate, with the idle periods cut.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from planboot import cli  # noqa: E402
from planboot.planning.demo_file import read_demo_file  # noqa: E402
from planboot.planning.model import arm_joints  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402

TASK = load_task("drawer")
ARM, LO, HI = arm_joints(TASK)
QA = np.array([0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0])  # the task's home
DQ = np.array([0.6, -0.3, 0.4, 0.5, -0.5, 0.3, 1.0])  # QB - QA, rad; the largest step 1 rad (joint 7)
QB = QA + DQ
IDLE_START, MOVE, IDLE_END = 0.5, 2.0, 0.7  # s
T0 = 1_700_000_000 * 10**9  # ns: the recording's first header stamp (an epoch time, as a robot's clock gives)
LATENCY = 2_000_000  # ns from a message's header stamp to the bag's receive time
FINGERS = ["finger_joint_1", "finger_joint_2"]
THRESHOLD = 1e-3  # rad, the default idle threshold
# how long after IDLE_START the blend first moves a joint more than THRESHOLD (joint 7's step of 1 rad)
TAU = MOVE / np.pi * np.arccos(1 - 2 * THRESHOLD / np.max(np.abs(DQ)))
DT_MAX = 0.01  # s, the largest recording step


def blend(t):
    """Positions (m, 7) and velocities of the known trajectory at times t (s from the first message)."""
    u = np.clip((np.asarray(t, dtype=float) - IDLE_START) / MOVE, 0.0, 1.0)[:, None]
    q = QA + DQ * (1 - np.cos(np.pi * u)) / 2
    qd = DQ * np.pi / (2 * MOVE) * np.sin(np.pi * u)
    return q, qd


def drawer(t):
    """The known object trajectory q_O (m): the drawer opens 0.15 m with the arm."""
    u = np.clip((np.asarray(t, dtype=float) - IDLE_START) / MOVE, 0.0, 1.0)
    return 0.15 * (1 - np.cos(np.pi * u)) / 2


def recording_times(seed=0, duration=IDLE_START + MOVE + IDLE_END):
    """Jittery message times, s from 0: steps uniform in 5..10 ms (100-200 Hz), up to ``duration``."""
    steps = np.random.default_rng(seed).uniform(0.005, DT_MAX, size=int(duration / 0.005) + 2)
    t = np.r_[0.0, np.cumsum(steps)]
    return t[t <= duration]


def joint_states(times, *, velocities=True, stamps=True, seed=1, edit=None):
    """JointState messages as dicts: the arm in a shuffled order plus the fingers, per message.
    ``edit(k, names, positions)`` may change message k (a fault)."""
    rng = np.random.default_rng(seed)
    q, qd = blend(times)
    out = []
    for k, t in enumerate(times):
        names = ARM + FINGERS
        pos = np.r_[q[k], 0.02, 0.02]
        vel = np.r_[qd[k], 0.0, 0.0]
        order = rng.permutation(len(names))
        names, pos, vel = [names[i] for i in order], pos[order], vel[order]
        if edit is not None:
            names, pos = edit(k, names, pos)
        ns = T0 + round(t * 1e9)
        out.append(
            {
                "stamp": ns if stamps else 0,
                "received": ns + LATENCY,
                "name": names,
                "position": pos,
                "velocity": vel if velocities else np.array([]),
            }
        )
    return out


def write_bag(path, kind, topics):
    """A bag at ``path`` of ``kind`` ("bag": ROS 1; "sqlite3", "mcap": ROS 2 directories; "bare-mcap":
    the MCAP storage file alone) with ``topics``: name -> (msgtype, messages as dicts). Returns its path."""
    ts = get_typestore(Stores.ROS1_NOETIC if kind == "bag" else Stores.ROS2_HUMBLE)
    T = ts.types

    def message(msgtype, m):
        if msgtype == "std_msgs/msg/Float64":
            return T[msgtype](data=float(m["data"]))
        stamp = T["builtin_interfaces/msg/Time"](sec=m["stamp"] // 10**9, nanosec=m["stamp"] % 10**9)
        hdr = T["std_msgs/msg/Header"]
        header = hdr(seq=0, stamp=stamp, frame_id="") if kind == "bag" else hdr(stamp=stamp, frame_id="")
        return T[msgtype](
            header=header,
            name=list(m["name"]),
            position=np.asarray(m["position"], dtype=float),
            velocity=np.asarray(m["velocity"], dtype=float),
            effort=np.array([], dtype=float),
        )

    rows = sorted(
        ((m["received"], topic, msgtype, m) for topic, (msgtype, msgs) in topics.items() for m in msgs),
        key=lambda r: r[0],
    )
    if kind == "bag":
        with Writer1(path) as w:
            conns = {t: w.add_connection(t, mt, typestore=ts) for t, (mt, _) in topics.items()}
            for ns, topic, mt, m in rows:
                w.write(conns[topic], ns, ts.serialize_ros1(message(mt, m), mt))
        return path
    plugin = StoragePlugin.SQLITE3 if kind == "sqlite3" else StoragePlugin.MCAP
    with Writer2(path, version=9, storage_plugin=plugin) as w:
        conns = {t: w.add_connection(t, mt, typestore=ts) for t, (mt, _) in topics.items()}
        for ns, topic, mt, m in rows:
            w.write(conns[topic], ns, ts.serialize_cdr(message(mt, m), mt))
    if kind == "bare-mcap":
        (f,) = path.glob("*.mcap")
        return f.rename(path.parent / f"{path.name}.mcap")
    return path


def drawer_topic(times_s):
    """The object's configuration as std_msgs/Float64 at 50 Hz, at the bag's receive time (no latency)."""
    return "std_msgs/msg/Float64", [{"received": T0 + round(t * 1e9), "data": drawer([t])[0]} for t in times_s]


def drawer_joint_topic(times_s):
    """The object as a JointState of two joints (the slide and a distractor), header-stamped."""
    return "sensor_msgs/msg/JointState", [
        {
            "stamp": T0 + round(t * 1e9),
            "received": T0 + round(t * 1e9) + LATENCY,
            "name": ["handle", "drawer_slide"],
            "position": np.array([-1.0, drawer([t])[0]]),
            "velocity": np.array([]),
        }
        for t in times_s
    ]


def run(capsys, *args):
    """``planboot ARGS`` in this process: (exit status, stdout, stderr)."""
    status = cli.main([str(a) for a in args])
    out = capsys.readouterr()
    return status, out.out, out.err


TIMES = recording_times()
OBJECT_TIMES = np.arange(0, IDLE_START + MOVE + IDLE_END + 1e-9, 0.02)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    """The known recording in every format (ROS 1, ROS 2 sqlite3 and MCAP directories, a bare .mcap);
    the ROS 1 bag carries the object as a JointState joint, the others as a Float64."""
    root = tmp_path_factory.mktemp("bags")
    arm = ("sensor_msgs/msg/JointState", joint_states(TIMES))
    out = {
        "bag": write_bag(
            root / "demo.bag", "bag", {"/joint_states": arm, "/drawer/joint_states": drawer_joint_topic(OBJECT_TIMES)}
        )
    }
    for kind in ("sqlite3", "mcap", "bare-mcap"):
        out[kind] = write_bag(
            root / f"demo_{kind}", kind, {"/joint_states": arm, "/drawer/position": drawer_topic(OBJECT_TIMES)}
        )
    return out


def object_args(kind):
    return (
        ["--object-topic", "/drawer/joint_states", "--object-joint", "drawer_slide"]
        if kind == "bag"
        else ["--object-topic", "/drawer/position"]
    )


def test_import_gives_back_the_known_trajectory_on_the_control_rate(bags, tmp_path, capsys):
    out = tmp_path / "demo.csv"
    status, stdout, err = run(capsys, "demo", "import", bags["sqlite3"], "--out", out, *object_args("sqlite3"))
    assert status == 0, err
    (d,) = read_demo_file(out, TASK)
    # the time step is the control period, from 0
    assert d.t[0] == 0.0 and np.allclose(np.diff(d.t), 1 / TASK.sim.control_hz, rtol=0, atol=1e-12)
    # the idle cut: the demo starts at the last message within THRESHOLD of QA, i.e. within one
    # recording step before the blend first moves a joint more than THRESHOLD (IDLE_START + TAU);
    # and ends at the first message within THRESHOLD of QB, within one step after MOVE - TAU later
    moved = TIMES[np.flatnonzero(TIMES > IDLE_START + TAU)[0]]
    start = TIMES[np.flatnonzero(TIMES < moved)[-1]]
    assert IDLE_START + TAU - DT_MAX <= start <= IDLE_START + TAU
    end = TIMES[np.flatnonzero(TIMES >= IDLE_START + MOVE - TAU)[0]]
    assert end - start <= d.t[-1] < end - start + 1 / TASK.sim.control_hz
    line = stdout.strip()
    assert len(line.splitlines()) == 1 and f"{len(d.t)} samples at 60 Hz" in line
    assert f"cut {start:.3f} s idle at the start and {TIMES[-1] - end:.3f} s at the end" in line
    assert "ignored finger_joint_1, finger_joint_2" in line and "velocities recorded" in line
    # positions: the known trajectory at the same instants (header stamps, not the 2 ms later receive
    # times: those would be off by up to 0.785 rad/s x 2 ms = 1.6e-3 rad). Linear interpolation of
    # steps <= 10 ms errs by at most h^2/8 max|q''| = 1.5e-5 rad; the last sample, held up to one
    # control step past the end, by at most THRESHOLD (the arm is that close to QB by then)
    q, qd = blend(start + d.t)
    err_q = np.abs(d.q - q).max(axis=1)
    assert err_q[:-1].max() < 1e-4 and err_q[-1] <= THRESHOLD
    # recorded velocities, resampled: within h^2/8 max|q'''| = 2.4e-5 rad/s but at the held end
    assert np.abs(d.qd - qd)[:-1].max() < 1e-4
    # the object, a Float64 at 50 Hz: interpolation errs by at most (20 ms)^2/8 x 0.185 m/s^2 = 1e-5 m
    assert np.abs(d.object_q - drawer(start + d.t)).max() < 1e-4
    assert d.object_q[-1] > 0.149  # the drawer was opened


def test_every_bag_format_gives_the_same_file(bags, tmp_path, capsys):
    files = {}
    for kind, bag in bags.items():
        out = tmp_path / f"{kind}.csv"
        status, _, err = run(capsys, "demo", "import", bag, "--out", out, *object_args(kind))
        assert status == 0, (kind, err)
        files[kind] = out.read_bytes()
    assert len(files) == 4 and len(set(files.values())) == 1, {k: len(v) for k, v in files.items()}
    # and NPZ holds the same numbers
    status, _, err = run(capsys, "demo", "import", bags["mcap"], "--out", tmp_path / "d.npz", *object_args("mcap"))
    assert status == 0, err
    (a,), (b,) = read_demo_file(tmp_path / "sqlite3.csv", TASK), read_demo_file(tmp_path / "d.npz", TASK)
    for k in ("t", "q", "qd", "object_q"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k


def test_without_velocities_or_stamps_receive_times_and_finite_differences(tmp_path, capsys):
    """No velocities and zero header stamps: the receive times (here the true times + 2 ms) and
    np.gradient; --keep-idle keeps the whole recording, --rate 100 resamples at 100 Hz."""
    bag = write_bag(
        tmp_path / "plain",
        "bare-mcap",
        {"/joint_states": ("sensor_msgs/msg/JointState", joint_states(TIMES, velocities=False, stamps=False))},
    )
    out = tmp_path / "plain.csv"
    status, stdout, err = run(capsys, "demo", "import", bag, "--out", out, "--keep-idle", "--rate", "100")
    assert status == 0, err
    assert "receive time" in stdout and "velocities finite differences" in stdout and "idle kept" in stdout
    (d,) = read_demo_file(out, TASK)
    assert np.allclose(np.diff(d.t), 0.01, rtol=0, atol=1e-12)
    assert TIMES[-1] <= d.t[-1] < TIMES[-1] + 0.01  # the whole recording, to the grid's step
    q, qd = blend(d.t)  # receive times start 2 ms late, all of them: the same instants from 0
    assert np.abs(d.q - q).max() < 1e-4
    assert np.allclose(d.q[0], QA, atol=0) and np.abs(d.q[-1] - QB).max() < 1e-9
    # np.gradient on a 10 ms grid (second order): h^2/6 max|q'''| = 3e-5 rad/s, plus the interpolation
    # error's 1.5e-5 rad over a step (up to 1.5e-3 rad/s; 6.6e-4 measured), but at the blend's two ends,
    # where q'' jumps by 1.23 rad/s^2 and a central difference errs by h |jump q''| / 4 = 3.1e-3 rad/s
    err_qd = np.abs(d.qd - qd).max(axis=1)
    smooth = (np.abs(d.t - IDLE_START) > 0.011) & (np.abs(d.t - IDLE_START - MOVE) > 0.011)
    assert err_qd[smooth].max() < 1e-3 and err_qd.max() < 4e-3
    assert err_qd[0] < 1e-12 and err_qd[-1] < 1e-12  # idle at both ends: differences of equal positions
    assert np.all(d.object_q == TASK.object.start)  # no object topic: the task's start


def test_object_joint_in_the_arm_topic(tmp_path, capsys):
    """--object-joint without --object-topic: the object's joint among the arm's (as a simulator or a
    robot with an instrumented drawer publishes it); q_O = seconds since the first message, exactly."""

    def with_slide(k, names, pos):
        return [*names, "drawer_slide"], np.r_[pos, k * 0.01]

    bag = _small(tmp_path, "sqlite3", edit=with_slide)
    out = tmp_path / "d.npz"
    status, stdout, err = run(
        capsys, "demo", "import", bag, "--out", out, "--object-joint", "drawer_slide", "--keep-idle", "--rate", "50"
    )
    assert status == 0, err
    assert "ignored drawer_slide, finger_joint_1, finger_joint_2" in stdout
    assert "q_object from /joint_states[drawer_slide] (12 messages)" in stdout
    (d,) = read_demo_file(out, TASK)
    assert np.allclose(np.diff(d.t), 0.02, rtol=0, atol=1e-12) and len(d.t) == 7  # 0.11 s: 0 .. 0.12 at 50 Hz
    # the slide moved 0.01 per 10 ms message: q_O(t) = t, held after the last message (0.11 s)
    np.testing.assert_allclose(d.object_q, np.minimum(d.t, 0.11), atol=1e-9)


def _small(tmp_path, kind="bag", edit=None, n=12, topics=None):
    """A short moving recording (n messages at 100 Hz), with ``edit`` applied to its messages."""
    times = IDLE_START + np.arange(n) * 0.01 + 0.2  # in the middle of the blend: the arm moves
    msgs = joint_states(times, edit=edit)
    name = "small.bag" if kind == "bag" else "small"
    return write_bag(tmp_path / name, kind, {"/joint_states": ("sensor_msgs/msg/JointState", msgs), **(topics or {})})


def _drop_joint_4(k, names, pos):
    keep = [i for i, n in enumerate(names) if n != "lbr_iiwa_joint_4"]
    return [names[i] for i in keep], pos[keep]


def _nan_in_joint_3(k, names, pos):
    if k == 7:
        pos = pos.copy()
        pos[names.index("lbr_iiwa_joint_3")] = np.nan
    return names, pos


def _beyond_limit(k, names, pos):
    if k == 3:
        pos = pos.copy()
        pos[names.index("lbr_iiwa_joint_2")] = 2.5  # the limit is 2.0944
    return names, pos


def _no_positions(k, names, pos):
    return names, (pos[:0] if k == 4 else pos)


def _idle(k, names, pos):
    return names, np.where(np.isin(names, ARM), 0.3, pos)


def _bad_bags(tmp_path):
    """(bag, extra args, words the one line must hold) for each fault."""

    def shuffled_stamps():
        msgs = joint_states(IDLE_START + 0.2 + np.arange(12) * 0.01)
        msgs[5]["stamp"], msgs[6]["stamp"] = msgs[6]["stamp"], msgs[5]["stamp"]
        return write_bag(tmp_path / "stamps", "sqlite3", {"/joint_states": ("sensor_msgs/msg/JointState", msgs)})

    def damaged(kind, frac=None, flip=False):
        """A bag of the known recording with its storage file cut to ``frac`` or 200 bytes flipped mid-file."""
        bag = write_bag(
            tmp_path / f"damaged_{kind}{'.bag' if kind == 'bag' else ''}",
            kind,
            {"/joint_states": ("sensor_msgs/msg/JointState", joint_states(TIMES))},
        )
        f = bag if bag.is_file() else next(p for p in bag.iterdir() if p.suffix in (".db3", ".mcap"))
        data = bytearray(f.read_bytes())
        if flip:
            mid = len(data) // 2
            data[mid : mid + 200] = bytes(b ^ 0x5A for b in data[mid : mid + 200])
        f.write_bytes(bytes(data[: int(len(data) * frac)] if frac else data))
        return bag

    good = _small(
        tmp_path,
        topics={"/drawer/position": drawer_topic([0.0, 0.1]), "/drawer/joint_states": drawer_joint_topic([0.0, 0.1])},
    )
    (tmp_path / "notes.bag").write_text("recorded on Tuesday\n")
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "d.txt").write_text("t,q0\n")
    s5, s6 = T0 + round((IDLE_START + 0.2 + 0.05) * 1e9), T0 + round((IDLE_START + 0.2 + 0.06) * 1e9)
    return {
        "missing topic": (
            good,
            ["--topic", "/joint_state"],
            [
                "no topic '/joint_state' (--topic)",
                "/joint_states (sensor_msgs/JointState)",
                "/drawer/position (std_msgs/Float64)",
            ],
        ),
        "wrong type": (
            good,
            ["--topic", "/drawer/position"],
            ["'/drawer/position' (--topic) holds std_msgs/Float64", "expected sensor_msgs/JointState"],
        ),
        "missing object topic": (
            good,
            ["--object-topic", "/drawer"],
            ["no topic '/drawer' (--object-topic)", "/drawer/position"],
        ),
        "missing object joint": (
            good,
            ["--object-topic", "/drawer/joint_states", "--object-joint", "lid"],
            [
                "'/drawer/joint_states', message 0",
                "no position of joint 'lid' (--object-joint)",
                "handle, drawer_slide",
            ],
        ),
        "which object joint": (
            good,
            ["--object-topic", "/drawer/joint_states"],
            ["message 0: 2 positions (joints handle, drawer_slide)", "--object-joint NAME"],
        ),
        "missing joint": (
            _small(tmp_path / "j", "mcap", edit=_drop_joint_4),
            [],
            ["message 0", "no joint lbr_iiwa_joint_4", "lbr_iiwa_joint_1", "finger_joint_1"],
        ),
        "non-monotonic": (
            shuffled_stamps(),
            [],
            [
                "header.stamp of message 6",
                f"{s5 // 10**9}.{s5 % 10**9:09d} after {s6 // 10**9}.{s6 % 10**9:09d}",
                "strictly increasing",
            ],
        ),
        "nan": (
            _small(tmp_path / "n", edit=_nan_in_joint_3),
            [],
            ["q of message 7, joint 2 (lbr_iiwa_joint_3) is nan", "finite"],
        ),
        "limits": (
            _small(tmp_path / "l", edit=_beyond_limit),
            [],
            ["message 3, joint 1 (lbr_iiwa_joint_2) = 2.5", "outside its limits"],
        ),
        "names without positions": (
            _small(tmp_path / "p", "bare-mcap", edit=_no_positions),
            [],
            ["message 4: 9 joint names and 0 positions", "one position per name"],
        ),
        "one message": (_small(tmp_path / "o", n=1), [], ["1 message", "at least 2"]),
        "never moves": (
            _small(tmp_path / "i", edit=_idle),
            [],
            ["no arm joint moves more than 0.001 rad", "--keep-idle"],
        ),
        "cut ROS 1 bag": (
            damaged("bag", frac=0.9),
            [],
            ["not a readable ROS bag", "Bag index looks damaged", "rosbag reindex"],
        ),
        "cut sqlite3 file": (damaged("sqlite3", frac=0.99), [], ["not a readable ROS bag", "malformed"]),
        "damaged message": (
            damaged("mcap", flip=True),
            [],
            ["of topic '/joint_states' is not a readable sensor_msgs/JointState", "intact bag"],
        ),
        "not a bag": (tmp_path / "notes.bag", [], ["notes.bag", "not a readable ROS bag", "ROS 1 .bag"]),
        "no metadata": (tmp_path / "empty_dir", [], ["empty_dir", "without metadata.yaml"]),
        "not a bag name": (tmp_path / "d.txt", [], ["d.txt", "not a ROS bag", ".mcap"]),
        "no such bag": (tmp_path / "none.bag", [], ["none.bag", "not found"]),
    }


@pytest.fixture(scope="module")
def bad_bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad")
    for d in ("j", "n", "l", "p", "o", "i"):
        (root / d).mkdir()
    faults = _bad_bags(root)
    assert tuple(faults) == FAULTS  # every fault made is tested
    return faults


FAULTS = (
    "missing topic",
    "wrong type",
    "missing object topic",
    "missing object joint",
    "which object joint",
    "missing joint",
    "non-monotonic",
    "nan",
    "limits",
    "names without positions",
    "one message",
    "never moves",
    "cut ROS 1 bag",
    "cut sqlite3 file",
    "damaged message",
    "not a bag",
    "no metadata",
    "not a bag name",
    "no such bag",
)


@pytest.mark.parametrize("fault", FAULTS)
def test_a_bad_bag_is_one_line_exit_2_and_no_file(bad_bags, tmp_path, capsys, fault):
    bag, extra, words = bad_bags[fault]
    out = tmp_path / "demo.csv"
    status, stdout, err = run(capsys, "demo", "import", bag, "--out", out, *extra)
    assert status == 2 and "Traceback" not in err
    line = err.strip()
    assert len(line.splitlines()) == 1 and line.startswith("planboot: error: bag "), line
    for w in words:
        assert w in line, line
    assert not out.exists() and list(tmp_path.iterdir()) == []  # nothing written, not even a temporary file


@pytest.mark.parametrize(
    "args, words",
    [
        (["--out", "demo.txt"], ["--out", "demo.txt", ".csv or .npz"]),
        (["--out", "d.csv", "--rate", "0"], ["--rate", "'0'", "> 0"]),
        (["--out", "d.csv", "--rate", "nan"], ["--rate", "'nan'"]),
        (["--out", "d.csv", "--idle-threshold", "-1"], ["--idle-threshold", "'-1'", ">= 0"]),
        (["--out", "d.csv", "--task", "no-such-task"], ["no-such-task"]),
        ([], ["--out"]),
    ],
)
def test_bad_options_are_one_line_exit_2(bad_bags, tmp_path, capsys, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_:  # argparse's refusals exit; the rest return 2
        raise SystemExit(cli.main(["demo", "import", str(bad_bags["missing topic"][0]), *args]))
    err = capsys.readouterr().err.strip()
    assert exit_.value.code == 2 and len(err.splitlines()) == 1 and "Traceback" not in err
    for w in words:
        assert w in err, err
    assert list(tmp_path.iterdir()) == []


def test_init_demo_bag_runs_the_recorded_arm_and_resumes(tmp_path, capsys):
    """--init demo:BAG with a ROS 2 bag directory: imported with the defaults (the numbers planboot
    demo import writes), run; the same command resumes; another recording at the same path is
    another configuration (the directory's files are hashed)."""
    import shutil

    from planboot.planning.demo import DemoSet

    arm = ("sensor_msgs/msg/JointState", joint_states(TIMES))
    bag = write_bag(tmp_path / "bag", "mcap", {"/joint_states": arm})
    out = tmp_path / "run"
    args = [
        "run",
        "drawer",
        "--init",
        f"demo:{bag}",
        "--seeds",
        "1",
        "--iterations",
        "1",
        "--rollouts",
        "2",
        "--workers",
        "1",
        "--out",
        out,
    ]
    status, stdout, err = run(capsys, *args)
    assert status == 0, err
    # the recorded arm plans nothing: its one set of demonstrations is the import
    assert sorted(p.name for p in out.iterdir() if p.name.startswith("demos")) == ["demos_recorded"]
    assert "imported 117 samples at 60 Hz" in stdout  # the import's line, in the run's log
    ds = DemoSet.load(out / "demos_recorded")
    assert ds.report["source"] == str(bag.resolve()) and ds.demos[0].report["bag"]["topic"] == "/joint_states"
    status, _, err = run(capsys, "demo", "import", bag, "--out", tmp_path / "d.csv")
    assert status == 0, err
    (d,) = read_demo_file(tmp_path / "d.csv", TASK)
    assert np.array_equal(ds.demos[0].q, d.q) and np.array_equal(ds.demos[0].t, d.t)
    assert np.array_equal(ds.demos[0].qd, d.qd)
    rows = (out / "results.csv").read_text().splitlines()[1:]
    assert [r.split(",")[:4] for r in rows] == [["drawer", "demo", "0", "0"], ["drawer", "demo", "0", "1"]]
    status, stdout, err = run(capsys, *args)  # the same command: resumed, nothing rerun
    assert status == 0 and f"resuming {out}" in stdout, err
    assert (out / "results.csv").read_text().splitlines()[1:] == rows
    shutil.rmtree(bag)  # another recording (other jitter) where the bag was
    write_bag(bag, "mcap", {"/joint_states": ("sensor_msgs/msg/JointState", joint_states(recording_times(seed=5)))})
    status, stdout, err = run(capsys, *args)
    assert status == 2 and len(err.strip().splitlines()) == 1 and "demo_file_sha256" in err, err

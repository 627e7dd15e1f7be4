"""Fail fast, wait long: a robot address where nothing answers is one line after the handshake's
attempts (seconds, not the episode's retries), a robot that answers the handshake and is then slow
gets the episode's retries; the stand-in's actuation latency shifts what the motors do by its steps,
and its real-time pacing makes every control step wait for 1/control_hz on the clock it is given."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

zmq = pytest.importorskip("zmq")

from planboot.robot.interface import Command, HardwareEffects, RobotError, StandInRobot, robot_info  # noqa: E402
from planboot.robot.network import RemoteRobot, _pack, _unpack, address_options, check_reachable  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402


@pytest.fixture(scope="module")
def task():
    return load_task("drawer")


def dead_endpoint() -> str:
    """A local TCP port where nothing listens (bound for a free number, then closed)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"


def cli(*args):
    return subprocess.run([sys.executable, "-m", "planboot.cli", *args], capture_output=True, text=True)


# ------------------------------------------------------------------------------------------------
# the two timeouts
# ------------------------------------------------------------------------------------------------


def test_the_handshake_has_its_own_options_and_short_defaults():
    o = address_options("tcp://h:1")
    assert (o["timeout"], o["retries"], o["handshake"], o["handshake_retries"]) == (60.0, 5, 5.0, 1)
    o = address_options("tcp://h:1?handshake=0.5&handshake_retries=3&timeout=9")
    assert (o["endpoint"], o["timeout"], o["retries"], o["handshake"], o["handshake_retries"]) == (
        "tcp://h:1",
        9.0,
        5,
        0.5,
        3,
    )


@pytest.mark.parametrize("query", ["handshake=0", "handshake=x", "handshake_retries=-1", "handshake_retries=1.5"])
def test_bad_handshake_options_name_the_option(query):
    from planboot.errors import PlanbootError

    with pytest.raises(PlanbootError, match=r"^--robot: got .*; expected tcp://HOST:PORT .*handshake=SECONDS"):
        address_options(f"tcp://h:1?{query}")


@pytest.mark.parametrize("retries", [0, 1, 3])
def test_nothing_at_the_address_is_one_line_after_the_handshakes_attempts(retries):
    endpoint = dead_endpoint()
    remote = RemoteRobot(f"{endpoint}?handshake=0.2&handshake_retries={retries}&timeout=60&retries=5")
    try:
        with pytest.raises(RobotError) as e:
            remote.info()
        assert remote.handshake_attempts == retries + 1
        assert remote.reconnects == 0  # no request was sent: the episode's 6 x 60 s never started
        assert str(e.value) == (
            f"robot {endpoint}: no answer to the connection handshake after {retries + 1} attempts of 0.2 s "
            "each; check that planboot robot-server is running on that host and port (its --host and --port) "
            "and that this machine reaches it (the address, a firewall)"
        )
        assert "\n" not in str(e.value)
    finally:
        remote.close()


class StubServer:
    """A ROUTER socket in a thread that answers ``info`` at once and ignores every ``execute``
    attempt below ``answer_at`` (a robot that is there but slow); ``seen``: (op, attempt) of each
    request. With ``mute``, it answers nothing (a server busy with another client's episode)."""

    def __init__(self, info, n_joints: int, answer_at: int = 0, mute: bool = False):
        self.ctx = zmq.Context()
        self.sock = self.ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        self.endpoint = f"tcp://127.0.0.1:{self.sock.bind_to_random_port('tcp://127.0.0.1')}"
        self.info, self.d, self.answer_at, self.mute = info, n_joints, answer_at, mute
        self.seen: list[tuple[str, int]] = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.loop, daemon=True)
        self.thread.start()

    def loop(self):
        while not self.stop.is_set():
            if self.mute or not self.sock.poll(20):
                self.stop.wait(0.02)
                continue
            ident, _, *body = self.sock.recv_multipart()
            header, arrays = _unpack(body)
            self.seen.append((header["op"], header["attempt"]))
            if header["op"] == "info":
                reply = _pack({"ok": True, "info": self.info.to_dict()}, {})
            elif header["attempt"] < self.answer_at:
                continue
            else:
                n = len(arrays["velocities"])
                meta = {"ok": True, "n_valid": n, "fault": None, "left_rest": None, "success": None, "seconds": 0.0}
                q = np.zeros((n + 1, self.d))
                reply = _pack(meta, {"q_robot": q, "q_object": np.zeros(n + 1), "actions": arrays["velocities"]})
            self.sock.send_multipart([ident, b"", *reply])

    def close(self):
        self.stop.set()
        self.thread.join(5)
        self.sock.close(linger=0)
        self.ctx.term()


def test_a_robot_that_answers_the_handshake_and_is_then_slow_gets_the_episodes_retries(task):
    """Handshake: one attempt allowed. The episode's reply comes only to its 4th attempt: the
    request's own retries (up to 10) carry it, on the same handshake."""
    d = len(task.robot.home)
    stub = StubServer(robot_info(task), d, answer_at=3)
    remote = RemoteRobot(f"{stub.endpoint}?handshake=0.2&handshake_retries=0&timeout=0.2&retries=10")
    try:
        assert remote.info().task == "drawer"
        v = np.full((5, d), 0.1)
        ep = remote.execute(Command(v))
        assert np.array_equal(ep.actions, v)
        assert remote.handshake_attempts == 1
        executes = [a for op, a in stub.seen if op == "execute"]
        assert executes[:4] == [0, 1, 2, 3] and remote.reconnects >= 3
    finally:
        remote.close()
        stub.close()


def test_a_busy_server_passes_the_handshake(task):
    """The handshake is ZeroMQ's own (the server's I/O thread answers it): a server whose robot is
    running another client's episode, answering nothing, is reached in one attempt."""
    stub = StubServer(robot_info(task), len(task.robot.home), mute=True)
    try:
        check_reachable(f"{stub.endpoint}?handshake=0.2&handshake_retries=0")
        remote = RemoteRobot(f"{stub.endpoint}?handshake=0.2&handshake_retries=0")
        remote.connect()
        remote.connect()  # once connected, a no-op
        assert remote.handshake_attempts == 1
        remote.close()
    finally:
        stub.close()


def test_planboot_run_at_a_dead_address_is_one_line_and_writes_nothing(tmp_path):
    endpoint = dead_endpoint()
    out = tmp_path / "run"
    r = cli("run", "drawer", "--robot", f"{endpoint}?handshake=0.2&handshake_retries=1", "--out", str(out))
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith(
        f"planboot: error: robot {endpoint}: no answer to the connection handshake after 2 attempts of 0.2 s each;"
    )
    assert r.stdout == "" and not out.exists()  # nothing planned or written


# ------------------------------------------------------------------------------------------------
# the stand-in's actuation latency and pacing
# ------------------------------------------------------------------------------------------------


def open_loop(task):
    """Open-loop velocities (N, d): a smooth swing of every joint, at rest at t = 0."""
    t = np.arange(task.n_steps) * task.control_dt
    return 0.3 * np.sin(2.0 * t)[:, None] * np.ones(len(task.robot.home))


@pytest.mark.parametrize("k", [1, 4])
def test_latency_shifts_the_executed_joint_trajectory_by_its_steps(task, k):
    """With latency k the motors get 0 for k steps, then the commands of k = 0, k steps late (the
    last k never): the applied velocities exactly, the joint trajectory to the few 1e-5 rad the
    arm sags while its motors hold still."""
    v = open_loop(task)
    n = len(v)
    now, late = StandInRobot(task), StandInRobot(task, effects=HardwareEffects(latency_steps=k))
    try:
        a, b = now.execute(Command(v)), late.execute(Command(v))
    finally:
        now.close()
        late.close()
    assert np.array_equal(b.actions[:k], np.zeros((k, v.shape[1])))
    assert np.array_equal(b.actions[k:], a.actions[: n - k])
    assert np.abs(b.q_robot[: k + 1] - a.q_robot[0]).max() < 1e-4  # held at the start
    shifted = np.abs(b.q_robot[k:] - a.q_robot[: n + 1 - k]).max()
    unshifted = np.abs(b.q_robot - a.q_robot).max()
    assert shifted < 1e-4 and unshifted > 1e-3
    assert np.abs(b.q_robot[-1] - a.q_robot[n - k]).max() < 1e-4  # the last k commands were never applied


class FakeClock:
    """A clock that moves only when slept on; ``sleeps``: every sleep asked for."""

    def __init__(self):
        self.now = 100.0
        self.sleeps: list[float] = []

    def clock(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s


@pytest.mark.parametrize("real_time", [False, True])
def test_real_time_paces_every_control_step_and_changes_no_number(real_time):
    task = load_task("drawer", ["horizon=0.5"])
    v = open_loop(task)
    fake = FakeClock()
    effects = HardwareEffects(reset_seconds=2.0, real_time=real_time)
    paced = StandInRobot(task, effects=effects, clock=fake.clock, sleep=fake.sleep)
    plain = StandInRobot(task)
    try:
        a, b = paced.execute(Command(v)), plain.execute(Command(v))
    finally:
        paced.close()
        plain.close()
    n, dt = task.n_steps, task.control_dt
    assert n == 30
    expected = [2.0] + [pytest.approx(dt, abs=1e-12)] * (n if real_time else 0)
    assert fake.sleeps == expected  # the reset, then one wait per control step (the steps took no clock time)
    assert a.seconds == pytest.approx(2.0 + (n * dt if real_time else 0.0), abs=1e-9)
    assert np.array_equal(a.q_robot, b.q_robot) and np.array_equal(a.q_object, b.q_object)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--latency-steps", "-1"], "--latency-steps: got -1; expected a whole number in 0..1000"),
        (["--latency-steps", "two"], "--latency-steps: got 'two'; expected a whole number in 0..1000"),
        (["--latency-steps", "300"], "--latency-steps: got 300; expected fewer than the task's 300 control steps"),
    ],
)
def test_bad_latency_steps_are_one_line(args, message):
    r = cli("robot-server", "drawer", "--port", "0", *args)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and message in r.stderr, r.stderr
    assert r.stdout == ""


def test_the_server_reports_its_latency_and_pacing():
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "robot-server",
            "drawer",
            "--port",
            "0",
            "--latency-steps",
            "3",
            "--real-time",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
    assert "real time (each control step at least 1/control_hz), actuation latency 3 steps; Ctrl-C stops" in line

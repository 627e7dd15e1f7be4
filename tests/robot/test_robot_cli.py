"""planboot robot-server and planboot run --robot, end to end in separate processes: learning through
the network gives the rows of learning through the in-process interface, a server killed mid-run
and restarted costs retries but no numbers, and the run directory says where it ran; the same for
a feedback policy (the microwave's MLP, planner -> BC -> DAPG), which the server runs itself."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest

pytest.importorskip("zmq")

RUN = ["--init", "planner,random", "--seeds", "1", "--iterations", "2", "--rollouts", "3"]


def cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "planboot.cli", *args], capture_output=True, text=True, **kw)


def start_server(*args, task: str = "drawer") -> tuple[subprocess.Popen, str]:
    """A robot-server on a free port; returns it and its endpoint (from its first line)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "planboot.cli", "robot-server", task, "--port", "0", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stdout.readline()
    assert line.startswith(f"robot-server: serving {task} (bullet) on tcp://127.0.0.1:"), line + proc.stderr.read()
    return proc, line.split(" on ")[1].split(";")[0]


def serve_again(port: str, task: str = "drawer") -> subprocess.Popen:
    """A robot-server on the port of one just killed, once it serves there (its first line; a server
    that found the port not yet free exits, and is started again)."""
    errors = []
    for _ in range(20):
        proc = subprocess.Popen(
            [sys.executable, "-m", "planboot.cli", "robot-server", task, "--port", port],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        if proc.stdout.readline().startswith(f"robot-server: serving {task}"):
            return proc
        errors.append(proc.communicate(timeout=20)[1])
    raise AssertionError("no robot-server could serve on port " + port + ":\n" + "".join(errors))


def stop(proc: subprocess.Popen) -> str:
    proc.send_signal(signal.SIGTERM)
    out, _ = proc.communicate(timeout=20)
    return out


def rows(run_dir) -> list[dict]:
    with open(os.path.join(run_dir, "results.csv")) as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """The same experiment through the interface without a network (--robot sim)."""
    out = tmp_path_factory.mktemp("sim") / "run"
    r = cli("run", "drawer", *RUN, "--robot", "sim", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def test_learning_through_a_robot_server_gives_the_in_process_rows(tmp_path, in_process):
    """Two workers' episodes interleaved on one robot-server give the rows of one worker without a
    network: the stand-in's episodes do not depend on what it ran before."""
    server, endpoint = start_server("--latency", "0.002")
    try:
        out = tmp_path / "run"
        r = cli("run", "drawer", *RUN, "--robot", endpoint, "--workers", "2", "--out", str(out))
        assert r.returncode == 0, r.stderr
    finally:
        log = stop(server)
    got, want = rows(out), rows(in_process)
    key = lambda r: (r["init"], r["iteration"])  # noqa: E731 (the two workers' rows interleave)
    assert sorted(got, key=key) == sorted(want, key=key) and len(got) == 6
    by = {key(r): r for r in got}
    assert float(by[("planner", "2")]["normalized_return"]) > 0.6  # the planner's DMP opened the drawer
    config = json.loads((out / "config.json").read_text())
    assert config["experiment"]["robot"] == endpoint
    sent = 0
    for arm in ("planner", "random"):
        updates = [json.loads(x) for x in (out / "updates" / f"{arm}_seed0.jsonl").read_text().splitlines()]
        # up to each update: R_idle, evaluation 0 and 3 rollouts; then evaluation 1 and 3 rollouts
        assert [u["robot_episodes"] + u["robot_refused"] for u in updates] == [5, 4]
        assert all(u["robot_wall_seconds"] >= u["robot_seconds"] for u in updates)
        sent += sum(u["robot_episodes"] for u in updates)
    served = int(log.split("stopped after ")[1].split()[0])
    assert sent < served <= sent + 2  # and each arm's last evaluation, unless the safety check refused it
    # resuming the directory without --robot would mix simulated rows into robot ones: refused
    r = cli("run", "drawer", *RUN, "--out", str(out))
    assert r.returncode == 2 and "different configuration (robot:" in r.stderr


def test_a_server_killed_mid_run_costs_retries_not_numbers(tmp_path, in_process):
    server, endpoint = start_server("--reset-time", "0.3")
    port = endpoint.rsplit(":", 1)[1]
    out = tmp_path / "run"
    client = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "run",
            "drawer",
            *RUN,
            "--robot",
            f"{endpoint}?timeout=1&retries=30",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # after planning, R_idle has run: the line is printed before its reply is sent, so the kill
        # loses that reply or the next episode's request (the client has episodes left either way)
        assert "1 episode served" in server.stdout.readline()
        server.kill()
        server.wait()
        server = serve_again(port)
        _, err = client.communicate(timeout=240)
    finally:
        if client.poll() is None:
            client.kill()
        stop(server)
    assert client.returncode == 0, err
    assert "reconnecting and sending it again" in err  # the dropped episode was retried
    assert rows(out) == rows(in_process)


def test_bad_robot_options_are_one_line(tmp_path):
    r = cli("run", "drawer", "--robot", "tcp://127.0.0.1", "--out", str(tmp_path / "x"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "--robot: got 'tcp://127.0.0.1'" in r.stderr
    r = cli("robot-server", "drawer", "--drop", "1.5")
    assert r.returncode == 2 and "--drop: got '1.5'; expected a number >= 0 and <= 0.9" in r.stderr
    assert not (tmp_path / "x").exists()


def test_a_run_killed_mid_run_resumes_to_the_same_rows(tmp_path, in_process):
    server, endpoint = start_server("--reset-time", "0.2")
    out = tmp_path / "run"
    args = [sys.executable, "-m", "planboot.cli", "run", "drawer", *RUN, "--robot", endpoint, "--out", str(out)]
    try:
        client = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        # the first row is stored (after its checkpoint): kill the run in the update that follows it
        # (3 episodes of at least 0.2 s reset each)
        while client.poll() is None and not ((out / "results.csv").exists() and rows(out)):
            time.sleep(0.05)  # polling the run directory, not waiting for time to pass
        assert client.poll() is None, client.stderr.read()
        client.kill()
        client.wait()
        stored = rows(out)
        assert 1 <= len(stored) < 6
        r = subprocess.run(args, capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stderr
    finally:
        stop(server)
    assert rows(out) == rows(in_process)


# ------------------------------------------------------------------------------------------------
# a feedback policy: the server runs the exported MLP in its own control loop
# ------------------------------------------------------------------------------------------------

MLP_RUN = ["--init", "planner", "--seeds", "1", "--iterations", "2", "--rollouts", "2"]


@pytest.fixture(scope="module")
def mlp_in_process(tmp_path_factory):
    """The microwave's DAPG arm through the interface without a network (--robot sim)."""
    pytest.importorskip("onnxruntime")
    pytest.importorskip("onnxscript")
    out = tmp_path_factory.mktemp("mlp_sim") / "run"
    r = cli("run", "microwave", *MLP_RUN, "--robot", "sim", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.slow
def test_an_mlp_learning_through_a_robot_server_gives_the_in_process_rows(tmp_path, mlp_in_process):
    server, endpoint = start_server(task="microwave")
    try:
        out = tmp_path / "run"
        r = cli("run", "microwave", *MLP_RUN, "--robot", endpoint, "--out", str(out))
        assert r.returncode == 0, r.stderr
    finally:
        log = stop(server)
    got = rows(out)
    assert got == rows(mlp_in_process) and len(got) == 3
    updates = [json.loads(x) for x in (out / "updates" / "planner_seed0.jsonl").read_text().splitlines()]
    # R_idle, evaluation 0 and 2 rollouts; then evaluation 1 and 2 rollouts (the demos were planned
    # and executed in simulation): a feedback policy's episodes are never refused
    assert [(u["robot_episodes"], u["robot_refused"]) for u in updates] == [(4, 0), (3, 0)]
    assert int(log.split("stopped after ")[1].split()[0]) == 4 + 3 + 1  # and the last evaluation


@pytest.mark.slow
def test_an_mlp_server_killed_mid_iteration_costs_retries_not_rows(tmp_path, mlp_in_process):
    server, endpoint = start_server("--reset-time", "0.3", task="microwave")
    port = endpoint.rsplit(":", 1)[1]
    out = tmp_path / "run"
    args = [sys.executable, "-m", "planboot.cli", "run", "microwave", *MLP_RUN]
    client = subprocess.Popen(
        [*args, "--robot", f"{endpoint}?timeout=3&retries=30", "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        # row 0 is stored after evaluation 0, whose policy the server holds; kill it in the update that
        # follows (2 rollouts of at least 0.3 s reset each): the restarted one must be sent it again
        while client.poll() is None and not ((out / "results.csv").exists() and rows(out)):
            time.sleep(0.05)  # polling the run directory, not waiting for time to pass
        assert client.poll() is None, client.stderr.read()
        server.kill()
        server.wait()
        server = serve_again(port, task="microwave")
        _, err = client.communicate(timeout=240)
    finally:
        if client.poll() is None:
            client.kill()
        stop(server)
    assert client.returncode == 0, err
    assert "reconnecting and sending it again" in err
    assert rows(out) == rows(mlp_in_process)

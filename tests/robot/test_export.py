"""planboot export: a run's planner demo or stored policy as a JointTrajectory (ROS 1 bag, ROS 2 MCAP
bag, CSV, JSON), read back with rosbags / csv / json and compared with the episode the run scored;
the limit checks; the DMP's parameters beside it and the docs' plain-Python reference rollout."""

from __future__ import annotations

import ast
import csv
import dataclasses
import json
import math
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planboot.cli import main
from planboot.experiments.export import export_run
from planboot.experiments.render import stored_episode
from planboot.experiments.store import RunStore
from planboot.planning.model import arm_joints
from planboot.policies.dmp import DMP
from planboot.robot import export as ex
from planboot.robot.safety import SafetyLimits, SafetyViolation
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import task_from_dict

DOCS = Path(__file__).resolve().parents[2] / "docs" / "export.md"
ROS1_JOINT_TRAJECTORY_MD5 = "65b4f94a94d1ed67169da35a02f33d3f"  # trajectory_msgs/JointTrajectory in ROS 1


def cli(capsys, *args) -> tuple[int, str, str]:
    try:
        rc = main(["export", *map(str, args)])
    except SystemExit as e:  # argparse's errors
        rc = e.code
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory) -> Path:
    """A tiny drawer run: the planner arm, seed 0, iterations 0 and 1 (2 rollouts per update), with
    ``[safety] margin = 1``: the hardware limits the export checks are the planner's own (5 rad/s²)."""
    out = tmp_path_factory.mktemp("export") / "run"
    assert (
        main(
            [
                "run",
                "drawer",
                "--seeds",
                "1",
                "--iterations",
                "1",
                "--rollouts",
                "2",
                "--init",
                "planner",
                "--set",
                "safety.margin=1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    return out


@pytest.fixture(scope="module")
def loose(run_dir, tmp_path_factory) -> Path:
    """The same run, its acceleration limits raised to 50 rad/s² in config.json (they take no part in
    executing a stored demo or policy): its demo and iteration-0 policy then pass the checks at their
    own speed, to be compared step by step with what the run recorded."""
    out = tmp_path_factory.mktemp("loose") / "run"
    shutil.copytree(run_dir, out)
    cfg = json.loads((out / "config.json").read_text())
    cfg["experiment"]["task"]["robot"]["acceleration_limits"] = [50.0] * 7
    (out / "config.json").write_text(json.dumps(cfg))
    return out


@pytest.fixture(scope="module")
def task(run_dir):
    return task_from_dict(json.loads((run_dir / "config.json").read_text())["experiment"]["task"])


@pytest.fixture(scope="module")
def episode1(run_dir):
    """The evaluation episode of the policy after iteration 1, replayed in process."""
    return ex.replay(stored_episode(run_dir, iteration=1))


@pytest.fixture(scope="module")
def scale(run_dir, tmp_path_factory):
    """The --time-scale that planboot export suggests for iteration 1 (refused at its own speed)."""
    out = tmp_path_factory.mktemp("scale") / "p.json"
    with pytest.raises(SafetyViolation) as e:
        export_run(run_dir, fmt="json", out=out)
    return float(re.search(r"--time-scale (\d+\.\d\d) passes", str(e.value)).group(1))


def _central(q: np.ndarray, dt: float) -> np.ndarray:
    """Central differences with the arm at rest before the start, 0 at the end (docs/export.md)."""
    padded = np.vstack([q[:1], q, q[-1:]])
    v = (padded[2:] - padded[:-2]) / (2 * dt)
    v[-1] = 0.0
    return v


# --------------------------------------------------------------------------------- reading back
def _read(path: Path, fmt: str) -> dict:
    """joint_names, ns (time_from_start), positions, velocities (and commands for csv), read with
    rosbags' readers and its typestores, or the csv and json modules."""
    if fmt == "bag":
        from rosbags.rosbag1 import Reader
        from rosbags.typesys import Stores, get_typestore

        ts = get_typestore(Stores.ROS1_NOETIC)
        with Reader(path) as r:
            assert [(c.topic, c.msgtype) for c in r.connections] == [(ex.TOPIC, "trajectory_msgs/msg/JointTrajectory")]
            assert r.connections[0].digest == ROS1_JOINT_TRAJECTORY_MD5  # the md5 sum of its definition
            msgs = [ts.deserialize_ros1(raw, c.msgtype) for c, _, raw in r.messages()]
    elif fmt == "mcap":
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

        ts = get_typestore(Stores.ROS2_HUMBLE)
        assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", f"{path.name}.mcap"]
        with Reader(path) as r:
            assert [(c.topic, c.msgtype) for c in r.connections] == [(ex.TOPIC, "trajectory_msgs/msg/JointTrajectory")]
            msgs = [ts.deserialize_cdr(raw, c.msgtype) for c, _, raw in r.messages()]
    elif fmt == "json":
        doc = json.loads(path.read_text())
        assert doc["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
        pts = doc["points"]
        assert all(p["accelerations"] == [] and p["effort"] == [] for p in pts)
        return {
            "joint_names": doc["joint_names"],
            "ns": [p["time_from_start"]["sec"] * 10**9 + p["time_from_start"]["nanosec"] for p in pts],
            "positions": np.array([p["positions"] for p in pts]),
            "velocities": np.array([p["velocities"] for p in pts]),
        }
    else:
        rows = list(csv.reader(path.read_text().splitlines()))
        head, data = rows[0], np.array(rows[1:], dtype=float)
        names = [h.removesuffix(".position") for h in head if h.endswith(".position")]
        d = len(names)
        assert head == ["t", *(f"{n}.{k}" for k in ("position", "velocity", "command") for n in names)]
        return {
            "joint_names": names,
            "t": data[:, 0],
            "positions": data[:, 1 : 1 + d],
            "velocities": data[:, 1 + d : 1 + 2 * d],
            "commands": data[:, 1 + 2 * d :],
        }
    assert len(msgs) == 1
    m = msgs[0]
    assert m.header.stamp.sec == 0 and m.header.stamp.nanosec == 0
    assert all(len(p.accelerations) == 0 and len(p.effort) == 0 for p in m.points)
    return {
        "joint_names": list(m.joint_names),
        "ns": [p.time_from_start.sec * 10**9 + p.time_from_start.nanosec for p in m.points],
        "positions": np.array([p.positions for p in m.points]),
        "velocities": np.array([p.velocities for p in m.points]),
    }


# ------------------------------------------------------------------------------ the limit checks
def test_a_policy_beyond_the_limits_is_refused_in_one_line_and_passes_at_the_scale_it_names(
    run_dir, task, episode1, tmp_path, capsys
):
    """The drawer policy after one update asks for 1.7 times the 5 rad/s² acceleration limit (and
    its executed velocity exceeds the velocity limit by 3e-5): refused, nothing written; the time
    scale the message names passes, and 0.01 less does not."""
    rc, out, err = cli(capsys, run_dir, "--format", "bag", "--out", tmp_path / "p.bag")
    assert rc == 2 and out == "" and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    m = re.search(
        r"joint '(\w+)' \(index (\d)\) at t = ([\d.]+)\.\.([\d.]+) s: acceleration ([-\d.]+) exceeds "
        r"\[safety\] acceleration_limits\[(\d)\] = 5 \(the worst of (\d+) points beyond it\); "
        r"(\d+) points beyond \[safety\] velocity_limits too; nothing written; --time-scale (\d\.\d\d) passes",
        err,
    )
    assert m, err
    names = arm_joints(task)[0]
    j = int(m.group(2))
    assert names[j] == m.group(1) and int(m.group(6)) == j
    # the value and the time are the worst finite-difference acceleration of the episode as sent
    traj = episode1.trajectory()
    acc = np.abs(traj.accelerations()) / np.asarray(task.robot.acceleration_limits)
    i, jj = np.unravel_index(np.argmax(acc), acc.shape)
    assert (jj, round(traj.times[i], 3)) == (j, float(m.group(4)))
    assert float(m.group(5)) == pytest.approx(traj.accelerations()[i, j], rel=1e-5) and abs(float(m.group(5))) > 5
    assert int(m.group(7)) == int(np.sum(np.any(acc > 1, axis=1))) > 1 and int(m.group(8)) >= 1
    assert list(tmp_path.iterdir()) == []  # nothing written, no temporary left
    s = float(m.group(9))
    assert s == pytest.approx(math.sqrt(acc.max()), abs=0.011) and s > 1.2
    rc, _, err = cli(capsys, run_dir, "--format", "bag", "--out", tmp_path / "p.bag", "--time-scale", f"{s - 0.01:.2f}")
    assert rc == 2 and list(tmp_path.iterdir()) == [], err
    rc, out, err = cli(capsys, run_dir, "--format", "bag", "--out", tmp_path / "p.bag", "--time-scale", f"{s:.2f}")
    assert rc == 0 and (tmp_path / "p.bag").is_file() and (tmp_path / "p.bag.dmp.json").is_file(), err


def test_check_limits_names_the_joint_time_value_and_limit_of_each_kind(episode1, task):
    """Positions against the URDF's limits, velocities against [safety] velocity_limits (here the
    robot's halved), accelerations against [safety] acceleration_limits: the worst point is named."""
    names, lower, upper = arm_joints(task)
    base = SafetyLimits.from_task(task)

    def lim(v, a):
        return dataclasses.replace(base, velocity=np.asarray(v, float), acceleration=np.asarray(a, float))

    traj = episode1.trajectory()
    vlim = np.asarray(task.robot.velocity_limits)
    big = np.full(7, 1e6)
    ex.check_limits(traj, lim(vlim * 2, big))  # within: no error
    with pytest.raises(SafetyViolation) as e:
        ex.check_limits(traj, lim(vlim * 0.5, big))
    ratio = np.abs(traj.velocities) / (vlim * 0.5)
    i, j = np.unravel_index(np.argmax(ratio), ratio.shape)
    msg = str(e.value)
    assert (
        f"joint {names[j]!r} (index {j}) at t = {traj.times[i]:.3f} s: velocity {traj.velocities[i, j]:.6g} "
        f"exceeds [safety] velocity_limits[{j}] = {vlim[j] * 0.5:.6g}"
    ) in msg, msg
    need = float(re.search(r"--time-scale (\d+\.\d\d)", msg).group(1))
    assert need == pytest.approx(ratio.max(), abs=0.011) and "\n" not in msg
    # a position outside its limits: no time scale helps
    q = traj.positions.copy()
    q[100, 2] = upper[2] + 0.01
    bad = ex.JointTrajectory(traj.joint_names, traj.times, q, traj.velocities)
    with pytest.raises(SafetyViolation) as e:
        ex.check_limits(bad, lim(big, big))
    assert (
        f"joint {names[2]!r} (index 2) at t = {traj.times[100]:.3f} s: position {upper[2] + 0.01:.6g} is outside "
        f"its limits [{lower[2]:.6g}, {upper[2]:.6g}]"
    ) in str(e.value) and "no --time-scale" in str(e.value)
    # an acceleration from rest at the first point counts: v_0 / dt
    v = np.zeros_like(traj.velocities)
    v[0, 4] = 0.2
    with pytest.raises(SafetyViolation, match=r"index 4\) at t = -0\.017\.\.0\.000 s: acceleration 12 exceeds"):
        ex.check_limits(ex.JointTrajectory(traj.joint_names, traj.times, traj.positions, v), lim(big, np.full(7, 5.0)))
    # the end effector outside [safety]'s workspace box (the iiwa's flange starts 0.645 m up)
    boxed = SafetyLimits.from_task(
        dataclasses.replace(
            task,
            safety=dataclasses.replace(task.safety, workspace_min=(-2.0, -2.0, 0.0), workspace_max=(2.0, 2.0, 0.6)),
        )
    )
    with pytest.raises(
        SafetyViolation,
        match=r"export: safety: the end effector's z 0\.6\d+ m at t = 0\.000 s "
        r"is outside the workspace box \(workspace_max z = 0\.6000 m, \[safety\]\); nothing written",
    ):
        ex.check_limits(traj, dataclasses.replace(boxed, velocity=big, acceleration=big))


# --------------------------------------------------------------------------------- the formats
@pytest.mark.parametrize("fmt, name", [("bag", "p.bag"), ("mcap", "p"), ("csv", "p.csv"), ("json", "p.json")])
def test_each_format_reads_back_as_the_episode_the_run_scored(loose, task, fmt, name, tmp_path, capsys):
    """Iteration 0's evaluation episode at its own speed: the task's joint names, one point per
    control step at 60 Hz plus the end state, the executed positions exactly, velocities their
    central differences ending at rest; the DMP's parameters beside it."""
    out = tmp_path / name
    rc, stdout, err = cli(capsys, loose, "--iteration", "0", "--format", fmt, "--out", out)
    assert rc == 0 and err == "", err
    got = _read(out, fmt)
    rep = ex.replay(stored_episode(loose, iteration=0))
    n, dt = task.n_steps, task.control_dt
    assert got["joint_names"] == list(arm_joints(task)[0]) == list(rep.joint_names)
    assert got["positions"].shape == (n + 1, 7) == rep.positions.shape
    assert np.array_equal(got["positions"], rep.positions)
    assert np.array_equal(got["positions"][0], np.asarray(task.robot.home))  # the evaluation starts at home
    assert np.allclose(got["velocities"], _central(rep.positions, dt), rtol=0, atol=1e-12)
    assert not got["velocities"][-1].any() and np.abs(got["velocities"]).max() > 1.0
    if fmt == "csv":
        assert np.array_equal(got["t"], np.arange(n + 1) * dt)
        assert np.array_equal(got["commands"][:-1], rep.actions) and not got["commands"][-1].any()
    else:
        assert got["ns"] == [round(i * 1e9 / task.sim.control_hz) for i in range(n + 1)]
    back = ex.read_trajectory(out, fmt)  # planboot's own reader agrees
    assert back.joint_names == tuple(got["joint_names"]) and np.array_equal(back.positions, got["positions"])
    assert np.array_equal(back.velocities, got["velocities"])
    assert np.allclose(back.times, np.arange(n + 1) * dt, rtol=0, atol=1e-9)
    side = json.loads(ex.dmp_path(out).read_text())
    assert side["format"] == "planboot.dmp-export" and side["source"]["iteration"] == 0
    assert f"wrote {out}, {ex.dmp_path(out)}" in stdout


def test_the_csv_replayed_in_the_simulator_gives_the_results_row(loose, task, tmp_path, capsys):
    """The commanded velocities of the CSV, sent to a fresh simulator from the task's start, reproduce
    the file's positions and the return and final drawer position results.csv holds for iteration 0,
    to the last digit; a second export writes the same bytes."""
    out = tmp_path / "p.csv"
    assert cli(capsys, loose, "--iteration", "0", "--format", "csv", "--out", out)[0] == 0
    got = _read(out, "csv")
    with PlanbootEnv(task) as env:
        obs, _ = env.reset()
        qs, rewards = [obs[:7].copy()], []
        for a in got["commands"][:-1]:
            obs, r, *_ = env.step(a)
            qs.append(obs[:7].copy())
            rewards.append(r)
        q_final = float(obs[7])
    total = float(-(-np.array(rewards)).sum())  # as the learner sums it: costs = -rewards, return = -sum
    row = RunStore(loose).completed("drawer", "planner", 0)[0]
    assert row["iteration"] == 0
    assert np.array_equal(np.array(qs), got["positions"])
    assert total == row["return"] and q_final == row["object_final"]
    again = tmp_path / "again.csv"
    assert cli(capsys, loose, "--iteration", "0", "--format", "csv", "--out", again)[0] == 0
    assert again.read_bytes() == out.read_bytes()


def test_the_demo_is_the_execution_the_run_recorded(loose, tmp_path, capsys):
    """--demo: the planner's demo as the run executed it to record its (state, action) pairs
    (demos/seed_0/transitions.npz) and scored it (report.json); no DMP file for a demo."""
    out = tmp_path / "demo.csv"
    assert cli(capsys, loose, "--demo", "--format", "csv", "--out", out)[0] == 0
    got = _read(out, "csv")
    tr = np.load(loose / "demos" / "seed_0" / "transitions.npz")
    assert np.array_equal(got["positions"][:-1], tr["obs"][:, :7])
    assert np.array_equal(got["commands"][:-1], tr["actions"])
    report = json.loads((loose / "demos" / "seed_0" / "report.json").read_text())
    rep = ex.replay(stored_episode(loose, demo=True))
    assert rep.rewards.sum() == report["executed"][0]["return"]
    assert not ex.dmp_path(out).exists() and rep.learner is None


def test_a_time_scale_stretches_time_and_divides_velocities(run_dir, episode1, scale, tmp_path, capsys):
    """--time-scale S: the same positions, time_from_start times S, velocities divided by S."""
    out = tmp_path / "p.json"
    rc, stdout, err = cli(capsys, run_dir, "--format", "json", "--out", out, "--time-scale", scale)
    assert rc == 0, err
    got = _read(out, "json")
    base = episode1.trajectory()
    assert np.abs(np.subtract(got["ns"], [i * scale * 1e9 / 60.0 for i in range(len(base.times))])).max() <= 0.5 + 1e-6
    assert np.array_equal(got["positions"], base.positions)
    assert np.allclose(got["velocities"] * scale, base.velocities, rtol=1e-14, atol=1e-15)
    assert f"({scale:g} times slower than simulated)" in stdout
    assert json.loads(ex.dmp_path(out).read_text())["time_scale"] == scale
    # the episode is iteration 1's as results.csv scored it, and the message says so
    row = RunStore(run_dir).completed("drawer", "planner", 0)[1]
    assert float(-(-episode1.rewards).sum()) == row["return"] and episode1.q_object[-1] == row["object_final"]
    assert f"object ended at {row['object_final']:.3f}; return {row['return']:.6g}" in stdout


# ------------------------------------------------------------------------ the DMP and the docs
def _reference_rollout():
    """The python code block of docs/export.md that defines dmp_rollout, executed with nothing but
    the builtins; it may import math and nothing else."""
    blocks = re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S)
    code = [b for b in blocks if "def dmp_rollout(" in b]
    assert len(code) == 1
    imported = {
        a.name
        for node in ast.walk(ast.parse(code[0]))
        if isinstance(node, (ast.Import, ast.ImportFrom))
        for a in node.names
    } | {node.module for node in ast.walk(ast.parse(code[0])) if isinstance(node, ast.ImportFrom)}
    assert imported == {"math"}
    namespace: dict = {}
    exec(compile(code[0], str(DOCS), "exec"), namespace)
    return namespace["dmp_rollout"]


def test_the_dmp_json_and_the_docs_reference_rollout_reproduce_planboot_s_dmp(
    run_dir, episode1, scale, tmp_path, capsys
):
    """OUT.dmp.json holds the evaluated DMP (DMP.from_dict reads it; its rollout is the policy's
    rollout_params of the search mean) and the rollout settings; the docs' dependency-free
    dmp_rollout reproduces planboot's rollout to 1e-9 (measured: about 1e-13) from the stored
    start, from a moved start, and 1.5 times slower."""
    out = tmp_path / "p.json"
    assert cli(capsys, run_dir, "--format", "json", "--out", out, "--time-scale", scale)[0] == 0
    doc = json.loads(ex.dmp_path(out).read_text())
    assert doc["format"] == "planboot.dmp-export" and doc["version"] == 1
    assert doc["joint_names"] == list(episode1.joint_names)
    assert doc["rollout"] == {**doc["rollout"], "dt": 1 / 60, "steps": 300, "substeps": 4}
    assert doc["controller"]["tracking_gain"] == 10.0 and doc["source"]["iteration"] == 1
    dmp = DMP.from_dict(doc["dmp"])
    assert (
        len(doc["basis"]["centres"]) == len(doc["basis"]["widths"]) == 32
        and np.array_equal(doc["basis"]["centres"], dmp.centres)
        and np.array_equal(doc["basis"]["widths"], dmp.widths)
    )
    learner = episode1.learner
    evaluated = learner.dmp.rollout_params(learner.search.mean, learner.dt, learner.n_steps)
    own = dmp.rollout(doc["rollout"]["dt"], doc["rollout"]["steps"])
    for a, b in zip(own, evaluated):
        assert np.array_equal(a, b)  # the file's DMP is the evaluated policy, bit for bit
    dmp_rollout = _reference_rollout()
    moved = np.asarray(doc["dmp"]["y0"]) + [0.1, -0.05, 0.08, 0.2, -0.1, 0.05, -0.2]
    cases = [
        ({}, own),
        ({"y0": moved.tolist()}, dmp.rollout(1 / 60, 300, y0=moved)),
        ({"time_scale": 1.5}, dmp.rollout(1 / 60, 450, tau=1.5 * dmp.tau)),
    ]
    for kwargs, want in cases:
        got = dmp_rollout(doc, **kwargs)
        for g, w in zip(got, want):
            g = np.array(g)
            assert g.shape == w[0].shape
            assert np.max(np.abs(g - w[0])) < 1e-9, (kwargs, np.max(np.abs(g - w[0])))
    # the moved start is another trajectory: it starts there (and the spring-damper pulls it back to the goal)
    away = np.array(dmp_rollout(doc, y0=moved.tolist())[0])
    assert np.array_equal(away[0], moved) and np.abs(away[20] - own[0][0, 20]).max() > 0.05


# ------------------------------------------------------------------------------------ failures
@pytest.mark.parametrize("fmt, name", [("bag", "p.bag"), ("mcap", "p")])
def test_a_writer_that_fails_leaves_nothing_behind(loose, fmt, name, tmp_path, monkeypatch):
    real = ex._write_bag if fmt == "bag" else ex._write_mcap

    def half(traj, path, topic):
        real(traj, path, topic)  # the whole bag exists at the temporary name ...
        raise OSError(28, "No space left on device")  # ... and then the disk is full

    monkeypatch.setattr(ex, f"_write_{fmt}", half)
    with pytest.raises(OSError):
        export_run(loose, fmt=fmt, out=tmp_path / name, iteration=0)
    assert list(tmp_path.iterdir()) == []


def test_a_failed_dmp_file_takes_the_trajectory_with_it(loose, tmp_path, monkeypatch):
    real = ex.atomic_write_json

    def fail_on_dmp(path, obj):
        if str(path).endswith(".dmp.json"):
            raise OSError(28, "No space left on device")
        real(path, obj)

    monkeypatch.setattr(ex, "atomic_write_json", fail_on_dmp)
    with pytest.raises(OSError):
        export_run(loose, fmt="json", out=tmp_path / "p.json", iteration=0)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "args, words",
    [
        (["--seed", "5"], ["--init/--seed", "'planner/5'", "a seed of [0]"]),
        (["--init", "random"], ["--init/--seed", "'random/0'", "an init of ['planner']"]),
        (["--iteration", "9"], ["--iteration", "9", "an iteration in 0..1"]),
        (["--format", "xml"], ["--format", "'xml'", "'bag', 'mcap', 'csv', 'json', 'onnx'"]),
        (
            ["--format", "onnx", "--out", "p.onnx"],
            ["--format", "'onnx'", "a feedback policy", "planner of run is a DMP"],
        ),
        (["--format", "onnx", "--out", "p.json"], ["--out", "p.json", "ending in .onnx"]),
        (["--format", "onnx", "--out", "p.onnx", "--time-scale", "2"], ["--time-scale", "1 with --format onnx"]),
        (["--format", "onnx", "--out", "p.onnx", "--demo"], ["--demo", "a learned feedback policy"]),
        (["--format", "bag", "--out", "p.csv"], ["--out", "p.csv", "ending in .bag"]),
        (["--format", "mcap", "--out", "p.mcap"], ["--out", "p.mcap", "directory name"]),
        (["--demo", "--iteration", "1"], ["--iteration", "no --iteration with --demo"]),
        (["--time-scale", "0.5"], ["--time-scale", "'0.5'", ">= 1 and <= 100"]),
        (["--time-scale", "fast"], ["--time-scale", "'fast'", ">= 1 and <= 100"]),
    ],
)
def test_bad_arguments_are_one_line_and_write_nothing(run_dir, args, words, tmp_path, capsys):
    full = [run_dir, *args]
    if "--format" not in args:
        full += ["--format", "json"]
    if "--out" not in args:
        full += ["--out", tmp_path / "p.json"]
    else:
        full[full.index("--out") + 1] = tmp_path / full[full.index("--out") + 1]
    rc, out, err = cli(capsys, *full)
    line = err.strip()
    assert rc == 2 and out == "" and len(line.splitlines()) == 1 and "Traceback" not in err, err
    assert all(w in line for w in words), line
    assert list(tmp_path.iterdir()) == []


def test_an_existing_bag_directory_and_a_missing_checkpoint_are_refused(run_dir, tmp_path, capsys):
    (tmp_path / "p").mkdir()
    rc, _, err = cli(capsys, run_dir, "--format", "mcap", "--out", tmp_path / "p")
    assert rc == 2 and "--out" in err and "does not exist yet" in err and list((tmp_path / "p").iterdir()) == []
    other = tmp_path / "run"
    shutil.copytree(run_dir, other)
    (other / "checkpoints" / "planner_seed0" / "iter_0000.npz").unlink()
    rc, _, err = cli(capsys, other, "--iteration", "0", "--format", "json", "--out", tmp_path / "p.json")
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "the checkpoint of planner seed 0 iteration 0 is missing" in err and "checkpoints of iterations 1" in err
    assert not (tmp_path / "p.json").exists()


def test_a_directory_that_is_not_a_run_is_one_line_from_the_command(tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "export",
            str(tmp_path),
            "--format",
            "csv",
            "--out",
            str(tmp_path / "p.csv"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "no config.json" in r.stderr
    assert list(tmp_path.iterdir()) == []

"""The `planboot` command: outputs, files, and one-line errors with exit status 2."""

import subprocess
import sys

import pytest

from planboot.cli import main


def run_cli(*args, cwd=None):
    import os

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}  # headless
    return subprocess.run(
        [sys.executable, "-m", "planboot.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300, env=env
    )


def test_tasks_lists_drawer(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "drawer" in out and "planboot/DrawerOpen-v0" in out


@pytest.mark.parametrize(
    "args, needle",
    [
        (["run", "nosuchtask"], "task: got 'nosuchtask'"),
        (["run", "drawer", "--seeds", "0"], "--seeds: got 0"),
        (["run", "drawer", "--seeds", "abc"], "--seeds: got 'abc'"),
        (["run", "drawer", "--iterations", "-3"], "--iterations: got -3"),
        (["run", "drawer", "--rollouts", "1"], "--rollouts: got 1"),
        (["run", "drawer", "--workers", "0"], "--workers: got 0"),
        (["run", "drawer", "--init", "planner,foo"], "--init: got 'planner,foo'"),
        (["run", "drawer", "--init", "random,random"], "--init"),
        (["reproduce", "--baselines", "ppo,td3"], "--baselines: got 'ppo,td3'"),
        (["reproduce", "--baseline-seeds", "0"], "--baseline-seeds: got 0"),
        (["run", "drawer", "--checkpoints", "some"], "--checkpoints"),
        (["frobnicate"], "invalid choice"),
        (["plan", "missing.toml"], "does not exist"),
        (["plan", "."], "task: got '.'"),
        ([], "COMMAND"),
        # numbers: non-numeric, negative, absurdly large (a typo caught before anything is allocated)
        (["run", "drawer", "--seeds", "1e3"], "--seeds: got '1e3'"),
        (["run", "drawer", "--rollouts", "99999999999999999999"], "expected a whole number in 1..10000"),
        (["run", "drawer", "--iterations", "1000001"], "--iterations: got 1000001"),
        (["plan", "drawer", "--seed", "-5"], "--seed: got -5; expected a whole number in 0.."),
        (["plan", "drawer", "--seed", "abc"], "--seed"),
        (["render", ".", "--seed", "-1"], "--seed: got -1"),
        (["render", ".", "--fps", "0"], "--fps: got 0"),
        (["render", ".", "--size", "10x10"], "--size: got '10x10'"),
        # conflicting options, and what this machine cannot do
        (["run", "drawer", "--gui", "--executor", "ray"], "--gui: got it with --executor ray"),
        (["run", "drawer", "--gui"], "--gui: no display"),
        (["run", "drawer", "--address", "1.2.3.4:6379"], "--address"),
        (["run", "drawer", "--executor", "bogus"], "invalid choice: 'bogus'"),
        (["run", "drawer", "--init", "demo:nofile.csv"], "--init: got 'demo:nofile.csv'"),
        (["plan", "drawer", "--export", "x.txt"], "--export: got 'x.txt'"),
        (["bench", "--json", "x.txt"], "--json: got 'x.txt'"),
        (["reproduce", "--tasks", "drawer,nosuch"], "task: got 'nosuch'"),
        (["ablate", "noise", "drawer", "--levels", "nan"], "--levels: got 'nan'"),
        (["ablate", "noise", "drawer", "--levels", "0,a"], "--levels: got '0,a'"),
        (["run", "drawer", "--out", "/proc/no/such/dir"], "'/proc/no': No such file or directory"),
        (["run", "drawer", "extra"], "unrecognized arguments: extra"),
        (["run", "drawer", "--out", ""], "--out: got ''; expected a path"),
        (["plot", ""], "dir: got ''"),
        (["run", "drawer", "--init", "demo:"], "--init: got 'demo:'"),
        (
            ["run", "drawer", "--init", "planner,expert"],
            "--init: got 'expert'; expected an arm of a task whose suite has an expert of its own (Meta-World)",
        ),
        (["reproduce", "--tasks", "drawer,drawer"], "expected each task once"),
        # --engine: an unknown name, on every command that takes it
        (["run", "drawer", "--engine", "ode"], "--engine: got 'ode'; expected one of bullet, mujoco"),
        (["plan", "drawer", "--engine", "ode"], "--engine: got 'ode'"),
        (["reproduce", "--engine", "ode"], "--engine: got 'ode'"),
        (["ablate", "noise", "drawer", "--engine", "ode"], "--engine: got 'ode'"),
        (["render", "nodir", "--engine", "ode"], "--engine: got 'ode'"),
        (["bench", "--engine", "ode"], "--engine: got 'ode'"),
        (["run", "drawer", "--engine", ""], "--engine: got ''"),
    ],
)
def test_bad_input_one_line_exit_2(args, needle, tmp_path):
    r = run_cli(*args, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert needle in lines[0]
    assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_plot_of_missing_directory(tmp_path):
    r = run_cli("plot", str(tmp_path / "nope"))
    assert r.returncode == 2
    assert "has no results.csv" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_bad_task_file_one_line(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nhorizon = "long"\n')
    r = run_cli("run", str(bad), cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip() == "planboot: error: horizon: got 'long'; expected a number"


def test_plan_saves_and_replays(tmp_path):
    r = run_cli("plan", "drawer", "--out", str(tmp_path / "p"))
    assert r.returncode == 0, r.stderr
    for stage in ("object_plan", "estimate_grasp", "grasp_path", "robot_path"):
        assert stage in r.stdout
    assert "Info:" not in r.stdout  # OMPL's chatter is silenced
    line = next(l for l in r.stdout.splitlines() if l.startswith("replay:"))
    moved = float(line.split("moved ")[1].split()[0])
    assert moved > 0.15  # at least half way to the 0.30 m goal, by contact alone
    assert (tmp_path / "p" / "demo_0.npz").exists() and (tmp_path / "p" / "demo_0.json").exists()


def test_run_refuses_a_directory_of_another_configuration(tmp_path):
    out = tmp_path / "run"
    r = run_cli(
        "run",
        "drawer",
        "--init",
        "random",
        "--seeds",
        "1",
        "--iterations",
        "1",
        "--rollouts",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    assert r.returncode == 0, r.stderr
    assert "random" in r.stdout and (out / "curves.png").exists()
    rows = (out / "results.csv").read_text().splitlines()
    assert rows[0] == "task,init,seed,iteration,episodes,return,normalized_return,success,object_final,left_tee"
    assert len(rows) == 3
    before = (out / "results.csv").read_text()
    r = run_cli(
        "run",
        "drawer",
        "--init",
        "random",
        "--seeds",
        "1",
        "--iterations",
        "2",
        "--rollouts",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
    )
    assert r.returncode == 2
    assert "different configuration" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert (out / "results.csv").read_text() == before


@pytest.mark.slow
def test_sigterm_stops_workers_keeps_rows_and_the_directory_is_held_meanwhile(tmp_path):
    """A stopped run (SIGTERM, as Ctrl-C) exits 130 at once, keeps what it computed, and resumes to
    exactly one row per iteration; while it runs, a second run on the same directory is refused."""
    import signal
    import time

    from planboot.errors import RunDirectoryError
    from planboot.experiments.runner import make_experiment, run_experiment
    from planboot.experiments.store import RunStore
    from planboot.tasks.spec import load_task

    out = tmp_path / "run"
    args = [
        "run",
        "drawer",
        "--init",
        "planner,random",
        "--seeds",
        "1",
        "--iterations",
        "20",
        "--rollouts",
        "3",
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "planboot.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    exp = make_experiment(load_task("drawer"), ["planner", "random"], seeds=1, iterations=20, rollouts=3)
    try:
        deadline = time.monotonic() + 600  # only a hang fails: a loaded machine plans slowly
        while len(RunStore(out).rows()) < 4:
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read() if proc.poll() else ""
            time.sleep(0.2)
        with pytest.raises(RunDirectoryError, match="in use by another planboot run"):
            run_experiment(exp, out, workers=1, log=lambda *a: None)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err.splitlines()[-1]
    kept = RunStore(out).rows()
    # the workers were stopped, not waited for: waiting would have let both runs write all 21 rows
    assert 4 <= len(kept) < 2 * 21
    run_experiment(exp, out, workers=2, log=lambda *a: None)
    rows = RunStore(out).rows()
    keys = [(r["init"], r["seed"], r["iteration"]) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * 21
    assert all(r in rows for r in kept)


def test_a_run_directory_with_a_damaged_config_is_refused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "config.json").write_text('{"experiment": ')
    r = run_cli("run", "drawer", "--init", "random", "--seeds", "1", "--out", str(out))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "is not a readable run configuration" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == [".lock", "config.json"]


@pytest.mark.parametrize("executor", ["serial", "process"])
def test_planner_time_limit_fails_its_seeds_and_the_other_arm_goes_on(tmp_path, executor):
    """Algorithm 2 out of time: a PlanningError naming the stage, reported for each planner seed;
    the random arm's runs complete; the exit status says some runs failed. Each seed plans in its own
    run, so with a process pool the error crosses from the worker whole (it did not: an unpicklable
    exception broke the pool and read as a dead worker)."""
    import json
    from pathlib import Path

    import planboot.tasks as tasks

    src = (Path(tasks.__file__).parent / "drawer.toml").read_text()
    assets = Path(tasks.__file__).parent / "assets"
    text = src.replace('"assets/', f'"{assets}/').replace("time_limit = 10.0", "time_limit = 1e-9")
    assert "time_limit = 1e-9" in text
    task = tmp_path / "hurried.toml"
    task.write_text(text)
    out = tmp_path / "run"
    r = run_cli(
        "run",
        str(task),
        "--seeds",
        "2",
        "--iterations",
        "1",
        "--rollouts",
        "2",
        "--executor",
        executor,
        "--out",
        str(out),
    )
    assert r.returncode == 1, r.stderr
    assert "planning stage 'object_plan' failed: time limit reached" in r.stdout
    summary = json.loads((out / "summary.json").read_text())
    failed = summary["drawer/planner"]["failed"]
    assert [f["seed"] for f in failed] == [0, 1]
    assert all("PlanningError: planning stage 'object_plan' failed: time limit" in f["error"] for f in failed)
    assert [f["kind"] for f in failed] == ["PlanningError"] * 2  # what the ablation counts as "not planned"
    assert summary["drawer/random"]["seeds"] == 2  # the other arm ran to the end
    rows = (out / "results.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 * 2 and all(",random," in row for row in rows)


def _drawer_variant(tmp_path, robot_base=None, object_base=None):
    """The drawer task file with absolute asset paths and the robot's or the object's base moved."""
    import re
    from pathlib import Path

    import planboot.tasks as tasks

    root = Path(tasks.__file__).parent
    text = (root / "drawer.toml").read_text().replace('"assets/', f'"{root / "assets"}/')
    sections = re.split(r"(?m)^(?=\[)", text)
    for i, sec in enumerate(sections):
        new = robot_base if sec.startswith("[robot]") else object_base if sec.startswith("[object]") else None
        if new is not None:
            sections[i] = re.sub(r"(?m)^base_position = \[.*?\]", f"base_position = {new}", sec)
    path = tmp_path / "variant.toml"
    path.write_text("".join(sections))
    return path


@pytest.mark.parametrize(
    "where, needle",
    [
        (
            {"robot_base": [3.0, 0.0, 0.0]},
            "unreachable: no IK solution within the joint limits for the pre-grasp (tool point "
            "at [0.755, 0.0, 0.42]) (closest: 142.4 cm and 7.1° off), 2.28 m from the robot's "
            "base and 2.25 m from its shoulder 'lbr_iiwa_joint_2', which reaches 0.95 m at most: "
            "move the object (or robot.base_position) nearer the robot",
        ),
        (
            {"object_base": [0.1, 0.0, 0.0]},
            "the home configuration [0.0, 0.496, 0.0, -1.083, 0.0, 1.563, 0.0] is in "
            "collision (margin 0.01 m): 'lbr_iiwa_link_2' penetrates 'drawer_cabinet'",
        ),
    ],
)
def test_an_object_out_of_reach_or_in_the_way_is_named_by_the_planner(tmp_path, where, needle):
    task = _drawer_variant(tmp_path, **where)
    r = run_cli("plan", str(task), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "planning stage 'robot_path' failed: " in r.stderr and needle in r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_ctrl_c_to_the_whole_process_group_is_one_line_and_leaves_no_worker(tmp_path):
    """A terminal's Ctrl-C sends SIGINT to planboot and its pool workers at once: exit 130, one
    line, no traceback from any worker, completed rows kept, and no process of the group left."""
    import os
    import signal
    import time

    from planboot.experiments.store import RunStore

    out = tmp_path / "run"
    # started as a terminal starts it, with SIGINT's default action: an ignored SIGINT is inherited
    # across exec, and something earlier in a full test session leaves it ignored in pytest's process
    # (then the run ignores Ctrl-C, as any Unix program started that way does, and finishes with 0)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "run",
            "drawer",
            "--seeds",
            "2",
            "--iterations",
            "30",
            "--rollouts",
            "3",
            "--workers",
            "2",
            "--out",
            str(out),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 600  # (see above: only a hang fails here)
        while len(RunStore(out).rows()) < 4:
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    # besides the progress display (one line per refresh when stderr is not a terminal; whether one
    # is due before the interrupt depends on the machine's speed), exactly the one line
    lines = [line for line in err.strip().splitlines() if not line.startswith("drawer [")]
    assert lines == ["planboot: interrupted; completed iterations are kept, rerun the same command to resume"], err
    assert "Traceback" not in err
    assert len(RunStore(out).rows()) >= 4
    for _ in range(50):  # the workers are gone too
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail("a process of the run's group survived Ctrl-C")


def test_engine_of_the_task_file_and_its_override(tmp_path):
    """[sim] engine is read from the task file and --engine overrides it; a run directory's config
    records the engine, so another engine is another configuration."""
    import json

    from planboot.sim.engine import engine_class
    from planboot.tasks.spec import TASK_DIR

    text = (TASK_DIR / "drawer.toml").read_text().replace('"assets/', f'"{(TASK_DIR / "assets").as_posix()}/')
    text = text.replace('engine = "bullet"', 'engine = "mujoco"')
    (tmp_path / "mj.toml").write_text(text)
    try:
        engine_class("mujoco")
        mujoco = True
    except Exception:
        mujoco = False
    if not mujoco:  # the file's engine is not installed: one line, exit 2, before anything is written
        r = run_cli("run", str(tmp_path / "mj.toml"), "--out", str(tmp_path / "run"), cwd=tmp_path)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and ".[mujoco]" in r.stderr
        assert not (tmp_path / "run").exists()
    out = tmp_path / "run_bullet"
    r = run_cli(
        "run",
        str(tmp_path / "mj.toml"),
        "--engine",
        "bullet",
        "--init",
        "random",
        "--seeds",
        "1",
        "--iterations",
        "1",
        "--rollouts",
        "2",
        "--out",
        str(out),
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "config.json").read_text())["experiment"]["task"]["sim"]["engine"] == "bullet"
    if mujoco:
        r = run_cli(
            "run",
            str(tmp_path / "mj.toml"),
            "--init",
            "random",
            "--seeds",
            "1",
            "--iterations",
            "1",
            "--rollouts",
            "2",
            "--out",
            str(out),
            cwd=tmp_path,
        )
        assert r.returncode == 2 and "different configuration (task.sim.engine" in r.stderr, r.stderr


def test_set_is_recorded_and_other_overrides_are_another_configuration(tmp_path):
    """--set changes the task as the file would; config.json records the resolved task and the
    overrides as given; a run directory of other (or no) overrides is refused, the same ones resume."""
    import json

    out = tmp_path / "run"
    given = ["--set", "search.rollouts=3", "--set", "npg.dapg_lambda0=0.1"]
    base = [
        "run",
        "drawer",
        "--init",
        "random",
        "--seeds",
        "1",
        "--iterations",
        "1",
        "--workers",
        "1",
        "--out",
        str(out),
    ]
    r = run_cli(*base, *given)
    assert r.returncode == 0, r.stderr
    exp = json.loads((out / "config.json").read_text())["experiment"]
    assert exp["rollouts"] == 3 and exp["task"]["search"]["rollouts"] == 3
    assert (
        exp["task"]["npg"]["dapg_lambda0"] == 0.1 and exp["task"]["npg"]["dapg_lambda1"] == 0.95
    )  # the rest: defaults
    assert exp["overrides"] == ["search.rollouts=3", "npg.dapg_lambda0=0.1"]
    before = (out / "results.csv").read_text()
    assert len(before.splitlines()) == 3  # header, iterations 0 and 1
    for other in (
        ["--set", "search.rollouts=4", "--set", "npg.dapg_lambda0=0.1"],
        # the same resolved task without that --set, or in another order: another configuration
        ["--rollouts", "3", "--set", "npg.dapg_lambda0=0.1"],
        ["--set", "npg.dapg_lambda0=0.1", "--set", "search.rollouts=3"],
    ):
        r = run_cli(*base, *other)
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "different configuration (overrides: stored" in r.stderr
    r = run_cli(*base, *given)  # the command that created it: resumes (nothing left to do)
    assert r.returncode == 0 and "resuming" in r.stdout + r.stderr, r.stderr
    assert (out / "results.csv").read_text() == before


def test_default_run_directories_differ_by_overrides():
    from planboot.experiments.runner import default_out, make_experiment, overrides_suffix
    from planboot.tasks.spec import load_task

    t = load_task("drawer")
    plain = default_out(make_experiment(t, ["random"], 1))
    assert plain.name == "drawer_random_s1_i30_k10"
    a = default_out(
        make_experiment(load_task("drawer", ["search.rollouts=3"]), ["random"], 1, overrides=["search.rollouts=3"])
    )
    b = default_out(
        make_experiment(
            load_task("drawer", ["search.rollouts=3", "reward.c=50"]),
            ["random"],
            1,
            overrides=["search.rollouts=3", "reward.c=50"],
        )
    )
    assert a.name == f"drawer_random_s1_i30_k3{overrides_suffix(['search.rollouts=3'])}"
    assert len({plain, a, b}) == 3 and a.name.startswith("drawer_random_s1_i30_k3_set-")
    assert len(overrides_suffix(["x=1"])) == len("_set-") + 8 and overrides_suffix([]) == ""
    assert overrides_suffix(["search.rollouts=3"]) == overrides_suffix(("search.rollouts=3",))  # stable


def test_default_directories_of_plan_reproduce_ablate_and_sweep():
    """The names a resumed command looks for its directory under (run_config, as the CLI had them)."""
    import hashlib
    import json
    from pathlib import Path

    from planboot.experiments.run_config import ablation_out, overrides_suffix, plan_out, reproduction_out, sweep_out
    from planboot.tasks.spec import load_task, with_engine

    t, s = load_task("drawer"), ["search.rollouts=3"]
    assert plan_out(t) == Path("runs/plan_drawer") and plan_out(t, s) == Path(f"runs/plan_drawer{overrides_suffix(s)}")
    assert reproduction_out() == reproduction_out(None, "bullet") == Path("runs/reproduce")
    assert reproduction_out("kitchen", "mujoco", s) == Path(f"runs/reproduce_kitchen_mujoco{overrides_suffix(s)}")
    assert ablation_out(t) == Path("runs/ablate_noise_drawer")
    assert ablation_out(with_engine(t, "mujoco"), s) == Path(f"runs/ablate_noise_drawer_mujoco{overrides_suffix(s)}")
    grid = ["pi2cma.eliteness=5,10"]
    key = json.dumps([grid, None, 3, None, 2, t.to_dict()], sort_keys=True)
    assert sweep_out(t, grid, None, 3, None, 2) == Path(
        f"runs/sweep_drawer_{hashlib.sha256(key.encode()).hexdigest()[:8]}"
    )
    assert sweep_out(t, grid, ["planner"], 3, None, 2) != sweep_out(t, grid, None, 3, None, 2)


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ["run", "drawer", "--set", "search.rolouts=3"],
            "planboot: error: search.rolouts: unknown key; accepted keys are algorithm, iterations, rollouts "
            "(from --set search.rolouts=3)",
        ),
        (
            ["run", "drawer", "--set", "search.rollouts=many"],
            "planboot: error: search.rollouts: got 'many'; expected an integer (from --set search.rollouts=many)",
        ),
        (
            ["plan", "drawer", "--set", "sim.mujoco.collision=boxes"],
            "planboot: error: sim.mujoco.collision: got 'boxes'; expected 'mesh' (the URDF's collision meshes) or "
            "'primitive' (capsules fitted to them) (from --set sim.mujoco.collision=boxes)",
        ),
        (
            ["run", "drawer", "--set", "rollouts"],
            "planboot: error: --set: got 'rollouts'; expected SECTION.KEY=VALUE, e.g. search.rollouts=3 or "
            "sim.mujoco.collision=primitive (see planboot run --help)",
        ),
        (
            ["reproduce", "--tasks", "drawer", "--set", "=3"],
            "planboot: error: --set: got '=3'; expected SECTION.KEY=VALUE, e.g. search.rollouts=3 or "
            "sim.mujoco.collision=primitive (see planboot reproduce --help)",
        ),
        (
            ["reproduce", "--tasks", "drawer,tball", "--set", "serch.rollouts=3"],
            "planboot: error: serch: unknown key; accepted keys are demos, description, dmp, env_id, fixtures, horizon, "
            "mlp, name, noise, npg, object, pi2cma, planning, policy, reward, robot, safety, search, sim, suite, variation; or the [serch] "
            "table of a registered learner or search, and none is named 'serch' (from --set serch.rollouts=3)",
        ),
        (
            ["ablate", "noise", "drawer", "--set", "noise.seed=2"],
            "planboot: error: --set: got 'noise.seed=2'; expected no noise.* key with ablate noise (the ablation sets "
            "[noise] itself)",
        ),
        (
            ["plan", "drawer", "--set", "fixtures.urdf=t.urdf"],
            "planboot: error: --set: got 'fixtures.urdf=t.urdf'; fixtures is an array of tables ([[fixtures]]), which "
            "--set cannot change (edit the task file)",
        ),
    ],
)
def test_bad_set_one_line_exit_2(args, line, tmp_path):
    r = run_cli(*args, cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.strip() == line, r.stderr
    assert list(tmp_path.iterdir()) == []  # nothing written

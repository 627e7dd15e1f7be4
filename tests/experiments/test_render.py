"""planboot render: headless videos that show exactly the episode the run evaluated."""

import subprocess
import sys

import imageio.v3 as iio
import numpy as np
import pytest

from planboot.experiments.render import render_run
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "run"
    exp = make_experiment(load_task("tball"), ["planner", "random"], seeds=1, iterations=1, rollouts=2)
    run_experiment(exp, out, workers=1, log=lambda *a: None)
    return out


def test_policy_video_replays_the_stored_evaluation(run_dir, tmp_path):
    path, info = render_run(run_dir, seed=0, iteration=1, out=tmp_path / "p.mp4", size=(160, 128))
    frames = iio.imread(path)
    task = load_task("tball")
    assert frames.shape == (task.n_steps // 2, 128, 160, 3)  # 60 Hz control, every 2nd step at 30 fps
    assert frames.std() > 10  # an image, not a blank
    # the video's episode is the one results.csv scored: same final ball distance, to the digit
    row = RunStore(run_dir).completed("tball", "planner", 0)[1]
    assert f"object ended at {row['object_final']:.3f}" in info
    # and the ball moves in it: the first and last frames differ
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0


def test_demo_gif_and_default_path(run_dir):
    path, info = render_run(run_dir, demo=True, fps=15, size=(96, 64))
    assert path == run_dir / "videos" / "demo_0_seed0.mp4" and path.stat().st_size > 1000  # seed 0's own demo
    gif, _ = render_run(run_dir, demo=True, fps=15, size=(96, 64), out=run_dir / "videos" / "demo.gif")
    frames = iio.imread(gif)
    assert frames.shape[0] == load_task("tball").n_steps // 4 and frames.shape[1:3] == (64, 96)
    assert "planner demo 0 of seed 0" in info and not list((run_dir / "videos").glob(".*"))


@pytest.mark.parametrize(
    "args, words",
    [
        (["--seed", "5"], ["--init/--seed", "planner/5"]),
        (["--iteration", "9"], ["--iteration", "9", "0..1"]),
        (["--out", "x.avi"], ["--out", ".mp4 or .gif"]),
        (["--size", "10x10"], ["--size", "16..4096"]),
    ],
)
def test_bad_render_arguments_get_one_line(run_dir, args, words):
    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "render", str(run_dir), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr
    line = r.stderr.strip()
    assert len(line.splitlines()) == 1 and all(w in line for w in words), line


def test_render_of_a_directory_that_is_not_a_run(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "render", str(tmp_path)], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2 and "no config.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_stored_policy_evaluated_on_another_engine_than_the_run_s(run_dir, tmp_path):
    """``render --engine``: the run's task on the engine asked for. (With one engine installed, the
    run's config is made to say another; the policy is then evaluated on bullet, named as such.)"""
    import json
    import shutil

    other = tmp_path / "run"
    shutil.copytree(run_dir, other)
    cfg = json.loads((other / "config.json").read_text())
    cfg["experiment"]["task"]["sim"]["engine"] = "mujoco"
    (other / "config.json").write_text(json.dumps(cfg))
    path, info = render_run(other, seed=0, iteration=1, size=(64, 48), engine="bullet")
    assert path == other / "videos" / "planner_seed0_iter1_bullet.mp4"
    assert "on bullet (the run's engine: mujoco)" in info
    row = RunStore(run_dir).completed("tball", "planner", 0)[1]
    assert f"object ended at {row['object_final']:.3f}" in info  # the same numbers: it is the same engine
    same, info = render_run(run_dir, seed=0, iteration=1, size=(64, 48), engine="bullet")
    assert same == run_dir / "videos" / "planner_seed0_iter1.mp4" and "the run's engine" not in info


def test_a_stored_policy_evaluated_with_overrides(run_dir, tmp_path):
    """``render --set``: the run's stored task with the overrides (here a horizon half as long: half
    the frames); keys that made the stored policy or its demos are refused."""
    from planboot.errors import ConfigError, TaskError
    from planboot.experiments.runner import overrides_suffix

    path, info = render_run(run_dir, seed=0, iteration=1, size=(64, 48), overrides=["horizon=2.5"])
    assert path == run_dir / "videos" / f"planner_seed0_iter1{overrides_suffix(['horizon=2.5'])}.mp4"
    assert "with --set horizon=2.5" in info
    assert iio.imread(path).shape[0] == round(2.5 * 60) // 2  # 150 control steps, every 2nd (tball: 4 s, 120)
    with pytest.raises(ConfigError, match=r"^--set: got 'dmp\.n_basis=8'; expected a key of the world"):
        render_run(run_dir, seed=0, iteration=1, size=(64, 48), overrides=["dmp.n_basis=8"])
    with pytest.raises(TaskError, match=r"^horizon: got -1\.0; expected a positive number \(from --set horizon=-1\)$"):
        render_run(run_dir, seed=0, iteration=1, size=(64, 48), overrides=["horizon=-1"])

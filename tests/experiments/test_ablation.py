"""planboot ablate noise: each level and seed is its own draw of the model's errors; the files,
the plot and a level-0 row equal to the noise-free planner arm."""

import csv
import subprocess
import sys

import pytest

from planboot.experiments.ablation import ANGLE_PER_METRE, ablate_noise, noise_at
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task


def test_mapping_of_a_level_to_the_model_errors():
    drawer, microwave = load_task("drawer"), load_task("microwave")
    n = noise_at(drawer, 0.02, 3)
    assert (n.origin_std, n.grasp_std, n.limits_std, n.seed) == (0.02, 0.02, 0.02, 3)  # prismatic: metres
    assert n.axis_std == pytest.approx(ANGLE_PER_METRE * 0.02)
    assert noise_at(microwave, 0.02, 0).limits_std == pytest.approx(ANGLE_PER_METRE * 0.02)  # revolute: rad


@pytest.mark.slow
def test_ablation_writes_rows_plot_and_level_zero_is_the_exact_planner(tmp_path):
    task = load_task("drawer")
    out = tmp_path / "ab"
    summary = ablate_noise(
        task, [0.0, 0.2], seeds=2, iterations=1, rollouts=2, out=out, executor="serial", log=lambda *a: None
    )
    rows = list(csv.DictReader(open(out / "ablation.csv")))
    assert [(r["level"], r["seed"]) for r in rows] == [("0.0", "0"), ("0.0", "1"), ("0.2", "0"), ("0.2", "1")]
    zero = [r for r in rows if r["level"] == "0.0"]
    # no noise: both seeds clone the exact plan (the drawer's 0.690 at iteration 0 since toppra's retiming, whatever the planning seed)
    assert all(r["planned"] == "1" and abs(float(r["iteration0"]) - 0.690) < 0.005 for r in zero)
    # 20 cm and 0.4 rad of error: the hook misses the handle; recorded, counted as 0, not a crash
    big = [r for r in rows if r["level"] == "0.2"]
    assert all(r["planned"] == "0" and float(r["iteration0"]) == 0.0 and r["error"] for r in big)
    lv = {e["level"]: e for e in summary["levels"]}
    assert lv[0.0]["planned"] == 2 and lv[0.2]["planned"] == 0
    assert lv[0.0]["iteration0_mean"] > lv[0.2]["iteration0_mean"] + 0.5
    assert (out / "ablation.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    run = RunStore(out / "level_0" / "seed_1")
    assert [r["iteration"] for r in run.completed("drawer", "planner", 1)] == [0, 1]
    assert run.config()["experiment"]["task"]["noise"]["seed"] == 1


@pytest.mark.parametrize(
    "args, words",
    [
        (["--levels", "0,-0.1"], ["--levels", "-0.1", ">= 0"]),
        (["--levels", "a"], ["--levels", "'a'"]),
        (["--levels", "0,0"], ["--levels", "distinct"]),
    ],
)
def test_bad_levels_get_one_line(tmp_path, args, words):
    r = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "ablate", "noise", "drawer", *args, "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert all(w in r.stderr for w in words), r.stderr
    assert not (tmp_path / "o").exists()

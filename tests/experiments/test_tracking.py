"""--log tensorboard / wandb: the run directory's numbers, copied to the trackers as they are stored."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from planboot.cli import main
from planboot.experiments.store import RunStore

pytest.importorskip("tensorboard")
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # noqa: E402

TINY = ["--init", "planner", "--seeds", "1", "--iterations", "2", "--rollouts", "2", "--workers", "1"]


def _scalars(path) -> dict[str, list[tuple[int, float]]]:
    ea = EventAccumulator(str(path), size_guidance={"scalars": 0})
    ea.Reload()
    return {tag: [(e.step, e.value) for e in ea.Scalars(tag)] for tag in ea.Tags()["scalars"]}


def test_tensorboard_holds_every_row_and_update(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "drawer", *TINY, "--out", str(out), "--log", "tensorboard"]) == 0
    rows = RunStore(out).rows()
    tb = _scalars(out / "logs" / "tensorboard" / "planner_seed0")
    for key in ("normalized_return", "return", "object_final", "episodes", "success"):
        got = tb[f"eval/{key}"]
        assert [s for s, _ in got] == [0, 1, 2]
        np.testing.assert_allclose([v for _, v in got], [float(r[key]) for r in rows], rtol=1e-6)  # float32
    assert [s for s, _ in tb["samples/normalized_return"]] == [r["episodes"] for r in rows]
    updates = RunStore(out).updates("planner", 0)
    numeric = [k for k, v in updates[0].items() if k != "iteration" and isinstance(v, (int, float))]
    assert len(numeric) >= 3  # PI²-CMA's statistics
    for k in numeric:
        np.testing.assert_allclose([v for _, v in tb[f"search/{k}"]], [float(u[k]) for u in updates], rtol=1e-5)
    assert json.loads((out / "config.json").read_text())["trackers"] == ["tensorboard"]


def test_logging_added_to_an_existing_run_copies_what_is_stored(tmp_path):
    """--log on the rerun of a finished run: nothing is recomputed, and the event files hold every
    stored row (nothing is lost by turning tracking on late)."""
    out = tmp_path / "run"
    assert main(["run", "drawer", *TINY, "--out", str(out)]) == 0
    assert not (out / "logs").exists()
    before = (out / "results.csv").read_bytes()
    assert main(["run", "drawer", *TINY, "--out", str(out), "--log", "tensorboard"]) == 0
    assert (out / "results.csv").read_bytes() == before
    tb = _scalars(out / "logs" / "tensorboard" / "planner_seed0")
    assert [s for s, _ in tb["eval/normalized_return"]] == [0, 1, 2]
    assert [
        s for s, _ in tb["search/" + next(k for k in RunStore(out).updates("planner", 0)[0] if k != "iteration")]
    ] == [0, 1]


def test_a_resumed_run_logs_each_update_once(tmp_path):
    out = tmp_path / "run"
    assert main(["run", "drawer", *TINY, "--out", str(out), "--log", "tensorboard"]) == 0
    text = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(text[:-1]))  # as if killed before the last row
    assert main(["run", "drawer", *TINY, "--out", str(out)]) == 0  # the directory's own choice: still logging
    tb = _scalars(out / "logs" / "tensorboard" / "planner_seed0")
    steps = [s for s, _ in tb["eval/normalized_return"]]
    assert sorted(set(steps)) == [0, 1, 2]
    by_step = {}
    for s, v in tb["eval/normalized_return"]:
        by_step.setdefault(s, set()).add(v)
    assert all(len(v) == 1 for v in by_step.values())  # a re-evaluated iteration logged the same number
    search = next(k for k in tb if k.startswith("search/"))
    assert [s for s, _ in tb[search]] == [0, 1]  # the update redone on resume is not logged again


def test_log_errors_are_one_line(tmp_path, capsys):
    assert main(["run", "drawer", *TINY, "--out", str(tmp_path / "x"), "--log", "tensorbored"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--log" in err and "'tensorbored'" in err and "tensorboard, wandb" in err
    assert not (tmp_path / "x").exists()


def test_wandb_offline_run_per_arm_and_seed(tmp_path):
    pytest.importorskip("wandb")
    out = tmp_path / "run"
    env = {**os.environ, "WANDB_MODE": "offline", "WANDB_DISABLE_GIT": "true"}
    proc = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "run", "drawer", *TINY, "--out", str(out), "--log", "wandb"],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines() + proc.stderr.splitlines()
    assert not [line for line in lines if line.lower().startswith("wandb")]  # its banner stays quiet
    runs = list((out / "logs" / "wandb").glob("offline-run-*-drawer-planner-seed0-*"))
    assert len(runs) == 1
    data = b"".join(p.read_bytes() for p in runs[0].glob("*.wandb"))
    for tag in (b"eval/normalized_return", b"eval/episodes", b"search/"):
        assert tag in data
    assert [r["iteration"] for r in RunStore(out).rows()] == [0, 1, 2]

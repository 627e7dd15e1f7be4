"""scripts/publish_reproduction.py: what a destination published before keeps when a run directory
resumed in a fresh checkout (without its demonstrations) is published over it."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from repo_scripts import load_script


@pytest.fixture(scope="module")
def publish():
    return load_script("publish_reproduction")


def _seed(seed, seconds, episodes=10):
    return {
        "seed": seed,
        "planning_seed": seed,
        "planning_seconds": seconds,
        "episodes": episodes,
        "planned": 10,
        "kept": 10,
        "executed_progress_min": 0.8,
        "executed_progress_max": 0.9,
    }


def _summary(bootstrap):
    arms = {"drawer/planner": {"seeds": 3, "bootstrap": bootstrap}, "drawer/random": {"seeds": 3}}
    return {"executor": None, "failed": [], "incomplete": [], "tasks": {"drawer": {"arms": arms}}}


def _run_dir(root: Path, bootstrap) -> Path:
    (root / "drawer").mkdir(parents=True)
    (root / "summary.json").write_text(json.dumps(_summary(bootstrap)))
    (root / "summary.md").write_text("# summary\n")
    (root / "drawer" / "results.csv").write_text("task,init,seed,iteration\n")
    (root / "drawer" / "config.json").write_text(json.dumps({"experiment": {"task": {"sim": {"engine": "mujoco"}}}}))
    return root


def test_missing_seeds_keep_the_published_bootstrap_and_command_md_keeps_its_notes(publish, tmp_path, monkeypatch):
    dest = tmp_path / "published"
    dest.mkdir()
    old = {
        "per_seed": [_seed(0, 10.0, 12), _seed(1, 20.0), _seed(2, 30.0)],
        "shared": False,
        "horizon": 5.0,
        "longer_than_horizon": [
            {"demo": "demo 3 of seed 0", "seconds": 5.5},
            {"demo": "demo 1 of seed 1", "seconds": 5.2},
        ],
        "planning_seconds_mean": 20.0,
        "episodes_mean": 32 / 3,
    }
    (dest / "summary.json").write_text(json.dumps(_summary(old)))
    (dest / "COMMAND.md").write_text("# old\n\ngenerated lines\n\n<!-- notes -->\n\nWhich code computed which arms.\n")
    # seed 1's demos are in the resumed run directory (it re-planned them): its new block wins there
    new = {
        "per_seed": [_seed(1, 25.0)],
        "shared": False,
        "horizon": 5.0,
        "longer_than_horizon": [],
        "missing": [0, 2, 3],
        "planning_seconds_mean": 25.0,
        "episodes_mean": 10.0,
    }
    src = _run_dir(tmp_path / "run", new)
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "publish_reproduction.py",
            str(src),
            str(dest),
            "--command",
            "planboot reproduce --engine mujoco",
            "--wall",
            "1 h",
        ],
    )
    publish.main()

    got = json.loads((dest / "summary.json").read_text())["tasks"]["drawer"]["arms"]["drawer/planner"]["bootstrap"]
    assert [(p["seed"], p["planning_seconds"]) for p in got["per_seed"]] == [(0, 10.0), (1, 25.0), (2, 30.0)]
    assert got["missing"] == [3] and got["carried_over"] == [0, 2]  # seed 3 was never published
    assert got["planning_seconds_mean"] == pytest.approx(65.0 / 3) and got["episodes_mean"] == pytest.approx(32 / 3)
    assert got["longer_than_horizon"] == [{"demo": "demo 3 of seed 0", "seconds": 5.5}]  # seed 1's is the new run's
    text = (dest / "COMMAND.md").read_text()
    assert text.startswith("# How this reproduction was made\n\n```bash\nplanboot reproduce --engine mujoco\n```\n")
    assert "- wall time: 1 h\n" in text and "generated lines" not in text
    assert text.endswith("\n<!-- notes -->\n\nWhich code computed which arms.\n")
    assert (dest / "drawer" / "results.csv").read_text() == "task,init,seed,iteration\n"


def test_a_first_publication_writes_the_run_directorys_summary_as_it_is(publish, tmp_path, monkeypatch):
    new = {
        "per_seed": [_seed(0, 7.0)],
        "shared": False,
        "horizon": 5.0,
        "longer_than_horizon": [],
        "missing": [],
        "planning_seconds_mean": 7.0,
        "episodes_mean": 10.0,
    }
    src = _run_dir(tmp_path / "run", new)
    dest = tmp_path / "published"
    monkeypatch.setattr(
        sys, "argv", ["publish_reproduction.py", str(src), str(dest), "--command", "planboot reproduce"]
    )
    publish.main()
    assert json.loads((dest / "summary.json").read_text()) == _summary(new)
    assert "<!-- notes -->" not in (dest / "COMMAND.md").read_text()


def test_partial_copies_only_the_unfinished_runs_resume_state(publish, tmp_path, monkeypatch):
    """--partial: the checkpoint each unfinished run resumes from (its last stored row's), not the
    finished runs' (skipped on a resume) nor older ones."""
    src = _run_dir(tmp_path / "run", None)
    rows = ["task,init,seed,iteration,episodes,return,normalized_return,success,object_final,left_tee"]
    rows += [
        f"drawer,{i},{s},{k},{k + 1},-1.0,0.5,0,0.1," for i, s, n in [("random", 0, 4), ("sac", 1, 2)] for k in range(n)
    ]
    (src / "drawer" / "results.csv").write_text("\n".join(rows) + "\n")
    summary = json.loads((src / "summary.json").read_text())
    summary["incomplete"] = [
        {"task": "drawer", "init": "sac", "seed": 1, "rows": 2, "of": 4},
        {"task": "drawer", "init": "sac", "seed": 2, "rows": 0, "of": 4},
    ]
    (src / "summary.json").write_text(json.dumps(summary))
    for name in ("random_seed0/iter_0003.npz", "sac_seed1/iter_0000.npz", "sac_seed1/iter_0001.npz"):
        (src / "drawer" / "checkpoints" / name).parent.mkdir(parents=True, exist_ok=True)
        (src / "drawer" / "checkpoints" / name).write_bytes(name.encode())
    dest = tmp_path / "published"
    monkeypatch.setattr(
        sys,
        "argv",
        [
            "publish_reproduction.py",
            str(src),
            str(dest),
            "--partial",
            "--command",
            "planboot reproduce --engine mujoco",
        ],
    )
    publish.main()
    got = sorted(p.relative_to(dest).as_posix() for p in (dest / "drawer").rglob("*.npz"))
    assert got == ["drawer/checkpoints/sac_seed1/iter_0001.npz"]
    assert (dest / got[0]).read_bytes() == b"sac_seed1/iter_0001.npz"

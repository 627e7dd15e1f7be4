"""scripts/carry_arms.py: finished arms of a published reproduction carried into a re-run of its
other arms, only where the experiments agree, and only whole runs."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from repo_scripts import load_script

REPO = Path(__file__).resolve().parents[2]
PUBLISHED = REPO / "docs" / "reproduction" / "drawer"
ARMS = ["ppo", "bc-ppo", "sac"]


carry_arms = load_script("carry_arms")


@pytest.fixture
def dirs(tmp_path):
    """A published task directory (the drawer's) and a re-run of its planner and random arms: the
    same experiment without the SB3 arms, its rows the published ones of those two arms."""
    pub, run = tmp_path / "published" / "drawer", tmp_path / "run" / "drawer"
    shutil.copytree(PUBLISHED, pub)
    run.mkdir(parents=True)
    cfg = json.loads((pub / "config.json").read_text())
    exp = {k: v for k, v in cfg["experiment"].items() if k not in ("arm_seeds", "sb3")}
    exp["inits"] = ["planner", "random"]
    mine = {k: v for k, v in cfg.items() if k != "carried_arms"}  # what the re-run itself records
    (run / "config.json").write_text(json.dumps({**mine, "experiment": exp}))
    lines = (pub / "results.csv").read_text().splitlines(keepends=True)
    (run / "results.csv").write_text("".join(ln for ln in lines if ln.split(",")[1] not in ARMS))
    return pub, run


def test_the_arms_rows_are_carried_as_stored_and_recorded(dirs):
    pub, run = dirs
    before = (run / "results.csv").read_text()
    n = carry_arms.carry(run, pub, ARMS, "docs/reproduction/drawer")
    lines = (pub / "results.csv").read_text().splitlines(keepends=True)
    theirs = [ln for ln in lines[1:] if ln.split(",")[1] in ARMS]
    assert n == len(theirs) == 465  # 5 seeds x 31 rows x 3 arms
    assert (run / "results.csv").read_text() == before + "".join(theirs)
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["experiment"]["inits"] == ["planner", "random", "ppo", "bc-ppo", "sac"]
    assert sorted(cfg["carried_arms"]) == sorted(ARMS)
    assert (
        cfg["carried_arms"]["sac"]["rows"] == 155 and cfg["carried_arms"]["sac"]["from"] == "docs/reproduction/drawer"
    )
    with pytest.raises(SystemExit, match="carried into it already"):
        carry_arms.carry(run, pub, ARMS, "docs/reproduction/drawer")


def test_an_experiment_that_differs_beyond_its_arms_is_refused(dirs):
    pub, run = dirs
    cfg = json.loads((run / "config.json").read_text())
    cfg["experiment"]["rollouts"] += 1
    (run / "config.json").write_text(json.dumps(cfg))
    before = (run / "results.csv").read_text()
    with pytest.raises(SystemExit, match="is not .* with arms ppo, bc-ppo, sac added"):
        carry_arms.carry(run, pub, ARMS, "x")
    with pytest.raises(SystemExit, match="is not"):
        carry_arms.carry(dirs[1], pub, ["ppo"], "x")  # fewer arms than the published experiment adds
    assert (run / "results.csv").read_text() == before


def test_an_unfinished_carried_run_is_refused(dirs):
    pub, run = dirs
    lines = (pub / "results.csv").read_text().splitlines(keepends=True)
    last_sac = max(i for i, ln in enumerate(lines) if ln.split(",")[1] == "sac")
    (pub / "results.csv").write_text("".join(lines[:last_sac] + lines[last_sac + 1 :]))
    before = (run / "results.csv").read_text()
    with pytest.raises(SystemExit, match="sac seed .* is not complete"):
        carry_arms.carry(run, pub, ARMS, "x")
    assert (run / "results.csv").read_text() == before

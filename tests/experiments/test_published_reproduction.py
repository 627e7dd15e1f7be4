"""docs/reproduction/: the published 20-seed reproduction agrees with the results.csv files beside it.

Every number of its summary.json that results.csv determines is recomputed here from the committed
rows (the store's reader, the summaries' own functions), and the run's shape is checked: 20 seeds of
every iteration for the planner and random arms of every built-in task.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from planboot.experiments.reproduce import PAPER_SEEDS, TASKS
from planboot.experiments.stats import compare_inits
from planboot.experiments.stats import summarise
from planboot.experiments.store import RunStore

DOCS = Path(__file__).resolve().parents[2] / "docs" / "reproduction"


def _same(a, b, path=""):
    """Equal JSON values, floats to 1e-12 relative (a JSON round trip keeps them exactly; the
    bootstrap CIs are seeded)."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) <= set(b), f"{path}: keys {sorted(set(a) - set(b))} missing"
        for k in a:
            _same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, (int, float)):  # nan: an arm with no seed at the final iteration
        assert math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15) or (math.isnan(a) and math.isnan(b)), f"{path}: {a} != {b}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


@pytest.fixture(scope="module")
def published():
    return json.loads((DOCS / "summary.json").read_text())


def test_every_task_has_20_seeds_of_every_iteration_for_planner_and_random(published):
    assert set(TASKS) <= set(published["tasks"])
    for name in TASKS:
        t = published["tasks"][name]
        rows = [r for r in RunStore(DOCS / name).rows() if r["task"] == name]
        for init in ("planner", "random"):
            got = {(r["seed"], r["iteration"]) for r in rows if r["init"] == init}
            assert got == {(s, i) for s in range(PAPER_SEEDS) for i in range(t["iterations"] + 1)}, (name, init)
            assert t["arms"][f"{name}/{init}"]["seeds"] == PAPER_SEEDS
        cfg = json.loads((DOCS / name / "config.json").read_text())["experiment"]
        assert cfg["iterations"] == t["iterations"] and cfg["seeds"] == list(range(PAPER_SEEDS))
    assert published["failed"] == []
    # what is not finished is said: only SB3 SAC runs (not run on the microwaves; the t-ball's last two)
    assert {r["init"] for r in published["incomplete"]} <= {"sac"}
    md = (DOCS / "summary.md").read_text()
    for r in published["incomplete"]:
        assert f"- {r['task']}/sac/seed {r['seed']}: {r['rows']} of {r['of']} rows" in md
        held = [x for x in RunStore(DOCS / r["task"]).rows() if (x["init"], x["seed"]) == (r["init"], r["seed"])]
        assert len(held) == r["rows"], r  # the rows results.csv holds, not more or fewer
    assert "```bash\nplanboot reproduce" in (DOCS / "COMMAND.md").read_text()


@pytest.mark.parametrize("name", TASKS)
def test_the_summary_is_recomputed_from_the_committed_rows(published, name):
    t = published["tasks"][name]
    rows = [r for r in RunStore(DOCS / name).rows() if r["task"] == name]
    again = summarise(rows, iteration_final=t["iterations"], methods=t["methods"],
                      steps_per_episode=t.get("steps_per_episode"))
    assert set(again) == {k for k in t["arms"] if t["arms"][k].get("seeds", 0) > 0}
    for key, arm in again.items():
        _same(arm, t["arms"][key], f"{name}:{key}")
    _same(compare_inits(rows, t["iterations"]), t["final_test"], f"{name}:final_test")
    # and summary.md shows those numbers: the planner arm's final mean, to its 3 decimals
    planner = t["arms"][f"{name}/planner"]
    line = next(ln for ln in (DOCS / "summary.md").read_text().splitlines()
                if ln.startswith(f"| {name} | {planner['method']} |"))
    assert f"{planner['final_mean']:.3f} ± {planner['final_se']:.3f}" in line


def test_the_readme_table_is_the_published_summarys(published):
    """README.md's results table is generated from summary.json (scripts/publish_reproduction.py
    --readme): every row, with the mean ± s.e. and the IQM [CI] each under its own header."""
    from planboot.experiments.reproduce import results_table

    readme = (DOCS.parents[1] / "README.md").read_text()
    table = results_table(published)
    assert f"<!-- reproduction-table -->\n{table}<!-- /reproduction-table -->\n" in readme
    rows = [ln for ln in table.splitlines()[2:]]
    assert len(rows) == sum(len(t["inits"]) for t in published["tasks"].values())
    drawer = published["tasks"]["drawer"]["arms"]["drawer/random"]
    line = next(ln for ln in rows if ln.startswith(f"| drawer | {drawer['method']} |"))
    assert f"| {drawer['final_mean']:.3f} ± {drawer['final_se']:.3f} | {drawer['final_iqm']:.3f} [" in line


KITCHEN = DOCS.parent / "reproduction_kitchen"


def test_the_kitchen_reproduction_is_recomputed_from_its_rows():
    """docs/reproduction_kitchen/: FrankaKitchen's four tasks, every arm at 5 seeds of every
    iteration, scored by the suite's own success; its summary recomputed from its rows, and the
    README's kitchen table generated from it."""
    from planboot.experiments.reproduce import SUITE_TASKS, results_table

    pub = json.loads((KITCHEN / "summary.json").read_text())
    assert set(pub["tasks"]) == set(SUITE_TASKS["kitchen"]) and pub["failed"] == [] and pub["incomplete"] == []
    for name, t in pub["tasks"].items():
        rows = [r for r in RunStore(KITCHEN / name).rows() if r["task"] == name]
        assert t["inits"] == ["planner", "random", "ppo", "bc-ppo", "sac"]
        for init in t["inits"]:
            got = {(r["seed"], r["iteration"]) for r in rows if r["init"] == init}
            assert got == {(s, i) for s in range(5) for i in range(t["iterations"] + 1)}, (name, init)
        again = summarise(rows, iteration_final=t["iterations"], methods=t["methods"],
                          steps_per_episode=t.get("steps_per_episode"))
        for key, arm in again.items():
            _same(arm, t["arms"][key], f"{name}:{key}")
            assert "episode_task_completions" in t["arms"][key]["success_criterion"]
    readme = (DOCS.parents[1] / "README.md").read_text()
    assert f"<!-- kitchen-table -->\n{results_table(pub)}<!-- /kitchen-table -->\n" in readme

"""docs/robot.md's "Learning within the limits" table and docs/export.md's learning=true rows are
what ``scripts/publish_learning.py write`` gives from the stored runs (``docs/learning/TASK/``) and
the unconstrained published runs (``docs/runs/BLOCK/``): a hand-edited cell, a stored number
changed or a stale block fails."""

from __future__ import annotations

import json

import pytest
from repo_scripts import load_script

publish = load_script("publish_learning")
run_publish = load_script("publish_run")
STORED = sorted(p.parent.name for p in publish.STORE.glob("*/measured.json"))


def test_the_robot_page_table_is_what_the_stored_runs_give():
    assert STORED, "no stored learning=true run"
    got = run_publish.current_block(publish.ROBOT_DOC.read_text(), "learning-limits")
    assert got == publish.table()


def test_the_export_page_rows_are_what_the_stored_runs_give():
    got = run_publish.current_block(publish.EXPORT_DOC.read_text(), "learning-limits-export")
    assert got == publish.export_rows()


@pytest.mark.parametrize("task", STORED)
def test_each_stored_run_is_a_finished_learning_run_at_margin_1_measured_on_a_clean_checkout(task):
    root = publish.STORE / task
    cfg = json.loads((root / "config.json").read_text())
    exp = cfg["experiment"]
    assert exp["task"]["safety"]["learning"] is True and exp["task"]["safety"]["margin"] == 1.0
    assert cfg["provenance"]["git"]["dirty"] is False
    m = json.loads((root / "measured.json").read_text())
    assert m["measured"]["git"]["dirty"] is False
    seeds = [str(s) for s in exp["seeds"]]
    assert sorted(m["learned"]) == sorted(m["unconstrained"]) == sorted(seeds)
    rows = publish.rows_of(root / "results.csv", exp["seeds"])
    assert {int(r["iteration"]) for r in rows.values()} == {exp["iterations"]}
    # the measured final episode is the one the run scored last: the object where the row says (where
    # the export passes; else the reflex stopped the scored episode there and the row holds the object)
    for s, r in rows.items():
        e = m["learned"][str(s)]
        assert e["iteration"] == exp["iterations"]
        if e["export"] == "passes":
            assert e["object_final"] == pytest.approx(float(r["object_final"]), abs=1e-9)

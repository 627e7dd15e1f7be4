"""docs/metaworld.md's fixed-scene table (``<!-- metaworld-fixed -->``) is what
``scripts/publish_metaworld.py`` generates from the stored Meta-World runs
(``docs/metaworld_runs/``): a hand-edited cell or an edited stored number fails."""

from __future__ import annotations

import csv
import json
import shutil
from pathlib import Path

from repo_scripts import load_script

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "metaworld.md"

publish = load_script("publish_metaworld")


def published(text: str) -> str | None:
    return publish.publish_run.current_block(text, publish.BLOCK)


def test_the_metaworld_table_is_what_the_stored_runs_give():
    assert published(DOC.read_text()) == publish.block()


def test_only_the_small_files_are_stored():
    for t in publish.TASKS:
        d = publish.SOURCE / f"metaworld-{t}"
        assert sorted(p.name for p in d.iterdir()) == sorted([*publish.STORED, "expert.json"])


def test_its_success_cells_are_the_rows_successes():
    body = published(DOC.read_text())
    rows = [line for line in body.splitlines() if line.startswith("| metaworld-")]
    assert [r.split(" ")[1] for r in rows] == [f"metaworld-{t}" for t in publish.TASKS]
    for row, t in zip(rows, publish.TASKS):
        with open(publish.SOURCE / f"metaworld-{t}" / "results.csv", newline="") as fh:
            results = list(csv.DictReader(fh))
        planner = [r for r in results if r["init"] == "planner" and r["iteration"] == "0"]
        assert f"{sum(int(r['success']) for r in planner)}/{len(planner)} → " in row.split(" | ")[2]


def test_an_edited_stored_number_changes_the_table(tmp_path):
    src = tmp_path / "runs"
    shutil.copytree(publish.SOURCE, src)
    f = src / "metaworld-drawer-open" / "summary.json"
    s = json.loads(f.read_text())
    s["metaworld-drawer-open/planner"]["final_mean"] += 0.5
    f.write_text(json.dumps(s))
    assert publish.block(src) != publish.block()

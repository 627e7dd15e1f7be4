"""docs/metaworld.md's fixed-scene tables (``<!-- metaworld-fixed -->``, ``<!-- metaworld-expert -->``) are
what ``scripts/publish_metaworld.py`` generates from the published Meta-World reproduction
(``docs/reproduction_metaworld/``, whose summary.json ``test_published_reproduction.py`` recomputes
from its rows): a hand-edited cell or an edited stored number fails."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot.experiments.store import RunStore

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "metaworld.md"

publish = load_script("publish_metaworld")


def published(name: str, text: str | None = None) -> str | None:
    return publish.publish_run.current_block(DOC.read_text() if text is None else text, name)


@pytest.mark.parametrize("name", publish.BLOCKS)
def test_each_table_is_what_the_published_reproduction_gives(name):
    assert published(name) == publish.block(name)


def test_the_success_cells_are_the_rows_successes_and_the_bar_is_counted_from_them():
    summary = json.loads((publish.SOURCE / "summary.json").read_text())
    body = published("metaworld-fixed")
    lines = [line for line in body.splitlines() if line.startswith("| metaworld-")]
    tasks = [t for t in publish.SUITE_TASKS["metaworld"] if t in summary["tasks"]]
    assert [r.split(" ")[1] for r in lines] == tasks
    met = 0
    for line, name in zip(lines, tasks):
        t = summary["tasks"][name]
        rows = [r for r in RunStore(publish.SOURCE / name).rows() if r["task"] == name]
        cells = line.split(" | ")
        for k, init in enumerate(t["inits"]):
            last = t["arms"][f"{name}/{init}"]["final_iteration"]
            first = [r["success"] for r in rows if r["init"] == init and r["iteration"] == 0]
            final = [r["success"] for r in rows if r["init"] == init and r["iteration"] == last]
            assert cells[2 + k] == f"{sum(first)}/{len(first)} → {sum(final)}/{len(final)}"
            if init == "planner":
                met += 5 * sum(final) >= 4 * len(final)
    assert f"at least 4 of every 5 seeds on {met} of {len(tasks)} tasks" in body


def test_an_edited_row_changes_the_tables(tmp_path):
    src = tmp_path / "reproduction_metaworld"
    shutil.copytree(publish.SOURCE, src, ignore=shutil.ignore_patterns("*.png", "*.pdf"))
    csv = src / "metaworld-drawer-open" / "results.csv"
    lines = csv.read_text().splitlines()
    head = lines[0].split(",")
    i, s = head.index("init"), head.index("success")
    for k, line in enumerate(lines[1:], 1):
        cells = line.split(",")
        if cells[i] == "planner":
            cells[s] = "0" if cells[s] == "1" else "1"
            lines[k] = ",".join(cells)
            break
    csv.write_text("\n".join(lines) + "\n")
    assert publish.block("metaworld-fixed", src) != publish.block("metaworld-fixed")

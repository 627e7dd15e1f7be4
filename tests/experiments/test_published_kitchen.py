"""docs/engines.md's FrankaKitchen table (``<!-- kitchen-tasks -->``) is what
``scripts/publish_kitchen.py`` generates from the published kitchen reproduction
(``docs/reproduction_kitchen/``, whose summary.json ``test_published_reproduction.py`` recomputes
from its rows): a hand-edited cell, a swapped label or an edited stored number fails."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from repo_scripts import load_script

REPO = Path(__file__).resolve().parents[2]
DOC = REPO / "docs" / "engines.md"


publish = load_script("publish_kitchen")


def published(text: str) -> str | None:
    return publish.publish_run.current_block(text, publish.BLOCK)


def test_the_kitchen_table_is_what_the_published_reproduction_gives():
    assert published(DOC.read_text()) == publish.block()


def test_its_rows_are_the_summary_s_numbers():
    """Each row holds the planner arm's iteration-0 and final means and its successes, as
    summary.json has them, and the arms the summary ran, in the reproduction's task order."""
    summary = json.loads((publish.SOURCE / "summary.json").read_text())
    body = published(DOC.read_text())
    rows = [line for line in body.splitlines() if line.startswith("| kitchen-")]
    assert [r.split(" ")[1] for r in rows] == [t for t in publish.SUITE_TASKS["kitchen"] if t in summary["tasks"]]
    for row in rows:
        name = row.split(" ")[1]
        arm = summary["tasks"][name]["arms"][f"{name}/planner"]
        assert f"| {arm['iteration0_mean']:.3f} → {arm['final_mean']:.3f} ± {arm['final_se']:.3f} " in row
        assert f"| {round(arm['final_success_rate'] * arm['n_final'])} of {arm['n_final']} |" in row
    others = [i for i in summary["tasks"][name]["inits"] if i != "planner"]
    assert f"other arms ({', '.join(others)})" in body and arm["method"] in body
    assert "Commands: `docs/reproduction_kitchen/COMMAND.md`" in body


@pytest.fixture
def copy(tmp_path):
    """A copy of the published reproduction's summary.json and config.json files, and of engines.md
    with its block generated from the copy."""
    source = tmp_path / "reproduction_kitchen"
    source.mkdir()
    shutil.copy2(publish.SOURCE / "summary.json", source / "summary.json")
    for task in json.loads((source / "summary.json").read_text())["tasks"]:
        (source / task).mkdir()
        shutil.copy2(publish.SOURCE / task / "config.json", source / task / "config.json")
    text = publish.publish_run.replace_block(DOC.read_text(), publish.BLOCK, publish.block(source))
    assert published(text) == publish.block(source)
    return text, source


def test_a_hand_edited_cell_is_reported(copy):
    text, source = copy
    body = published(text)
    cell = re.search(r"\d\.\d{3} ± \d\.\d{3}", body).group()
    edited = cell[:4] + str((int(cell[4]) + 1) % 10) + cell[5:]
    assert published(text.replace(body, body.replace(cell, edited, 1))) != publish.block(source)


def test_a_swapped_label_is_reported(copy):
    text, source = copy
    body = published(text)
    swapped = body.replace("(random, ppo,", "(ppo, random,")
    assert swapped != body and swapped != publish.block(source)


def test_an_edited_stored_number_or_provenance_changes_the_block(copy):
    text, source = copy
    summary = json.loads((source / "summary.json").read_text())
    arm = summary["tasks"]["kitchen-hinge-cabinet"]["arms"]["kitchen-hinge-cabinet/planner"]
    arm["iteration0_mean"] += 0.015
    (source / "summary.json").write_text(json.dumps(summary))
    assert published(text) != publish.block(source)
    config = json.loads((source / "kitchen-microwave" / "config.json").read_text())
    config["provenance"] = {
        "git": {"commit": "0123456789abcdef", "dirty": True},
        "cpu": {"numpy_avx512": False, "openblas": "Haswell"},
    }
    (source / "kitchen-microwave" / "config.json").write_text(json.dumps(config))
    assert "`0123456789` (dirty)" in publish.block(source)

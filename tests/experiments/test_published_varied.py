"""The varied tasks' published tables (docs/varied.md, and Meta-World's in docs/metaworld.md) are what
scripts/publish_varied.py writes from the stored runs under docs/varied/, and a hand-edited cell fails."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.repo_scripts import load_script

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "docs" / "varied"
DOCS = (REPO / "docs" / "varied.md", REPO / "docs" / "metaworld.md")
EXPECTED = {
    "drawer-varied",
    "tball-varied",
    "microwave-varied",
    *(
        f"metaworld-{t}-varied"
        for t in ("drawer-open", "door-open", "window-open", "faucet-open", "lever-pull", "handle-pull")
    ),
}

publish = load_script("publish_varied")


def blocks() -> list[str]:
    return [
        n
        for doc in DOCS
        if doc.is_file()
        for n in re.findall(r"^<!-- varied-([\w.-]+) -->$", doc.read_text(), flags=re.M)
    ]


def doc_of(name: str) -> Path:
    return next(d for d in DOCS if f"<!-- varied-{name} -->" in d.read_text())


def test_every_stored_varied_run_is_published_and_only_those():
    stored = {p.parent.name for p in STORE.glob("*/evaluation.json")}
    assert sorted(blocks()) == sorted(stored)  # each once, in one document
    assert stored <= EXPECTED


@pytest.mark.parametrize("name", blocks())
def test_each_block_is_what_its_stored_run_gives(name):
    got = publish.publish_run.current_block(doc_of(name).read_text(), f"varied-{name}")
    assert got == publish.block(STORE / name)


@pytest.mark.parametrize("name", blocks())
def test_a_hand_edited_cell_fails(name, tmp_path):
    """The stored evaluation is what the table reads: change one episode's success and the block changes."""
    dest = tmp_path / name
    dest.mkdir()
    for f in ("config.json", "results.csv", "summary.json"):
        (dest / f).write_bytes((STORE / name / f).read_bytes())
    ev = json.loads((STORE / name / "evaluation.json").read_text())
    seeds = ev["episodes"]["planner"]
    first = next(iter(seeds))
    for e in seeds[first]:
        e["success"] = not e["success"]
    (dest / "evaluation.json").write_text(json.dumps(ev))
    assert publish.block(dest) != publish.block(STORE / name)


@pytest.mark.parametrize("name", blocks())
def test_the_stored_evaluation_covers_every_arm_and_seed_of_the_run(name):
    cfg = json.loads((STORE / name / "config.json").read_text())["experiment"]
    ev = json.loads((STORE / name / "evaluation.json").read_text())
    assert set(ev["episodes"]) == set(cfg["inits"])
    for seeds in ev["episodes"].values():
        assert sorted(map(int, seeds)) == sorted(cfg["seeds"])
        assert all(len(rows) == len(ev["contexts"]) for rows in seeds.values())

"""BENCHMARKS.md's figures are what ``scripts/publish_benchmarks.py`` generates from the stored
measurement (``bench/results/``: ``planboot bench``'s JSON and the measurement's record): every block
between BENCHMARKS.md's marker lines is regenerated from the stored files and must be the same text,
met or missed follows from the stored figures and the benchmark's targets, and the stored record
names a clean commit and a CPU kind. A hand-edited cell or verdict fails."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot import benchmarks

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "bench" / "results"
DOC = REPO / "BENCHMARKS.md"


publish = load_script("publish_benchmarks")


problems = publish.problems


def test_every_block_is_what_the_stored_measurement_gives():
    assert sorted(p.name for p in STORE.iterdir()) == sorted(publish.STORED)
    assert problems(DOC.read_text(), STORE) == []


def test_the_stored_measurement_names_a_clean_commit_a_cpu_kind_and_the_load():
    m = json.loads((STORE / "measure.json").read_text())
    git = m["provenance"]["git"]
    assert git is not None and not git["dirty"] and re.fullmatch(r"[0-9a-f]{40}", git["commit"])
    assert set(m["provenance"]["cpu"]) == {"numpy_avx512", "openblas"}
    assert len(m["load_start"]) == len(m["load_end"]) == 3
    text = DOC.read_text()
    for name in publish.BLOCKS:
        body = publish.current_block(text, name)
        assert f"commit `{git['commit'][:10]}`;" in body and publish.kind_label(m["provenance"]["cpu"]) in body
    r = json.loads((STORE / "bench.json").read_text())
    assert r["quick"] is False  # the published figures are the full benchmark's, not --quick's


def test_met_and_missed_follow_from_the_figures_and_the_targets():
    r = json.loads((STORE / "bench.json").read_text())
    rows = {key: rest for key, *rest in publish.figures_rows(r)}
    assert rows["`env_ratio`"][2] == ("meets" if r["env_ratio"] >= benchmarks.TARGETS["env_ratio"] else "misses")
    for task, v in r["plan_seconds"].items():
        assert rows[f"`plan_seconds[{task}]`"][1:] == ["≤ 1.0", "meets" if v <= 1.0 else "misses"]
    for task, per in r["mujoco_vs_bullet_env"].items():
        for c, v in per.items():
            assert rows[f"`mujoco_vs_bullet_env[{task},{c}]`"][2] == ("meets" if v >= 2.5 else "misses")
    # a figure on the other side of its target flips its verdict
    flipped = dict(r, env_ratio=0.69, rollout_speedup_2_workers=1.71)
    rows = {key: rest for key, *rest in publish.figures_rows(flipped)}
    assert rows["`env_ratio`"] == ["0.69", "≥ 0.7", "misses"]
    assert rows["`rollout_speedup_2_workers` (one update's rollouts)"] == ["1.71", "≥ 1.7", "meets"]


@pytest.fixture
def copy(tmp_path):
    """A copy of the stored measurement and of BENCHMARKS.md, to edit."""
    stored = tmp_path / "results"
    shutil.copytree(STORE, stored)
    text = DOC.read_text()
    assert problems(text, stored) == []
    return text, stored


def test_a_hand_edited_cell_is_reported(copy):
    text, stored = copy
    for name in publish.BLOCKS:
        body = publish.current_block(text, name)
        cell = re.search(r"\| (\d+\.\d+)", body).group(1)
        edited = cell[:-1] + str((int(cell[-1]) + 1) % 10)
        bad = text.replace(body, body.replace(f"| {cell}", f"| {edited}", 1))
        assert [p for p in problems(bad, stored) if p.startswith(name)], name


def test_a_hand_edited_verdict_or_stored_figure_is_reported(copy):
    text, stored = copy
    body = publish.current_block(text, "bench-figures")
    verdict = "meets" if "| meets |" in body else "misses"
    other = {"meets": "misses", "misses": "meets"}[verdict]
    assert problems(text.replace(body, body.replace(f"| {verdict} |", f"| {other} |", 1)), stored)
    r = json.loads((stored / "bench.json").read_text())
    r["env_ratio"] += 0.01
    (stored / "bench.json").write_text(json.dumps(r))
    assert any(p.startswith("bench-figures") for p in problems(text, stored))


def test_publishing_writes_the_blocks_and_again_changes_nothing(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text("".join(f"before {n}\n<!-- {n} -->\nold\n<!-- /{n} -->\n" for n in publish.BLOCKS) + "after\n")
    text = publish.publish(doc.read_text(), STORE)
    assert problems(text, STORE) == [] and "old" not in text and text.endswith("after\n")
    assert publish.publish(text, STORE) == text
    with pytest.raises(SystemExit):
        publish.publish("no markers\n", STORE)

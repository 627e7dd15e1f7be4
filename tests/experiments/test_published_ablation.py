"""``scripts/publish_ablation.py``: a noise-ablation table published in ``docs/`` or ``README.md`` is
what its stored runs (``docs/runs/NAME/``) give today. The block between the document's
``<!-- NAME -->`` lines is regenerated from the runs' results.csv and must be the same text, and the
stored ablation.csv and summary.json must be what those rows give. On a small ablation: the block
holds the ablation's own numbers, with its command, commit and CPU kind, and a hand-edited cell, an
edited ablation.csv or summary.json and an edited row are reported."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot.cpu_kind import kind_label
from planboot.experiments.ablation import ablate_noise
from planboot.tasks.spec import load_task

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "docs" / "runs"
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]


publish = load_script("publish_ablation")


def published_blocks() -> list[tuple[Path, str]]:
    """Every (document, block name) whose name is a stored ablation's (it holds an ablation.csv)."""
    out = []
    for doc in DOCS:
        for name in re.findall(r"^<!-- ([\w.-]+) -->$", doc.read_text(), flags=re.M):
            if (STORE / name / "ablation.csv").is_file():
                out.append((doc, name))
    return out


def block_problems(text: str, name: str, stored: Path) -> list[str]:
    """What is wrong with block ``name`` of ``text``: [] when it is what the script writes from
    ``stored`` and the stored ablation.csv and summary.json are what the stored rows give."""
    problems = publish.recomputed(stored)[2]
    if problems:
        return problems
    got, want = publish.publish_run.current_block(text, name), publish.block(stored)
    if got is None:
        return [f"no single <!-- {name} --> ... <!-- /{name} --> pair"]
    if got != want:
        wrong = [f"{a!r} published, {b!r} generated" for a, b in zip(got.splitlines(), want.splitlines()) if a != b]
        return [f"block {name} differs from its stored runs': " + " / ".join(wrong[:3] or ["line count"])]
    return []


BLOCKS = published_blocks()


@pytest.mark.parametrize(("doc", "name"), BLOCKS, ids=[n for _, n in BLOCKS])
def test_every_published_ablation_block_is_what_its_stored_runs_give(doc, name):
    assert block_problems(doc.read_text(), name, STORE / name) == []


# ------------------------------------------------------------------------------------------------
# The script on a small ablation
# ------------------------------------------------------------------------------------------------

COMMAND = "planboot ablate noise drawer --levels 0,0.001 --seeds 2 --iterations 1 --rollouts 2"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small ablation (the drawer at 0 and 1 mm, 2 seeds, 1 update of 2 rollouts) and its summary."""
    run = tmp_path_factory.mktemp("ablation") / "run"
    summary = ablate_noise(
        load_task("drawer"),
        [0, 0.001],
        seeds=2,
        iterations=1,
        rollouts=2,
        out=run,
        executor="serial",
        log=lambda *a: None,
    )
    return run, summary


@pytest.fixture
def published(small, tmp_path):
    """The small ablation published into a document: (its text, the block's name, the stored runs)."""
    stored = publish.store_runs(small[0], tmp_path / "store" / "tiny")
    text = "before\n<!-- tiny -->\nold\n<!-- /tiny -->\nafter\n"
    text = publish.publish_run.replace_block(text, "tiny", publish.block(stored, tmp_path / "figure.png"))
    assert (tmp_path / "figure.png").stat().st_size > 0
    return text, "tiny", stored


def test_the_block_holds_the_ablations_numbers_its_command_commit_and_kind(small, published):
    run, summary = small
    text, name, stored = published
    assert sorted(p.name for p in stored.iterdir() if p.is_file()) == sorted(publish.TOP)
    assert [d.relative_to(stored).as_posix() for d in publish.run_dirs(stored)] == [
        f"level_{lv}/seed_{k}" for lv in ("0", "0.001") for k in (0, 1)
    ]
    for d in publish.run_dirs(stored):
        assert sorted(p.name for p in d.iterdir()) == sorted(publish.STORED), d
    body = publish.publish_run.current_block(text, name)
    for e, label in zip(summary["levels"], ("0", "1 mm, 0.002 rad"), strict=True):
        cells = (
            f"| {label} | {e['planned']}/{e['seeds']} | {e['iteration0_mean']:.3f} ± {e['iteration0_se']:.3f} "
            f"| {e['final_mean']:.3f} ± {e['final_se']:.3f} |"
        )
        assert cells in body, cells
    assert re.search(r"^\| 1 mm, 0.002 rad \|.*\| \d\.\d\d \[\d\.\d\d, \d\.\d\d\] \|", body, flags=re.M)
    cfg = json.loads((publish.run_dirs(stored)[0] / "config.json").read_text())
    assert f"Command: `{COMMAND}`;" in body
    assert f"CPU kind: {kind_label(cfg['provenance']['cpu'])};" in body
    if cfg["provenance"]["git"] is not None:
        assert cfg["provenance"]["git"]["commit"][:10] in body
    assert block_problems(text, name, stored) == []
    assert publish.publish_run.replace_block(text, name, publish.block(stored)) == text


def test_a_hand_edited_cell_is_reported(published):
    text, name, stored = published
    body = publish.publish_run.current_block(text, name)
    cell = re.search(r"\| (\d\.\d{3}) ± \d\.\d{3} \|", body).group(1)
    edited = cell[:4] + str((int(cell[4]) + 1) % 10)
    problems = block_problems(text.replace(body, body.replace(f"| {cell} ±", f"| {edited} ±", 1)), name, stored)
    assert len(problems) == 1 and problems[0].startswith(f"block {name} differs") and edited in problems[0]


def test_an_edited_ablation_csv_or_summary_is_reported(published):
    text, name, stored = published
    path = stored / "ablation.csv"
    original = path.read_text()
    lines = original.splitlines()
    fields = lines[1].split(",")
    fields[3] = "0.123"  # iteration0 of the first level's first seed
    path.write_text("\n".join([lines[0], ",".join(fields), *lines[2:]]) + "\n")
    assert [p for p in block_problems(text, name, stored) if p.startswith("ablation.csv: level 0, seed 0:")]
    path.write_text(original)
    summary = json.loads((stored / "summary.json").read_text())
    summary["levels"][0]["final_mean"] += 0.001
    (stored / "summary.json").write_text(json.dumps(summary))
    assert block_problems(text, name, stored) == ["summary.json differs from what the rows give"]


def test_an_edited_stored_row_is_reported(published):
    """The ablation's numbers come from the runs' rows: an edited normalised return in a results.csv
    no longer gives the stored ablation.csv."""
    text, name, stored = published
    csv = publish.run_dirs(stored)[0] / "results.csv"
    lines = csv.read_text().splitlines()
    col = lines[0].split(",").index("normalized_return")
    fields = lines[1].split(",")
    fields[col] = "0.5"
    csv.write_text("\n".join([lines[0], ",".join(fields), *lines[2:]]) + "\n")
    assert [p for p in block_problems(text, name, stored) if p.startswith("ablation.csv: level 0, seed 0:")]


def test_a_level_without_a_run_or_a_failure_is_reported(published):
    text, name, stored = published
    for p in (publish.run_dirs(stored)[-1]).iterdir():
        p.unlink()
    (publish.run_dirs(stored)[-1] / "config.json").write_text((publish.run_dirs(stored)[0] / "config.json").read_text())
    problems = block_problems(text, name, stored)
    assert any("no rows, and ablation.csv gives no planning failure" in p for p in problems), problems

"""``scripts/publish_quick.py``: a ``planboot reproduce`` table published in ``docs/`` or ``README.md``
is what its stored runs (``docs/runs/NAME/<task>/``) give today. The block between the document's
``<!-- NAME -->`` lines is regenerated (``planboot reproduce --report`` on a scratch copy of the
stored rows) and must be the same text; each task's stored summary.json must be what its rows give,
and nothing but the small files is stored. On a small reproduction: the block is the table of the
run's own summary.md, with its command, commit and CPU kind, and a hand-edited cell, a swapped
label, an edited stored number or an edited row is reported."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot.cpu_kind import kind_label
from planboot.experiments.reproduce import plan_reproduction, reproduce

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "docs" / "runs"
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]


publish = load_script("publish_quick")


def published_blocks() -> list[tuple[Path, str]]:
    """Every (document, block name) whose name is a stored reproduction's (task directories, no
    config.json of its own)."""
    out = []
    for doc in DOCS:
        for name in re.findall(r"^<!-- ([\w.-]+) -->$", doc.read_text(), flags=re.M):
            d = STORE / name
            if d.is_dir() and not (d / "config.json").exists() and any(d.glob("*/config.json")):
                out.append((doc, name))
    return out


def block_problems(text: str, name: str, stored: Path) -> list[str]:
    """What is wrong with block ``name`` of ``text``: [] when it is what the script writes from
    ``stored`` and the stored files are what the script stores, with summaries the rows give."""
    want, problems = publish.generate(stored)
    got = publish.publish_run.current_block(text, name)
    if got is None:
        problems.append(f"no single <!-- {name} --> ... <!-- /{name} --> pair")
    elif got != want:
        wrong = [f"{a!r} published, {b!r} generated" for a, b in zip(got.splitlines(), want.splitlines()) if a != b]
        problems.append(f"block {name} differs from its stored runs': " + " / ".join(wrong[:3] or ["line count"]))
    return problems


BLOCKS = published_blocks()


@pytest.mark.parametrize(("doc", "name"), BLOCKS, ids=[n for _, n in BLOCKS])
def test_every_published_reproduction_block_is_what_its_stored_runs_give(doc, name):
    assert block_problems(doc.read_text(), name, STORE / name) == []


# ------------------------------------------------------------------------------------------------
# The script on a small reproduction
# ------------------------------------------------------------------------------------------------

COMMAND = "planboot reproduce --tasks tball --seeds 2 --iterations 1 --rollouts 2"


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A small reproduction (the t-ball, planner and random, 2 seeds, 1 update of 2 rollouts)."""
    run = tmp_path_factory.mktemp("quick") / "run"
    plan = plan_reproduction(tasks=["tball"], seeds=2, iterations=1, rollouts=2, out=run)
    reproduce(plan, executor="serial", workers=1, log=lambda *a: None)
    return run


@pytest.fixture
def published(small, tmp_path):
    """The small reproduction published into a document: (its text, the block's name, the stored runs)."""
    stored = publish.store_runs(small, tmp_path / "store" / "tiny")
    text = "before\n<!-- tiny -->\nold\n<!-- /tiny -->\nafter\n"
    body, problems = publish.generate(stored, tmp_path / "figure.png")
    assert problems == [] and (tmp_path / "figure.png").stat().st_size > 0
    return publish.publish_run.replace_block(text, "tiny", body), "tiny", stored


def test_the_block_is_the_runs_own_table_with_its_command_commit_and_kind(small, published):
    text, name, stored = published
    assert sorted(p.name for p in stored.iterdir()) == ["tball"]
    assert sorted(p.name for p in (stored / "tball").iterdir()) == sorted(publish.STORED)
    body = publish.publish_run.current_block(text, name)
    own = (small / "summary.md").read_text()
    assert publish.table_of(own) in body and body.startswith("| task | method | seeds |")
    assert len(re.findall(r"^\| tball \| (planner → LWR → PI²-CMA|random → PI²-CMA) \| 2 \|", body, flags=re.M)) == 2
    cfg = json.loads((stored / "tball" / "config.json").read_text())
    assert f"Command: `{COMMAND}`;" in body
    assert f"CPU kind: {kind_label(cfg['provenance']['cpu'])};" in body
    if cfg["provenance"]["git"] is not None:
        assert cfg["provenance"]["git"]["commit"][:10] in body
    assert block_problems(text, name, stored) == []
    assert publish.publish_run.replace_block(text, name, publish.generate(stored)[0]) == text


def test_a_hand_edited_cell_is_reported(published):
    text, name, stored = published
    body = publish.publish_run.current_block(text, name)
    cell = re.search(r"\| (-?\d\.\d{3}) ± \d\.\d{3} \(it", body).group(1)
    edited = cell[:-1] + str((int(cell[-1]) + 1) % 10)
    problems = block_problems(text.replace(body, body.replace(f"| {cell} ±", f"| {edited} ±", 1)), name, stored)
    assert len(problems) == 1 and problems[0].startswith(f"block {name} differs") and edited in problems[0]


def test_a_swapped_label_is_reported(published):
    text, name, stored = published
    body = publish.publish_run.current_block(text, name)
    a, b = "| tball | planner → LWR → PI²-CMA |", "| tball | random → PI²-CMA |"
    assert body.count(a) == 1 and body.count(b) == 1
    swapped = body.replace(a, "@").replace(b, a).replace("@", b)
    assert block_problems(text.replace(body, swapped), name, stored)


def test_an_edited_stored_summary_or_an_extra_file_is_reported(published):
    text, name, stored = published
    path = stored / "tball" / "summary.json"
    summary = json.loads(path.read_text())
    summary["tball/random"]["final_mean"] += 0.001
    path.write_text(json.dumps(summary))
    problems = block_problems(text, name, stored)
    assert problems and all(p.startswith("tball/summary.json: tball/random.final_mean:") for p in problems)
    (stored / "tball" / "demo.npz").write_bytes(b"")
    assert any(p.startswith("tball/: ['demo.npz']") for p in block_problems(text, name, stored))


def test_an_edited_stored_row_moves_the_block(published):
    """The block is computed from the rows, not copied from a summary."""
    text, name, stored = published
    csv = stored / "tball" / "results.csv"
    lines = csv.read_text().splitlines()
    header = lines[0].split(",")
    col = header.index("normalized_return")
    i = next(k for k, x in enumerate(lines[1:], 1) if x.split(",")[header.index("iteration")] == "1")
    fields = lines[i].split(",")
    fields[col] = "0.5" if fields[col] != "0.5" else "0.25"
    lines[i] = ",".join(fields)
    csv.write_text("\n".join(lines) + "\n")
    assert any(p.startswith(f"block {name} differs") for p in block_problems(text, name, stored))


def test_the_command_is_reconstructed_from_the_configs():
    def cfgs(**kw):
        return {e.task.name: {"experiment": e.to_dict()} for e in plan_reproduction(**kw).experiments}

    assert publish.command(cfgs(quick=True)) == "planboot reproduce --quick"
    assert publish.command(cfgs(quick=True, engine="mujoco")) == "planboot reproduce --quick --engine mujoco"
    assert publish.command(cfgs()) == "planboot reproduce"
    assert publish.command(cfgs(tasks=["drawer"], seeds=5, rollouts=4, overrides=["pi2cma.eliteness=5"])) == (
        "planboot reproduce --tasks drawer --seeds 5 --rollouts 4 --set pi2cma.eliteness=5"
    )
    with pytest.raises(SystemExit):
        publish.command(cfgs(tasks=["drawer"], baselines=["ppo"]))

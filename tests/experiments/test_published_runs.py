"""Every ``planboot run`` table published in ``docs/`` and ``README.md`` by ``scripts/publish_run.py``
is what its stored run directory (``docs/runs/NAME/``) gives today: the block between the document's
``<!-- NAME -->`` lines is regenerated from the stored rows and config.json and must be the same
text, and the stored summary.json must be what the rows give. A hand-edited cell, a swapped label
or an edited stored number fails."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.tasks.spec import load_task

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "docs" / "runs"
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
# docs/tasks.md's runs (the drawer's first command, the t-ball's), docs/concepts.md's ridge-fit planner
# arms and docs/engines.md's first learning runs on MuJoCo; a DMP task's numbers hold on every CPU
# kind, an MLP task's (the microwaves) on the kind its provenance line names (torch's MKL)
EXPECTED = {
    "drawer",
    "drawer-mujoco",
    "drawer-ridge",
    "microwave-avx512-openblas-haswell",
    "microwave-near-avx512-openblas-haswell",
    "microwave-mujoco",
    "tball",
    "tball-mujoco",
    "tball-ridge",
}
# stored and not published: the same command as a published run, on another CPU kind, whose rows
# must be the published run's (the proof that the published table holds on both kinds)
OTHER_KIND = {"drawer-openblas-skylakex": "drawer"}
DRAWER = "planboot run drawer --init planner,random --seeds 3 --iterations 30 --rollouts 10"


publish = load_script("publish_run")


def published_blocks() -> list[tuple[Path, str]]:
    """Every (document, block name) whose name is a stored run directory's (one with a config.json;
    the reproductions and ablations stored beside them are their scripts' and tests')."""
    out = []
    for doc in DOCS:
        for name in re.findall(r"^<!-- ([\w.-]+) -->$", doc.read_text(), flags=re.M):
            if (STORE / name / "config.json").is_file():
                out.append((doc, name))
    return out


def block_problems(text: str, name: str, stored: Path) -> list[str]:
    """What is wrong with the block ``name`` of a document's ``text``, generated from ``stored``: []
    when it is what ``scripts/publish_run.py`` writes from it and the stored summary.json is what
    the stored rows give."""
    problems = [f"{stored}/summary.json: {p}" for p in publish.summary_problems(stored)]
    got, want = publish.current_block(text, name), publish.block(stored)
    if got is None:
        problems.append(f"no single <!-- {name} --> ... <!-- /{name} --> pair")
    elif got != want:
        wrong = [f"{a!r} published, {b!r} generated" for a, b in zip(got.splitlines(), want.splitlines()) if a != b]
        problems.append(f"block {name} differs from its stored run's: " + " / ".join(wrong[:3] or ["line count"]))
    return problems


BLOCKS = published_blocks()


@pytest.mark.parametrize(("doc", "name"), BLOCKS, ids=[n for _, n in BLOCKS])
def test_every_published_run_block_is_what_its_stored_run_gives(doc, name):
    assert block_problems(doc.read_text(), name, STORE / name) == []


def test_each_stored_run_is_published_once_and_holds_only_what_its_table_needs():
    names = [n for _, n in BLOCKS]
    assert EXPECTED <= set(names) and len(names) == len(set(names)) and not set(OTHER_KIND) & set(names)
    stored = sorted(p.name for p in STORE.iterdir() if (p / "config.json").is_file())
    assert stored == sorted(names + list(OTHER_KIND))
    for name in names + list(OTHER_KIND):
        assert sorted(p.name for p in (STORE / name).iterdir()) == sorted(publish.STORED), name
        assert publish.summary_problems(STORE / name) == [], name


def test_the_drawer_table_names_its_command_its_commit_and_its_kind():
    text = (REPO / "docs" / "tasks.md").read_text()
    body = publish.current_block(text, "drawer")
    cfg = json.loads((STORE / "drawer" / "config.json").read_text())
    kind = publish.kind_label(cfg["provenance"]["cpu"])
    assert f"Command: `{DRAWER}`" in body and f"CPU kind: {kind};" in body
    assert cfg["provenance"]["git"]["commit"][:10] in body and not cfg["provenance"]["git"]["dirty"]


@pytest.mark.parametrize(("other", "name"), OTHER_KIND.items())
def test_a_dmp_table_is_the_same_on_another_cpu_kind(other, name):
    """The other kind's run of the same command, at the same clean commit, gave the same rows digit for
    digit (in the order its workers finished them), and so the same table (but the planning wall time
    in its demonstrations line)."""
    a, b = STORE / name, STORE / other
    ca, cb = (json.loads((d / "config.json").read_text()) for d in (a, b))
    assert publish.command(ca) == publish.command(cb) == DRAWER
    for c in (ca, cb):
        c["experiment"]["task"].pop("path", None)  # the task file's path: the checkout it ran in
    assert ca["experiment"] == cb["experiment"] and ca["versions"] == cb["versions"]
    assert ca["provenance"]["git"] == cb["provenance"]["git"] and not ca["provenance"]["git"]["dirty"]
    assert not ca.get("resumed") and not cb.get("resumed")
    assert ca["provenance"]["cpu"] != cb["provenance"]["cpu"]
    rows = [(d / "results.csv").read_text().splitlines() for d in (a, b)]
    assert rows[0][0] == rows[1][0] and sorted(rows[0][1:]) == sorted(rows[1][1:]) and len(rows[0]) == 187

    def table(stored):
        lines = publish.block(stored).splitlines()[:-1]  # the provenance line names the kind and the directory
        return [re.sub(r"planning \d+\.\d s", "planning _ s", line) for line in lines]

    assert table(a) == table(b)


@pytest.fixture
def copy(tmp_path):
    """A copy of the drawer's stored run and of tasks.md, to edit."""
    name = "drawer"
    stored = tmp_path / name
    shutil.copytree(STORE / name, stored)
    text = (REPO / "docs" / "tasks.md").read_text()
    text = publish.replace_block(text, name, publish.block(stored))  # its provenance line names the copy
    assert block_problems(text, name, stored) == []
    return text, name, stored


def test_a_hand_edited_cell_is_reported(copy):
    text, name, stored = copy
    body = publish.current_block(text, name)
    cell = re.search(r"\d\.\d{3} ± \d\.\d{3}", body).group()
    edited = cell[:4] + str((int(cell[4]) + 1) % 10) + cell[5:]
    assert block_problems(text.replace(body, body.replace(cell, edited, 1)), name, stored)


def test_a_swapped_label_is_reported(copy):
    text, name, stored = copy
    body = publish.current_block(text, name)
    swapped = body.replace("planner → LWR → PI²-CMA", "@").replace("random → PI²-CMA", "planner → LWR → PI²-CMA")
    assert block_problems(text.replace(body, swapped.replace("@", "random → PI²-CMA")), name, stored)


def test_an_edited_stored_row_or_summary_is_reported(copy):
    text, name, stored = copy
    summary = json.loads((stored / "summary.json").read_text())
    summary["drawer/random"]["final_mean"] += 0.001
    (stored / "summary.json").write_text(json.dumps(summary))
    assert any("final_mean" in p for p in block_problems(text, name, stored))
    (stored / "summary.json").write_text(json.dumps({k: v for k, v in summary.items() if k != "drawer/random"}))
    assert block_problems(text, name, stored)


def test_a_stored_run_whose_checkout_is_gone_is_regenerated(tmp_path):
    """config.json names the task file of the checkout that ran it; where that checkout is gone (a
    removed worktree, a fresh clone elsewhere) the built-in task's assets are this package's."""
    stored = tmp_path / "drawer"
    shutil.copytree(STORE / "drawer", stored)
    cfg = json.loads((stored / "config.json").read_text())
    cfg["experiment"]["task"]["path"] = str(tmp_path / "gone" / "src" / "planboot" / "tasks" / "drawer.toml")
    (stored / "config.json").write_text(json.dumps(cfg))
    assert publish.summary_problems(stored) == []
    assert publish.regenerated_summary(stored) == publish.regenerated_summary(STORE / "drawer")


def test_the_command_is_reconstructed_from_config_json():
    cfg = json.loads((STORE / "drawer" / "config.json").read_text())
    assert publish.command(cfg) == DRAWER
    exp = dict(cfg["experiment"], overrides=["pi2cma.sigma=0.5"], inits=["random"], seeds=[0])
    exp["task"] = dict(exp["task"], sim=dict(exp["task"]["sim"], engine="mujoco"))
    assert publish.command({"experiment": exp}) == (
        "planboot run drawer --init random --seeds 1 --iterations 30 --rollouts 10 "
        "--set pi2cma.sigma=0.5 --engine mujoco"
    )


def test_the_script_publishes_a_run_and_regenerates_it_unchanged(tmp_path):
    """A fresh run published into a document: its table is the one the run printed, its line names
    the command, the commit and the kind of its config.json; publishing again changes nothing; a
    document without the markers is refused."""
    run = tmp_path / "run"
    exp = make_experiment(load_task("tball"), ["random"], seeds=1, iterations=2, rollouts=2)
    run_experiment(exp, run, workers=1, executor="serial", log=lambda *a: None)
    doc = tmp_path / "doc.md"
    doc.write_text("before\n<!-- tiny -->\nold\n<!-- /tiny -->\nafter\n")
    store = tmp_path / "store"
    stored = publish.store_run(run, store / "tiny")
    assert sorted(p.name for p in stored.iterdir()) == sorted(publish.STORED)
    doc.write_text(publish.replace_block(doc.read_text(), "tiny", publish.block(stored)))
    text = doc.read_text()
    assert text.startswith("before\n<!-- tiny -->\n```\ntask ") and text.endswith("<!-- /tiny -->\nafter\n")
    summary = json.loads((run / "summary.json").read_text())
    assert publish.format_summary(summary) in text
    cfg = json.loads((run / "config.json").read_text())
    assert "`planboot run tball --init random --seeds 1 --iterations 2 --rollouts 2`" in text
    assert publish.kind_label(cfg["provenance"]["cpu"]) in text
    if cfg["provenance"]["git"] is not None:
        assert cfg["provenance"]["git"]["commit"][:10] in text
    assert block_problems(text, "tiny", stored) == []
    assert publish.replace_block(text, "tiny", publish.block(stored)) == text
    with pytest.raises(SystemExit):
        publish.replace_block("no markers\n", "tiny", "x\n")

"""Every random-baseline sweep table published by ``scripts/publish_sweep.py`` is what its stored cells
(``docs/sweeps/NAME/<cell>/``) give today: the block between the document's ``<!-- NAME -->`` lines
is regenerated from the stored rows and config.json and must be the same text, each stored
summary.json must be what its rows give, and the row marked as the task file's must be the task
file's settings today. A hand-edited cell, an edited stored row or a moved default fails."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest
from repo_scripts import load_script

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "docs" / "sweeps"
DOC = REPO / "docs" / "random_baselines.md"
# the sweeps docs/random_baselines.md publishes (the MLP task's digits are its CPU kind's)
EXPECTED = {"random-drawer", "random-microwave-avx512-openblas-haswell", "random-tball"}


publish = load_script("publish_sweep")


def published_blocks() -> list[str]:
    """The names of DOC's blocks that are stored sweeps (``docs/sweeps/NAME/`` holding cell runs)."""
    names = re.findall(r"^<!-- ([\w.-]+) -->$", DOC.read_text(), flags=re.M)
    return [n for n in names if (STORE / n).is_dir() and publish.cells(STORE / n)]


def block_problems(text: str, name: str, stored: Path, summaries: bool = True) -> list[str]:
    """What is wrong with the block ``name`` of a document's ``text``, generated from ``stored``: []
    when it is what ``scripts/publish_sweep.py`` writes from it and (``summaries``) each stored
    summary.json is what its cell's rows give (recomputing them costs a bootstrap per cell)."""
    cells = publish.cells(stored) if summaries else []
    problems = [f"{c.name}/summary.json: {p}" for c in cells for p in publish.publish_run.summary_problems(c)]
    got, want = publish.current_block(text, name), publish.block(stored)
    if got is None:
        problems.append(f"no single <!-- {name} --> ... <!-- /{name} --> pair")
    elif got != want:
        wrong = [f"{a!r} published, {b!r} generated" for a, b in zip(got.splitlines(), want.splitlines()) if a != b]
        problems.append(f"block {name} differs from its stored cells': " + " / ".join(wrong[:3] or ["line count"]))
    return problems


BLOCKS = published_blocks()


def test_the_expected_sweeps_are_published():
    assert set(BLOCKS) == EXPECTED


@pytest.mark.parametrize("name", BLOCKS)
def test_every_published_sweep_block_is_what_its_stored_cells_give(name):
    assert block_problems(DOC.read_text(), name, STORE / name) == []
    stored = sorted(p.name for c in publish.cells(STORE / name) for p in c.iterdir())
    assert stored == sorted(publish.publish_run.STORED * len(publish.cells(STORE / name)))


@pytest.mark.parametrize("name", BLOCKS)
def test_one_row_is_marked_as_the_task_files_settings(name):
    body = publish.current_block(DOC.read_text(), name)
    assert body.count("(the task file's)") == 1


@pytest.fixture
def copy(tmp_path):
    """A copy of the drawer sweep's stored cells and of the document, to edit."""
    name = "random-drawer"
    stored = tmp_path / name
    shutil.copytree(STORE / name, stored)
    text = publish.replace_block(DOC.read_text(), name, publish.block(stored))  # its line names the copy
    assert block_problems(text, name, stored, summaries=False) == []
    return text, name, stored


def test_a_hand_edited_cell_is_reported(copy):
    text, name, stored = copy
    body = publish.current_block(text, name)
    cell = re.search(r"\d\.\d{3} ± \d\.\d{3}", body).group()
    edited = cell[:4] + str((int(cell[4]) + 1) % 10) + cell[5:]
    assert block_problems(text.replace(body, body.replace(cell, edited, 1)), name, stored, summaries=False)


def test_an_edited_stored_row_is_reported(copy):
    """A final row's normalised return edited in a stored results.csv: the table is not what it gives."""
    text, name, stored = copy
    cell = publish.cells(stored)[0]
    lines = (cell / "results.csv").read_text().splitlines(keepends=True)
    head = lines[0].rstrip("\n").split(",")
    col, it = head.index("normalized_return"), head.index("iteration")
    last = max(int(line.split(",")[it]) for line in lines[1:])
    i = next(i for i, line in enumerate(lines) if i and int(line.split(",")[it]) == last)
    fields = lines[i].rstrip("\n").split(",")
    fields[col] = repr(float(fields[col]) + 0.01)
    lines[i] = ",".join(fields) + "\n"
    (cell / "results.csv").write_text("".join(lines))
    assert block_problems(text, name, stored, summaries=False)
    assert publish.publish_run.summary_problems(cell)


def test_a_moved_default_moves_the_mark(copy, monkeypatch):
    """The mark is the task file's settings today: with another default it is on no row (or another)."""
    text, name, stored = copy
    real = publish.load_task
    monkeypatch.setattr(
        publish, "load_task", lambda n, o=(): real(n, o) if o else real(n, ["dmp.random_goal_std=0.77"])
    )
    assert block_problems(text, name, stored, summaries=False)


def _sweep_random():
    return load_script("sweep_random")


def test_a_sweep_cell_is_planboot_runs_random_arm_with_its_keys_set():
    """Each cell is ``planboot run TASK --init random --set KEY=V ...``: the keys of the default grids
    are task-file keys today (``pi2cma.random_weight_std``, not the old ``search.`` spelling) and
    are recorded as the run's overrides, which publish_run's command reconstructs."""
    sweep = _sweep_random()
    for name, policy in [("drawer", "dmp"), ("microwave", "mlp")]:
        values = {k: v[-1] for k, v in sweep.GRIDS[policy].items()}
        exp = sweep.cell_experiment(name, values, seeds=2, iterations=3)
        for key, v in values.items():
            table, field = key.split(".")
            assert getattr(getattr(exp.task, table), field) == v
        assert (exp.inits, exp.seeds, exp.iterations) == (("random",), (0, 1), 3)
        cmd = publish.publish_run.command({"experiment": exp.to_dict()})
        assert cmd.startswith(f"planboot run {name} --init random --seeds 2 --iterations 3 ")
        assert all(f"--set {k}={v:g}" in cmd for k, v in values.items())

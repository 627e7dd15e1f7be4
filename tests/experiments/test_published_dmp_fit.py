"""docs/concepts.md's DMP-fit table (``<!-- dmp-fit-rmse -->``) is what ``scripts/publish_dmp_fit.py``
computes today from the built-in tasks, on the CPU kind the table names; and the drawer's is the task
of docs/tasks.md's published drawer run, so its seed 0 planned the table's demo."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot.cpu_kind import cpu_kind, kind_label
from planboot.io import jsonable
from planboot.tasks.spec import load_task, upgrade_task_dict

REPO = Path(__file__).resolve().parents[2]
STORE = REPO / "docs" / "runs"


publish = load_script("publish_dmp_fit")


def published() -> str:
    text = (REPO / "docs" / "concepts.md").read_text()
    start, end = f"<!-- {publish.BLOCK} -->\n", f"<!-- /{publish.BLOCK} -->\n"
    assert text.count(start) == 1 and text.count(end) == 1
    return text.split(start, 1)[1].split(end, 1)[0]


def test_the_fit_table_is_what_the_script_computes_on_its_cpu_kind():
    body = published()
    kind = re.search(r"CPU kind: ([^;]+);", body).group(1)
    if kind != kind_label(cpu_kind()):
        pytest.skip(f"the table's digits are {kind}'s; this machine is {kind_label(cpu_kind())}")
    assert body == publish.block()
    rows = re.findall(r"^\| (drawer|t-ball) \| (lwr|ridge) \| (\S+) \| (\S+) \|$", body, flags=re.M)
    assert [(t, f) for t, f, _, _ in rows] == [(t, f) for t in publish.TASKS for f in publish.FITS]


def test_the_drawer_row_is_the_published_drawer_runs_task():
    assert publish.TASKS["drawer"] == "drawer"
    # read as every stored run is (the keys of a newer version filled in as the run had them)
    stored = upgrade_task_dict(json.loads((STORE / "drawer" / "config.json").read_text())["experiment"]["task"])
    built = json.loads(json.dumps(load_task("drawer").to_dict(), default=jsonable))
    for task in (stored, built):  # the task file's path: the checkout it ran in
        task.pop("path")
    assert stored == built and stored["dmp"]["fit"] == "lwr"

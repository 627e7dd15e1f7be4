"""docs/concepts.md's DMP-fit table (``<!-- dmp-fit-rmse -->``) is what ``scripts/publish_dmp_fit.py``
computes today from the stored runs' tasks, on the CPU kind the table names; and the LWR runs it is
compared with (docs/tasks.md's) are the same tasks but for the fit, so seed 0 plans one demo in both."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import pytest

from planboot.cpu_kind import cpu_kind, kind_label

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "scripts" / "publish_dmp_fit.py"
STORE = REPO / "docs" / "runs"
# each ridge run of the table and the LWR run of docs/tasks.md it is set beside
PAIRS = {
    "drawer-ridge-avx512-openblas-haswell": "drawer",
    "tball-ridge-avx512-openblas-haswell": "tball-avx512-openblas-haswell",
}


def _load():
    spec = importlib.util.spec_from_file_location("publish_dmp_fit", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


publish = _load()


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
    assert [(t, f) for t, f, _, _ in rows] == [(t, f) for t in publish.RUNS for f in publish.FITS]


def test_the_ridge_and_lwr_runs_differ_only_in_the_fit():
    assert set(publish.RUNS.values()) == set(PAIRS)
    for ridge, lwr in PAIRS.items():
        a, b = (json.loads((STORE / n / "config.json").read_text())["experiment"] for n in (ridge, lwr))
        assert (a["task"]["dmp"]["fit"], b["task"]["dmp"]["fit"]) == ("ridge", "lwr")
        a["task"]["dmp"]["fit"] = "lwr"
        for exp in (a, b):  # the task file's path: the checkout each ran in
            exp["task"].pop("path", None)
        assert a["task"] == b["task"] and a["seeds"] == b["seeds"] and a["iterations"] == b["iterations"]
        assert a["overrides"] == ["dmp.fit=ridge"] and not b.get("overrides")
        assert a["inits"] == ["planner"] and "planner" in b["inits"]

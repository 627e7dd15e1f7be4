"""Publish docs/engines.md's FrankaKitchen table, generated from the published kitchen reproduction.

    python scripts/publish_kitchen.py [DOC]

Reads ``docs/reproduction_kitchen/`` (its ``summary.json`` and each task's ``config.json``, which
``tests/experiments/test_published_reproduction.py`` checks against the rows beside them) and
writes between DOC's (default ``docs/engines.md``) ``<!-- kitchen-tasks -->`` and
``<!-- /kitchen-tasks -->`` lines one row per task: the goal, how far the planner's demo moved the
object when executed in the suite's env (the planner arm's ``bootstrap`` block, over the seeds),
the planner arm's normalised return and object at iteration 0 and at the end, its suite success,
and the best final mean and the successes of every other arm. Under the table one line names the
source, the commit and the CPU kind the runs' ``config.json`` record (``provenance``), and the
commands (its ``COMMAND.md``). Nothing is run. ``tests/experiments/test_published_kitchen.py``
regenerates the block and fails on any difference.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

from planboot.experiments.reproduce import SUITE_TASKS

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "engines.md"
SOURCE = REPO / "docs" / "reproduction_kitchen"
BLOCK = "kitchen-tasks"
REFERENCE = "planner"


def _publish_run():
    """scripts/publish_run.py, for its block helpers (the markers, the sessions of a config.json)."""
    spec = importlib.util.spec_from_file_location("publish_run", Path(__file__).with_name("publish_run.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


publish_run = _publish_run()


def _percent_range(values: list[float]) -> str:
    lo, hi = round(100 * min(values)), round(100 * max(values))
    return f"{lo} %" if lo == hi else f"{lo}-{hi} %"


def _successes(arm: dict) -> tuple[int, int]:
    n = int(arm["n_final"])
    return round(arm["final_success_rate"] * n), n


def rows(source: Path = SOURCE) -> list[str]:
    """The table's lines (header included), from ``source``'s summary.json and config.json files."""
    summary = json.loads((source / "summary.json").read_text())
    tasks = [t for t in SUITE_TASKS["kitchen"] if t in summary["tasks"]]
    if sorted(tasks) != sorted(summary["tasks"]):
        raise SystemExit(f"{source}: tasks {sorted(summary['tasks'])}, expected those of {SUITE_TASKS['kitchen']}")
    first = summary["tasks"][tasks[0]]
    ref_label = first["arms"][f"{tasks[0]}/{REFERENCE}"]["method"]
    others = [i for i in first["inits"] if i != REFERENCE]
    out = [
        f"| task (goal q_O*) | demo executed, of the way | {ref_label}: iteration 0 → final | object, "
        f"{REFERENCE}: 0 → final | suite success, {REFERENCE} | other arms ({', '.join(others)}): "
        "highest final mean | suite success, other arms |",
        "|---|---|---|---|---|---|---|",
    ]
    for name in tasks:
        t = summary["tasks"][name]
        if [i for i in t["inits"] if i != REFERENCE] != others:
            raise SystemExit(f"{name}: arms {t['inits']}, the first task's are {first['inits']}")
        goal = json.loads((source / name / "config.json").read_text())["experiment"]["task"]["object"]["goal"]
        ref = t["arms"][f"{name}/{REFERENCE}"]
        progress = [s["executed_progress_min"] for s in ref["bootstrap"]["per_seed"]]
        progress += [s["executed_progress_max"] for s in ref["bootstrap"]["per_seed"]]
        won, n = _successes(ref)
        arms = [t["arms"][f"{name}/{i}"] for i in others]
        other_won = [_successes(a) for a in arms]
        out.append(
            f"| {name} ({goal:g}) | {_percent_range(progress)} "
            f"| {ref['iteration0_mean']:.3f} → {ref['final_mean']:.3f} ± {ref['final_se']:.3f} (it {ref['final_iteration']}) "
            f"| {ref['iteration0_object_mean']:.3f} → {ref['final_object_mean']:.3f} | {won} of {n} "
            f"| {max(a['final_mean'] for a in arms):.3f} "
            f"| {sum(w for w, _ in other_won)} of {sum(m for _, m in other_won)} |"
        )
    return out


def provenance_line(source: Path = SOURCE) -> str:
    """The line under the table: the source, the commit(s) and the CPU kind(s) its runs record."""
    summary = json.loads((source / "summary.json").read_text())
    runs, unrecorded = [], set()
    for name in sorted(summary["tasks"]):
        cfg = json.loads((source / name / "config.json").read_text())
        # arms carried from an earlier publication (scripts/carry_arms.py) with no provenance of their own
        unrecorded |= {a for a, c in (cfg.get("carried_arms") or {}).items() if not c.get("provenance")}
        runs += publish_run.sessions(cfg)
    commits, kinds = publish_run.commits_and_kinds(runs)
    where = publish_run.repo_relative(source)
    if unrecorded and commits:
        commits[-1] += f" (the arms {', '.join(sorted(unrecorded))}: not recorded, carried)"
    return (
        f"Commands: `{where}/COMMAND.md`; commit {', '.join(commits) or 'not recorded in its config.json files'}; "
        f"CPU kind: {' and '.join(kinds) or 'not recorded'}; generated from `{where}/` (summary.json, each task's "
        "config.json) by `scripts/publish_kitchen.py`."
    )


def block(source: Path = SOURCE) -> str:
    """What goes between the document's markers: the table and the line under it."""
    return "\n".join(rows(source)) + f"\n\n{provenance_line(source)}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("doc", type=Path, nargs="?", default=DOC)
    ap.add_argument("--source", type=Path, default=SOURCE, help=f"a published reproduction (default {SOURCE})")
    args = ap.parse_args()
    args.doc.write_text(publish_run.replace_block(args.doc.read_text(), BLOCK, block(args.source)))
    print(f"wrote {args.doc} ({BLOCK}) from {args.source}")


if __name__ == "__main__":
    main()

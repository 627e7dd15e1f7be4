"""Publish docs/metaworld.md's fixed-scene table, generated from the stored Meta-World runs.

    python scripts/publish_metaworld.py [DOC] [--store RUN_DIRS --experts DIR]

With ``--store``, first copies each ``RUN_DIRS/metaworld-TASK`` run's ``config.json``,
``results.csv`` and ``summary.json``, and ``DIR/TASK.json`` (``scripts/metaworld_expert.py``'s record
of the scripted policy: its success in the wrapped env and on the suite's env stepped bare), into
``docs/metaworld_runs/metaworld-TASK/`` (nothing else: no checkpoints, no demonstrations). Then
writes between DOC's (default ``docs/metaworld.md``) ``<!-- metaworld-fixed -->`` and
``<!-- /metaworld-fixed -->`` lines one row per task, from the stored files alone: how far the
planner's demo moved the object when executed in the suite's env; for each arm (planner, random,
expert: the scripted policy's recording through the same fit and search, ``--init demo:FILE``) the
suite's success at iteration 0 and at the end (seeds that reached it, of the seeds), the final
normalised return (mean ± s.e. over seeds) and the median episodes to a normalised return of 0.8
(``summary.json``'s ``samples_to_threshold``, with the seeds that reached it); and
how far the expert's recording moved the object when executed; and the scripted policy's own
success, in the wrapped env as recorded and on the suite's env stepped bare (the ceiling). The success columns are the
suite's (``info["success"]`` at some step of the episode). Under the table one line names the
commands (``docs/metaworld_runs/COMMAND.md``), the commit(s) and the CPU kind(s) the runs'
``config.json`` record. ``tests/experiments/test_published_metaworld.py`` regenerates the block and
fails on any difference.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import shutil
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "metaworld.md"
SOURCE = REPO / "docs" / "metaworld_runs"
BLOCK = "metaworld-fixed"
TASKS = ("drawer-open", "door-open", "window-open", "faucet-open", "lever-pull", "handle-pull")
ARMS = (("planner", "planner"), ("random", "random"), ("demo", "expert"))  # (init, column label)
STORED = ("config.json", "results.csv", "summary.json")


def _publish_run():
    """scripts/publish_run.py, for its block helpers (the markers, the sessions of a config.json)."""
    spec = importlib.util.spec_from_file_location("publish_run", Path(__file__).with_name("publish_run.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


publish_run = _publish_run()


def store(runs: Path, experts: Path, dest: Path = SOURCE) -> None:
    """Copy the stored files of each task's run and expert record into ``dest``."""
    for t in TASKS:
        out = dest / f"metaworld-{t}"
        out.mkdir(parents=True, exist_ok=True)
        for f in STORED:
            shutil.copyfile(runs / f"metaworld-{t}" / f, out / f)
        shutil.copyfile(experts / f"{t}.json", out / "expert.json")


def _successes(rows: list[dict], init: str, iteration: int) -> str:
    got = [int(r["success"]) for r in rows if r["init"] == init and int(r["iteration"]) == iteration]
    return f"{sum(got)}/{len(got)}"


def rows(source: Path = SOURCE) -> list[str]:
    """The table's lines (header included), from the stored files."""
    head = ["task (goal q_O*)", "planner demo executed, of the way"]
    for _, label in ARMS:
        head += [
            f"{label}: suite success, it 0 → final",
            f"{label}: final return",
            f"{label}: episodes to return 0.8 (median, seeds)",
        ]
    head += ["expert recording executed, of the way", "scripted policy alone: suite success, recorded / bare env"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for t in TASKS:
        d = source / f"metaworld-{t}"
        name = f"metaworld-{t}"
        summary = json.loads((d / "summary.json").read_text())
        goal = json.loads((d / "config.json").read_text())["experiment"]["task"]["object"]["goal"]
        with open(d / "results.csv", newline="") as fh:
            results = list(csv.DictReader(fh))
        expert = json.loads((d / "expert.json").read_text())
        planner = summary[f"{name}/planner"]
        progress = [s["executed_progress_min"] for s in planner["bootstrap"]["per_seed"]]
        lo, hi = round(100 * min(progress)), round(100 * max(progress))
        cells = [f"{name} ({goal:g})", f"{lo} %" if lo == hi else f"{lo}-{hi} %"]
        for init, _ in ARMS:
            arm = summary[f"{name}/{init}"]
            last = int(arm["final_iteration"])
            reach = arm["samples_to_threshold"]
            to80 = (
                f"{reach['median_episodes']:g} ({reach['reached']}/{reach['seeds']})"
                if reach.get("median_episodes") is not None
                else f"not reached (0/{reach['seeds']})"
            )
            cells += [
                f"{_successes(results, init, 0)} → {_successes(results, init, last)}",
                f"{arm['final_mean']:.3f} ± {arm['final_se']:.3f}",
                to80,
            ]
        rec = [s["executed_progress_min"] for s in summary[f"{name}/demo"]["bootstrap"]["per_seed"]]
        lo, hi = round(100 * min(rec)), round(100 * max(rec))
        c = expert["ceiling"]
        bare = f"yes (step {c['first_success_step']})" if c["success"] else "no"
        cells += [
            f"{lo} %" if lo == hi else f"{lo}-{hi} %",
            f"{'yes' if expert['recorded_success'] else 'no'} / {bare}",
        ]
        out.append("| " + " | ".join(cells) + " |")
    return out


def provenance_line(source: Path = SOURCE) -> str:
    """The line under the table: the commands, the commit(s) and the CPU kind(s) the runs record."""
    runs = []
    for t in TASKS:
        runs += publish_run.sessions(json.loads((source / f"metaworld-{t}" / "config.json").read_text()))
    commits, kinds = publish_run.commits_and_kinds(runs)
    where = publish_run.repo_relative(source)
    return (
        f"Success columns: the suite's own (`info['success']` at some step of the episode). Commands: "
        f"`{where}/COMMAND.md`; commit {', '.join(commits) or 'not recorded'}; CPU kind: "
        f"{' and '.join(kinds) or 'not recorded'}; generated from `{where}/` by `scripts/publish_metaworld.py`."
    )


def block(source: Path = SOURCE) -> str:
    """What goes between the document's markers: the table and the line under it."""
    return "\n".join(rows(source)) + f"\n\n{provenance_line(source)}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("doc", type=Path, nargs="?", default=DOC)
    ap.add_argument("--store", type=Path, help="the run directories (metaworld-TASK each) to store first")
    ap.add_argument("--experts", type=Path, help="scripts/metaworld_expert.py's TASK.json files (with --store)")
    args = ap.parse_args()
    if args.store is not None:
        if args.experts is None:
            raise SystemExit("--store needs --experts")
        store(args.store, args.experts)
    args.doc.write_text(publish_run.replace_block(args.doc.read_text(), BLOCK, block()))
    print(f"wrote {args.doc} ({BLOCK}) from {SOURCE}")


if __name__ == "__main__":
    main()

"""Publish docs/metaworld.md's fixed-scene tables, generated from the published Meta-World reproduction.

    python scripts/publish_metaworld.py [DOC]

Reads ``docs/reproduction_metaworld/`` (``planboot reproduce --suite metaworld``, copied there by
``scripts/publish_reproduction.py``; ``tests/experiments/test_published_reproduction.py`` recomputes
its summary.json from the rows beside it) and writes two blocks into DOC (default
``docs/metaworld.md``):

* ``<!-- metaworld-fixed -->``: one row per task. The goal; how far the planner's demonstration moved
  the object when executed in the suite's env (the planner arm's ``bootstrap`` block, over the
  seeds); for every arm the suite's success at iteration 0 and at the end (seeds that succeeded, of
  the seeds: ``results.csv``'s ``success`` column, the suite's ``info["success"]``); the planner's
  final normalised return (IQM with its 95 % bootstrap CI); and the planner against random
  (``experiments.stats.verdict``: Welch, Mann-Whitney, P(improvement)). Under it, the issue's bar,
  counted from the same rows: the tasks where the planner reached the suite's success in at least
  4 of 5 seeds.
* ``<!-- metaworld-expert -->``: the planner's demonstrations against the suite's scripted experts
  (the ``expert`` arm: a scripted policy's recording through the same fit and search). Per task: the
  scripted policy's own success (recorded in the wrapped env / on the suite's env stepped bare, the
  ceiling) and how far its recording moved the object when executed; per arm the final suite
  success, the episodes to an 80 % success rate over seeds (``experiments.stats.episodes_to_success_rate``
  of the rows) and the
  final IQM [95 % CI]; P(planner > expert) with its CI and the verdict.

Under each table one line names the commands (``COMMAND.md``), the commit(s) and the CPU kind(s)
the runs' ``config.json`` record. Nothing is run. ``tests/experiments/test_published_metaworld.py``
regenerates both blocks and fails on any difference.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

from planboot.experiments.reproduce import SUITE_TASKS
from planboot.experiments.stats import episodes_to_success_rate, estimate_text, verdict
from planboot.experiments.store import RunStore

REPO = Path(__file__).resolve().parents[1]
DOC = REPO / "docs" / "metaworld.md"
SOURCE = REPO / "docs" / "reproduction_metaworld"
BLOCKS = ("metaworld-fixed", "metaworld-expert")
REFERENCE = "planner"
BAR = (4, 5)  # the bar: the suite's success in at least 4 of 5 seeds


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


def _load(source: Path) -> tuple[dict, list[str]]:
    summary = json.loads((source / "summary.json").read_text())
    tasks = [t for t in SUITE_TASKS["metaworld"] if t in summary["tasks"]]
    if sorted(tasks) != sorted(summary["tasks"]):
        raise SystemExit(f"{source}: tasks {sorted(summary['tasks'])}, expected those of {SUITE_TASKS['metaworld']}")
    return summary, tasks


def successes(rows: list[dict], init: str, iteration: int) -> tuple[int, int]:
    """(seeds whose evaluation at ``iteration`` reached the suite's success, seeds with that row)."""
    got = [bool(r["success"]) for r in rows if r["init"] == init and r["iteration"] == iteration]
    return sum(got), len(got)


def _rows(source: Path, name: str) -> list[dict]:
    return [r for r in RunStore(source / name).rows() if r["task"] == name]


def _goal(source: Path, name: str) -> float:
    return json.loads((source / name / "config.json").read_text())["experiment"]["task"]["object"]["goal"]


def _iqm(arm: dict) -> str:
    return estimate_text(arm["final_iqm"], arm.get("final_iqm_ci"))


def fixed_rows(source: Path = SOURCE) -> list[str]:
    """The fixed-scene table's lines (header included) and the bar's line under it."""
    summary, tasks = _load(source)
    inits = summary["tasks"][tasks[0]]["inits"]
    labels = {i: summary["tasks"][tasks[0]]["methods"][i] for i in inits}
    head = ["task (goal q_O*)", "planner demo executed, of the way"]
    head += [f"{labels[i]}: suite success, it 0 → final" for i in inits]
    head += [f"{labels[REFERENCE]}: final return, IQM [95% CI]", "planner against random"]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    met = []
    for name in tasks:
        t = summary["tasks"][name]
        if t["inits"] != inits:
            raise SystemExit(f"{name}: arms {t['inits']}, the first task's are {inits}")
        rows = _rows(source, name)
        ref = t["arms"][f"{name}/{REFERENCE}"]
        boot = ref["bootstrap"]["per_seed"]
        progress = [s["executed_progress_min"] for s in boot] + [s["executed_progress_max"] for s in boot]
        cells = [f"{name} ({_goal(source, name):g})", _percent_range(progress)]
        for i in inits:
            last = t["arms"][f"{name}/{i}"]["final_iteration"]
            (a, n), (b, m) = successes(rows, i, 0), successes(rows, i, last)
            cells.append(f"{a}/{n} → {b}/{m}")
        won, seeds = successes(rows, REFERENCE, ref["final_iteration"])
        if seeds and won * BAR[1] >= BAR[0] * seeds:
            met.append(name)
        vs = t["arms"][f"{name}/random"].get("vs_planner") or {}
        cells += [_iqm(ref), verdict(vs)]
        out.append("| " + " | ".join(cells) + " |")
    missed = [n for n in tasks if n not in met]
    out += [
        "",
        f"The planner arm reached the suite's success at its final iteration in at least {BAR[0]} of every "
        f"{BAR[1]} seeds on {len(met)} of {len(tasks)} tasks" + (f"; not on {', '.join(missed)}." if missed else "."),
    ]
    return out


def to80(rows: list[dict], init: str, arm: dict) -> str:
    """The episodes to an 80 % success rate over the arm's seeds (by its final iteration), and when."""
    r = episodes_to_success_rate(rows, iteration=arm["final_iteration"])[init]
    return "not reached" if r["episodes"] is None else f"{r['episodes']:g} (it {r['iteration']})"


def expert_rows(source: Path = SOURCE) -> list[str]:
    """The planner-against-expert table's lines (header included)."""
    summary, tasks = _load(source)
    t0 = summary["tasks"][tasks[0]]
    p_label, e_label = t0["methods"][REFERENCE], t0["methods"]["expert"]
    head = [
        "task",
        "scripted policy alone: suite success, recorded / bare env",
        "expert recording executed, of the way",
        f"final suite success: {p_label} / {e_label}",
        "episodes to 80 % success (over seeds): planner / expert",
        "final return IQM [95% CI]: planner",
        "expert",
        "P(planner > expert) [95% CI]",
        "planner against expert",
    ]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in tasks:
        t = summary["tasks"][name]
        rows = _rows(source, name)
        p, e = t["arms"][f"{name}/{REFERENCE}"], t["arms"][f"{name}/expert"]
        rec = e["bootstrap"]["expert"]
        ceiling = rec["ceiling"][0]
        bare = f"yes (step {ceiling['first_success_step']})" if ceiling["success"] else "no"
        executed = [s["executed_progress_min"] for s in e["bootstrap"]["per_seed"]]
        executed += [s["executed_progress_max"] for s in e["bootstrap"]["per_seed"]]

        (pw, pn), (ew, en) = (
            successes(rows, REFERENCE, p["final_iteration"]),
            successes(rows, "expert", e["final_iteration"]),
        )
        vs = e.get("vs_planner") or {}
        poi = (
            "" if vs.get("p_improvement") is None else estimate_text(vs["p_improvement"], vs.get("p_improvement_ci"), 2)
        )
        out.append(
            "| "
            + " | ".join(
                [
                    name,
                    f"{'yes' if all(rec['recorded_success']) else 'no'} / {bare}",
                    _percent_range(executed),
                    f"{pw}/{pn} / {ew}/{en}",
                    f"{to80(rows, REFERENCE, p)} / {to80(rows, 'expert', e)}",
                    _iqm(p),
                    _iqm(e),
                    poi,
                    verdict(vs),
                ]
            )
            + " |"
        )
    return out


def provenance_line(source: Path = SOURCE) -> str:
    """The line under each table: the commands, the commit(s) and the CPU kind(s) the runs record."""
    summary, tasks = _load(source)
    runs = []
    for name in tasks:
        runs += publish_run.sessions(json.loads((source / name / "config.json").read_text()))
    commits, kinds = publish_run.commits_and_kinds(runs)
    where = publish_run.repo_relative(source)
    return (
        f"Success columns: the suite's own (`info['success']` at some step of the evaluation episode). Commands: "
        f"`{where}/COMMAND.md`; commit {', '.join(commits) or 'not recorded'}; CPU kind: "
        f"{' and '.join(kinds) or 'not recorded'}; generated from `{where}/` by `scripts/publish_metaworld.py`."
    )


def block(name: str, source: Path = SOURCE) -> str:
    """What goes between the document's ``name`` markers: the table and the line under it."""
    lines = fixed_rows(source) if name == "metaworld-fixed" else expert_rows(source)
    return "\n".join(lines) + f"\n\n{provenance_line(source)}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("doc", type=Path, nargs="?", default=DOC)
    ap.add_argument("--source", type=Path, default=SOURCE, help=f"a published reproduction (default {SOURCE})")
    args = ap.parse_args()
    text = args.doc.read_text()
    for name in BLOCKS:
        text = publish_run.replace_block(text, name, block(name, args.source))
    args.doc.write_text(text)
    print(f"wrote {args.doc} ({', '.join(BLOCKS)}) from {args.source}")


if __name__ == "__main__":
    main()

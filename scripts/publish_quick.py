"""Publish a ``planboot reproduce --quick`` run's table into a document, generated from the stored runs.

    python scripts/publish_quick.py RUN_DIR DOC --block NAME [--figure PNG]

RUN_DIR is a ``planboot reproduce`` output directory without ``--baselines`` arms (``--quick``, or
any ``--tasks``, ``--seeds``, ``--iterations``, ``--rollouts``, ``--engine``, ``--set``). The
script copies what the table is computed from, each task's ``results.csv``, ``config.json`` and
``summary.json`` (small text: no demonstrations, no checkpoints), to ``docs/runs/NAME/<task>/``
(``--store`` for another root), and writes between DOC's ``<!-- NAME -->`` and ``<!-- /NAME -->``
lines the table of the reproduction's ``summary.md`` (``experiments.reproduce.summary_markdown``),
recomputed from the stored rows by ``planboot reproduce --report`` (``experiments.reproduce.report``,
in a scratch copy), and under it one line: the command, the commit(s) and the CPU kind(s) (each
task's config.json ``provenance``, ``resumed``) and the stored directory. The command is
reconstructed from the config.json files, and ``report`` refuses stored runs that are not the
experiments that command runs with today's task files. With ``--figure`` the report's Figure 3,
drawn from the stored rows, is written there too.

``tests/experiments/test_published_quick.py`` regenerates every such block and fails on any
difference, and on a stored summary.json its rows do not give.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shlex
import shutil
import tempfile
from pathlib import Path

from planboot.experiments.reproduce import (
    PAPER_SEEDS,
    QUICK_ITERATIONS,
    QUICK_SEEDS,
    SUITE_TASKS,
    TASKS,
    plan_reproduction,
    report,
    summary_markdown,
)
from planboot.tasks.spec import load_task

REPO = Path(__file__).resolve().parents[1]
STORE = REPO / "docs" / "runs"
SCRIPT = "scripts/publish_quick.py"
ORDER = [*TASKS, *(t for tasks in SUITE_TASKS.values() for t in tasks)]


def _publish_run():
    spec = importlib.util.spec_from_file_location("publish_run", Path(__file__).with_name("publish_run.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


publish_run = _publish_run()
STORED = publish_run.STORED


def configs(stored: Path) -> dict[str, dict]:
    """{task: its config.json} of the stored reproduction, in the reproduction's task order."""
    names = sorted(
        (p.parent.name for p in stored.glob("*/config.json")),
        key=lambda n: (n not in ORDER, ORDER.index(n) if n in ORDER else 0, n),
    )
    if not names:
        raise SystemExit(f"{stored}: no task directory (<task>/config.json)")
    return {name: json.loads((stored / name / "config.json").read_text()) for name in names}


def _one(values, what: str):
    """The one value of ``values``, or SystemExit: the tasks differ in ``what``."""
    values = {json.dumps(v, sort_keys=True) for v in values}
    if len(values) != 1:
        raise SystemExit(f"tasks with different {what}: not one planboot reproduce command")
    return json.loads(values.pop())


def options(cfgs: dict[str, dict]) -> tuple[list[str], dict]:
    """(the command's options, ``plan_reproduction``'s keyword arguments) that make the stored runs."""
    exps = {n: c["experiment"] for n, c in cfgs.items()}
    if any(e["inits"] != ["planner", "random"] or e.get("arm_seeds") for e in exps.values()):
        raise SystemExit("arms beyond planner and random: a reproduction with --baselines, not published here")
    overrides = _one([e.get("overrides", []) for e in exps.values()], "--set values")
    seeds = _one([e["seeds"] for e in exps.values()], "seeds")
    defaults = {n: load_task(n, overrides) for n in exps}
    words, kw = [], {"tasks": list(exps), "overrides": overrides}
    suite = next((s for s, tasks in SUITE_TASKS.items() if list(tasks) == list(exps)), None)
    if suite is not None:
        words += ["--suite", suite]
        kw["suite"], kw["tasks"] = suite, None
    elif list(exps) != list(TASKS):
        words += ["--tasks", ",".join(exps)]
    quick = seeds == list(range(QUICK_SEEDS)) and all(
        e["iterations"] == QUICK_ITERATIONS.get(n) for n, e in exps.items()
    )
    if quick:
        words.insert(0, "--quick")
        kw["quick"] = True
    else:
        if seeds != list(range(PAPER_SEEDS)):
            words += ["--seeds", str(len(seeds))]
        kw["seeds"] = len(seeds)
        if any(e["iterations"] != defaults[n].search.iterations for n, e in exps.items()):
            kw["iterations"] = _one([e["iterations"] for e in exps.values()], "iterations")
            words += ["--iterations", str(kw["iterations"])]
    if any(e["rollouts"] != defaults[n].search.rollouts for n, e in exps.items()):
        kw["rollouts"] = _one([e["rollouts"] for e in exps.values()], "rollouts")
        words += ["--rollouts", str(kw["rollouts"])]
    engine = _one([e["task"]["sim"]["engine"] for e in exps.values()], "engines")
    if any(defaults[n].sim.engine != engine for n in exps):
        words += ["--engine", engine]
        kw["engine"] = engine
    for text in overrides:
        words += ["--set", text]
    return words, kw


def command(cfgs: dict[str, dict]) -> str:
    """The ``planboot reproduce`` command of the stored runs, as a user types it."""
    return shlex.join(["planboot", "reproduce", *options(cfgs)[0]])


def store_runs(run_dir: Path, dest: Path) -> Path:
    """Copy ``STORED`` of each task directory of ``run_dir`` to ``dest/<task>/`` (nothing else kept)."""
    if run_dir.resolve() == dest.resolve():
        return dest
    if dest.exists():
        shutil.rmtree(dest)
    for name in configs(run_dir):
        publish_run.store_run(run_dir / name, dest / name)
    return dest


def regenerate(stored: Path, figure: Path | None = None) -> tuple[dict, dict[str, dict]]:
    """(summary, {task: its summary.json}) as the stored runs' ``planboot reproduce ... --report``
    writes them from the stored rows (in a scratch copy: nothing in ``stored`` changes), with the
    task files of today's checkout (``report`` refuses stored runs that are not their experiment);
    its Figure 3 to ``figure`` if given."""
    cfgs = configs(stored)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "reproduce"
        for name in cfgs:
            (root / name).mkdir(parents=True)
            for file in ("config.json", "results.csv"):
                shutil.copy2(stored / name / file, root / name / file)
        plan = plan_reproduction(**options(cfgs)[1], out=root)
        summary = report(plan, log=lambda *a: None)
        per_task = {name: json.loads((root / name / "summary.json").read_text()) for name in cfgs}
        if figure is not None:
            shutil.copy2(root / "figure3.png", figure)
    return summary, per_task


def table_of(markdown: str) -> str:
    """summary.md's table (and its lists of failed or incomplete runs), without its heading and column notes."""
    lines = markdown.splitlines()
    return "\n".join(lines[next(i for i, x in enumerate(lines) if x.startswith("| task |")) :]) + "\n"


def table(summary: dict) -> str:
    """The table of the summary.md of ``summary``."""
    return table_of(summary_markdown(summary))


def sessions_config(cfgs: dict[str, dict]) -> dict:
    """One config with every task's sessions, for ``publish_run.provenance_line``."""
    runs = [s for c in cfgs.values() for s in publish_run.sessions(c)]
    return {"provenance": runs[0] if runs else None, "resumed": runs[1:]}


def generate(stored: Path, figure: Path | None = None) -> tuple[str, list[str]]:
    """(block, problems): what goes between a document's markers (the table, and the line naming
    the command, the commits, the CPU kinds and the source), and where the stored files are not
    what the script stores: a task's summary.json that is not what its rows give (but for
    ``publish_run.CARRIED``: the planning times need the demonstrations), files beyond ``STORED``."""
    cfgs = configs(stored)
    summary, per_task = regenerate(stored, figure)
    problems = []
    for name in cfgs:
        published = json.loads((stored / name / "summary.json").read_text())
        want = publish_run.carried(per_task[name], published)
        problems += [f"{name}/summary.json: {p}" for p in publish_run.summary_diff(want, published)]
        extra = sorted({p.name for p in (stored / name).iterdir()} ^ set(STORED))
        if extra:
            problems.append(f"{name}/: {extra} (only {', '.join(STORED)} are stored)")
    extra = sorted({p.name for p in stored.iterdir()} - set(cfgs))
    if extra:
        problems.append(f"{stored}: {extra} beside the task directories")
    line = publish_run.provenance_line(sessions_config(cfgs), stored, command(cfgs), SCRIPT)
    return f"{table(summary)}\n{line}\n", problems


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a planboot reproduce output directory (no --baselines)")
    ap.add_argument("doc", type=Path, help="the document holding the <!-- NAME --> and <!-- /NAME --> lines")
    ap.add_argument("--block", required=True, help="the block's name, also the stored directory's")
    ap.add_argument("--store", type=Path, default=STORE, help=f"where the runs are stored (default {STORE})")
    ap.add_argument("--figure", type=Path, default=None, help="write Figure 3 from the stored rows here")
    args = ap.parse_args()
    stored = store_runs(args.run_dir, args.store / args.block)
    body, wrong = generate(stored, args.figure)
    if wrong:
        raise SystemExit(f"{args.run_dir}: {'; '.join(wrong[:4])}")
    args.doc.write_text(publish_run.replace_block(args.doc.read_text(), args.block, body))
    print(f"wrote {args.doc} ({args.block}) from {stored}" + (f", and {args.figure}" if args.figure else ""))


if __name__ == "__main__":
    main()

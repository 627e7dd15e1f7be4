"""Publish a ``planboot run`` directory's table into a document, generated from the stored run.

    python scripts/publish_run.py RUN_DIR DOC --block NAME

Copies what the table is computed from (``results.csv``, ``config.json``, ``summary.json``: small
text, no demonstrations, no checkpoints) to ``docs/runs/NAME/`` (``--store`` for another root), and
writes between DOC's ``<!-- NAME -->`` and ``<!-- /NAME -->`` lines the table ``planboot run``
prints (``experiments.report.format_summary``), recomputed from the stored rows and config.json,
and under it one line: the command (reconstructed from config.json), the commit and the CPU kind
(config.json's ``provenance``, ``resumed``) and the stored directory.

The summary is recomputed from ``results.csv`` (``experiments.report.rows_summary``); what the rows
do not give is taken from the stored ``summary.json``: the bootstrap blocks (planning wall time,
demo executions: they need the demonstrations, not published) and the failed seeds.
``tests/experiments/test_published_runs.py`` regenerates every such block in ``docs/`` and
``README.md`` from its stored directory and fails on any difference, and on a stored
``summary.json`` the rows do not give.
"""

from __future__ import annotations

import argparse
import json
import shlex
import shutil
from pathlib import Path

from planboot.cpu_kind import kind_label
from planboot.errors import TaskError
from planboot.experiments.report import format_summary, rows_summary
from planboot.experiments.store import RunStore
from planboot.io import jsonable
from planboot.tasks.spec import load_task, task_from_dict

REPO = Path(__file__).resolve().parents[1]
STORE = REPO / "docs" / "runs"
STORED = ("config.json", "results.csv", "summary.json")
# what the rows cannot give, taken from the stored summary.json (the demonstrations are not published)
CARRIED = ("bootstrap", "failed")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a planboot run directory")
    ap.add_argument("doc", type=Path, help="the document holding the <!-- NAME --> and <!-- /NAME --> lines")
    ap.add_argument("--block", required=True, help="the block's name, also the stored directory's")
    ap.add_argument("--store", type=Path, default=STORE, help=f"where the run is stored (default {STORE})")
    args = ap.parse_args()
    stored = store_run(args.run_dir, args.store / args.block)
    wrong = summary_problems(stored)
    if wrong:
        raise SystemExit(f"{args.run_dir}: summary.json is not what its rows give: {'; '.join(wrong[:4])}")
    args.doc.write_text(replace_block(args.doc.read_text(), args.block, block(stored)))
    print(f"wrote {args.doc} ({args.block}) from {stored}")


def store_run(run_dir: Path, dest: Path) -> Path:
    """Copy ``STORED`` of ``run_dir`` to ``dest`` (nothing else there is kept); ``dest`` itself when
    they are one directory."""
    if run_dir.resolve() == dest.resolve():
        return dest
    missing = [n for n in STORED if not (run_dir / n).is_file()]
    if missing:
        raise SystemExit(f"{run_dir}: not a finished run directory (no {', '.join(missing)})")
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in STORED:
        shutil.copy2(run_dir / name, dest / name)
    return dest


def regenerated_summary(stored: Path) -> dict:
    """summary.json as the stored rows and config.json give it, with the bootstrap blocks and the
    failed seeds of the stored summary.json; in summary.json's key order (sorted), the order
    ``planboot run`` prints."""
    exp = json.loads((stored / "config.json").read_text())["experiment"]
    task = stored_task(exp["task"])
    rows = [r for r in RunStore(stored).rows() if r["task"] == task.name]
    summary = rows_summary(task, exp["inits"], exp["iterations"], rows)
    return carried(summary, json.loads((stored / "summary.json").read_text()))


def carried(summary: dict, published: dict) -> dict:
    """``summary`` (a run's summary.json as its rows give it) with ``CARRIED`` of the ``published``
    one, as JSON (sorted keys)."""
    for key, arm in published.items():
        for field in CARRIED:
            if field in arm:
                summary.setdefault(key, {k: arm[k] for k in ("task", "init", "method", "seeds") if k in arm})
                summary[key][field] = arm[field]
    return json.loads(json.dumps(summary, sort_keys=True, default=jsonable))


def stored_task(d: dict):
    """The task of a stored config.json's ``experiment.task``. Its ``path``, the task file of the
    checkout that ran it, is where its assets are found; where that file is gone (a removed worktree,
    another machine) a built-in task's assets are those of this package's task file of its name."""
    if not Path(d["path"]).is_file():
        try:
            d = {**d, "path": str(load_task(d["name"]).path)}
        except TaskError:  # not a task of the package: validating it names the missing file
            pass
    return task_from_dict(d)


def summary_problems(stored: Path) -> list[str]:
    """Where the stored summary.json differs from what its rows give (:func:`regenerated_summary`)."""
    return summary_diff(regenerated_summary(stored), json.loads((stored / "summary.json").read_text()))


def summary_diff(want: dict, got: dict) -> list[str]:
    """Where run summary ``got`` (stored) differs from ``want`` (what the rows give), arm by arm, field by field."""
    out = []
    for key in sorted(set(want) | set(got)):
        a, b = want.get(key), got.get(key)
        if a == b:
            continue
        if a is None or b is None:
            out.append(f"{key}: {'only in summary.json' if a is None else 'not in summary.json'}")
            continue
        out += [
            f"{key}.{f}: {b.get(f)!r} stored, {a.get(f)!r} from the rows"
            for f in sorted(set(a) | set(b))
            if a.get(f) != b.get(f)
        ]
    return out


def command(config: dict) -> str:
    """The ``planboot run`` command that makes the run of ``config`` (config.json), as a user types it."""
    exp = config["experiment"]
    task = exp["task"]
    inits = [f"demo:{exp['demo_file']}" if i == "demo" and exp.get("demo_file") else i for i in exp["inits"]]
    if exp.get("arm_seeds"):
        raise SystemExit("an experiment with per-arm seeds is planboot reproduce's, not planboot run's")
    words = ["planboot", "run", task["name"], "--init", ",".join(inits), "--seeds", str(len(exp["seeds"]))]
    words += ["--iterations", str(exp["iterations"]), "--rollouts", str(exp["rollouts"])]
    for text in exp.get("overrides", []):
        words += ["--set", text]
    try:
        default_engine = load_task(task["name"]).sim.engine
    except TaskError:  # not a task of the package: name the engine whatever it is
        default_engine = None
    if task["sim"]["engine"] != default_engine:
        words += ["--engine", task["sim"]["engine"]]
    if exp.get("robot"):
        words += ["--robot", exp["robot"]]
    return shlex.join(words)


def sessions(config: dict) -> list[dict]:
    """Every session that computed rows of the run: the one that created it, then each resume."""
    first = config.get("provenance")
    return [s for s in [first, *config.get("resumed", [])] if s is not None]


def commits_and_kinds(runs: list[dict]) -> tuple[list[str], list[str]]:
    r"""The distinct commits (``\`sha\``` with " (dirty)", or "no checkout") and CPU kinds (in words)
    of ``runs`` (provenance sessions, :func:`sessions`), in the order they first appear."""
    commits: list[str] = []
    kinds: list[str] = []
    for s in runs:
        git = s.get("git")
        text = "no checkout" if git is None else f"`{git['commit'][:10]}`" + (" (dirty)" if git["dirty"] else "")
        for value, seen in ((text, commits), (kind_label(s["cpu"]), kinds)):
            if value not in seen:
                seen.append(value)
    return commits, kinds


def repo_relative(path: Path) -> str:
    """``path`` relative to the repository where it lies inside it (as the lines under tables name it)."""
    where = path.resolve()
    return where.relative_to(REPO).as_posix() if where.is_relative_to(REPO) else where.as_posix()


def provenance_line(config: dict, stored: Path, cmd: str | None = None, script: str = "scripts/publish_run.py") -> str:
    """The line under a table: the command (``cmd``, default the ``planboot run`` command of
    ``config``), the commit(s) and the CPU kind(s) of ``config``'s sessions, the stored directory
    and the ``script`` that wrote it."""
    commits, kinds = commits_and_kinds(sessions(config))
    where = repo_relative(stored)
    return (
        f"Command: `{command(config) if cmd is None else cmd}`; commit {', then '.join(commits) or 'not recorded'}; "
        f"CPU kind: {' and '.join(kinds) or 'not recorded'}; generated from `{where}/` by `{script}`."
    )


def block(stored: Path) -> str:
    """What goes between a document's markers: the table in a code block, and the provenance line."""
    config = json.loads((stored / "config.json").read_text())
    table = format_summary(regenerated_summary(stored))
    return f"```\n{table}\n```\n\n{provenance_line(config, stored)}\n"


def markers(name: str) -> tuple[str, str]:
    return f"<!-- {name} -->\n", f"<!-- /{name} -->\n"


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with what lies between its ``<!-- name -->`` and ``<!-- /name -->`` lines replaced by ``body``."""
    start, end = markers(name)
    if text.count(start) != 1 or text.count(end) != 1 or text.index(start) > text.index(end):
        raise SystemExit(f"expected one {start.strip()} line and, after it, one {end.strip()} line")
    head, rest = text.split(start, 1)
    return head + start + body + end + rest.split(end, 1)[1]


def current_block(text: str, name: str) -> str | None:
    """What lies between ``text``'s ``name`` markers, or None without exactly one pair."""
    start, end = markers(name)
    if text.count(start) != 1 or text.count(end) != 1:
        return None
    return text.split(start, 1)[1].split(end, 1)[0]


if __name__ == "__main__":
    main()

"""Copy what a reproduction's numbers rest on into the repository (``docs/reproduction/``).

    python scripts/publish_reproduction.py RUN_DIR docs/reproduction --command "planboot reproduce ..." \
        --wall "2 h 41 min on 2 cores"

RUN_DIR is a ``planboot reproduce`` output directory. Copied: ``summary.md``, ``summary.json``,
``figure3.png``/``.pdf`` and every task's ``results.csv`` and ``config.json`` (small text: the rows
every number and figure is computed from, and what ran); written: ``COMMAND.md`` with the exact
command, the engine and the wall time. ``tests/experiments/test_published_reproduction.py``
recomputes the summary from the copied rows.

With ``--readme README.md`` the results table between that file's ``<!-- MARKER -->`` and
``<!-- /MARKER -->`` lines (``--marker``, default ``reproduction-table``) is replaced by the one
generated from the copied summary (``experiments.reproduce.results_table``; a test checks that
README.md holds it).

With ``--partial`` the task directories' resume state is copied too (``checkpoints/``: each run's
newest, see ``--checkpoints last``), so that a later session can finish the runs on a fresh clone:
copy the directory back into ``runs/`` and rerun the command (demonstrations are re-planned, the
same ones: planning is seeded).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("dest", type=Path)
    ap.add_argument("--command", required=True, help="the exact command that produced RUN_DIR")
    ap.add_argument("--wall", default="", help="its wall time, in words")
    ap.add_argument("--partial", action="store_true", help="also the checkpoints, to resume from")
    ap.add_argument("--readme", type=Path, default=None, help="write the results table into this README")
    ap.add_argument("--marker", default="reproduction-table", help="the README's table markers' name")
    args = ap.parse_args()
    src, dest = args.run_dir, args.dest
    summary = json.loads((src / "summary.json").read_text())
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("summary.md", "summary.json", "figure3.png", "figure3.pdf"):
        if (src / name).exists():
            shutil.copy2(src / name, dest / name)
    engines = set()
    for task in summary["tasks"]:
        (dest / task).mkdir(exist_ok=True)
        for name in ("results.csv", "config.json"):
            shutil.copy2(src / task / name, dest / task / name)
        engines.add(json.loads((src / task / "config.json").read_text())["experiment"]["task"]["sim"]["engine"])
        if args.partial and (src / task / "checkpoints").exists():
            shutil.copytree(src / task / "checkpoints", dest / task / "checkpoints", dirs_exist_ok=True)
    lines = ["# How this reproduction was made", "", "```bash", args.command, "```", "",
             f"- engine: {', '.join(sorted(engines))}",
             (f"- executor: {summary.get('executor')}, {summary.get('workers')} workers" if summary.get("executor")
              else "- summary: `--report`, from the rows the commands above stored (it runs nothing)")]
    if args.wall:
        lines.append(f"- wall time: {args.wall}")
    lines += ["", "Every number in `summary.md`/`summary.json` is computed from the `results.csv` files here "
              "(a test recomputes them)."]
    (dest / "COMMAND.md").write_text("\n".join(lines) + "\n")
    if args.readme is not None:
        write_table(args.readme, summary, args.marker)
    print(f"wrote {dest}")


def write_table(readme: Path, summary: dict, marker: str = "reproduction-table") -> None:
    """Replace the lines between README's ``marker`` lines by ``results_table(summary)``."""
    from planboot.experiments.reproduce import results_table

    text = readme.read_text()
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->\n"
    if text.count(start) != 1 or text.count(end) != 1:
        raise SystemExit(f"{readme}: expected one {start.strip()} and one {end.strip()} line")
    head, rest = text.split(start)
    _, tail = rest.split(end)
    readme.write_text(head + start + results_table(summary) + end + tail)


if __name__ == "__main__":
    main()

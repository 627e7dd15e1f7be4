"""Publish a ``scripts/sweep_random.py`` sweep's table into a document, generated from its stored cells.

    python scripts/publish_sweep.py SWEEP_OUT DOC --block NAME

SWEEP_OUT is a sweep's output directory (one ``planboot run`` directory per cell, as
``scripts/sweep_random.py`` writes them; several invocations into one SWEEP_OUT add cells). Each
cell's ``config.json``, ``results.csv`` and ``summary.json`` (``publish_run.STORED``: small text)
are copied to ``docs/sweeps/NAME/<cell>/`` (``--store`` for another root), and between DOC's
``<!-- NAME -->`` and ``<!-- /NAME -->`` lines goes a table with one row per cell: the values of
the swept keys (the cell's ``--set`` overrides in its config.json), the final normalised return
(mean ± s.e. over the cell's seeds), the best during the search (mean over seeds of each seed's
best) and how many seeds ever moved the object. The row whose values are the task file's today is
marked "(the task file's)". Under the table one line: the ``planboot run`` command of a cell
(reconstructed from config.json), the commit(s) and CPU kind(s) of the cells' ``provenance``, and
the stored directory. ``tests/experiments/test_published_sweeps.py`` regenerates every such block
from its stored cells and fails on any difference.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import shutil
from pathlib import Path

import numpy as np

from planboot.experiments.stats import standard_error
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task, task_from_dict

REPO = Path(__file__).resolve().parents[1]
STORE = REPO / "docs" / "sweeps"


def _publish_run():
    spec = importlib.util.spec_from_file_location("publish_run", Path(__file__).with_name("publish_run.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


publish_run = _publish_run()
replace_block, current_block = publish_run.replace_block, publish_run.current_block


def cells(root: Path) -> list[Path]:
    """The cell run directories under ``root`` (those with a config.json), by name."""
    return sorted(p for p in root.iterdir() if (p / "config.json").is_file())


def store_sweep(sweep_out: Path, dest: Path) -> Path:
    """Copy each cell's ``publish_run.STORED`` files to ``dest/<cell>/`` (nothing else there is kept)."""
    found = cells(sweep_out)
    if not found:
        raise SystemExit(f"{sweep_out}: no cell run directories")
    if dest.exists():
        shutil.rmtree(dest)
    for cell in found:
        publish_run.store_run(cell, dest / cell.name)
    return dest


def overrides(config: dict) -> dict[str, str]:
    """{key: value text} of a cell's ``--set`` overrides, in the order given."""
    return dict(text.split("=", 1) for text in config["experiment"].get("overrides", []))


def cell_row(cell: Path) -> dict:
    """One cell's numbers: its overrides, seeds, final mean and s.e., best mean, seeds that moved the object."""
    config = json.loads((cell / "config.json").read_text())
    exp = config["experiment"]
    task = task_from_dict(exp["task"])
    rows = [r for r in RunStore(cell).rows() if r["task"] == task.name and r["init"] == "random"]
    seeds = exp["seeds"]
    final = [r["normalized_return"] for r in rows if r["iteration"] == exp["iterations"]]
    if len(final) != len(seeds):
        raise SystemExit(f"{cell}: {len(final)} of {len(seeds)} seeds reached iteration {exp['iterations']}")
    best = [max(r["normalized_return"] for r in rows if r["seed"] == s) for s in seeds]
    start = task.object.start
    moved = sum(any(abs(r["object_final"] - start) > 1e-3 for r in rows if r["seed"] == s) for s in seeds)
    return {
        "values": overrides(config),
        "seeds": len(seeds),
        "final": (float(np.mean(final)), standard_error(final)),
        "best": float(np.mean(best)),
        "moved": moved,
    }


def is_task_default(name: str, values: dict[str, str]) -> bool:
    """Whether the task file's settings today are ``values`` (the shipped default's cell)."""
    task = load_task(name)
    for key, text in values.items():
        table, field = key.split(".")
        if getattr(getattr(task, table), field) != getattr(getattr(load_task(name, [f"{key}={text}"]), table), field):
            return False
    return True


def table(stored: Path) -> str:
    """The cells' table, rows in the order of the swept values (numerically)."""
    rows = [cell_row(c) for c in cells(stored)]
    keys = list(dict.fromkeys(k for r in rows for k in r["values"]))
    configs = [json.loads((c / "config.json").read_text()) for c in cells(stored)]
    name = configs[0]["experiment"]["task"]["name"]
    rows.sort(key=lambda r: [float(r["values"].get(k, "nan")) for k in keys])
    lines = [
        "| " + " | ".join(f"`{k}`" for k in keys) + " | final | best during search | moved |",
        "|" + "---|" * (len(keys) + 3),
    ]
    for r in rows:
        mean, se = r["final"]
        mark = " (the task file's)" if is_task_default(name, r["values"]) else ""
        cells_ = [r["values"].get(k, "") for k in keys]
        lines.append(
            "| "
            + " | ".join(cells_)
            + f" | {mean:.3f} ± {se:.3f}{mark} | {r['best']:.3f} | {r['moved']}/{r['seeds']} |"
        )
    return "\n".join(lines)


def provenance_line(stored: Path) -> str:
    """The line under the table: one cell's command with KEY=V for its values, the commits, the kinds."""
    configs = [json.loads((c / "config.json").read_text()) for c in cells(stored)]
    first = configs[0]
    cmd = publish_run.command({"experiment": dict(first["experiment"], overrides=[])})
    keys = list(dict.fromkeys(k for c in configs for k in overrides(c)))
    sets = " ".join(f"--set {k}=V" for k in keys)
    commits, kinds = publish_run.commits_and_kinds([r for c in configs for r in publish_run.sessions(c)])
    where = publish_run.repo_relative(stored)
    return (
        f"Each row: `{cmd} {sets}` with the row's values (run by `scripts/sweep_random.py`); "
        f"commit {', '.join(commits) or 'not recorded'}; CPU kind: {' and '.join(kinds) or 'not recorded'}; "
        f"generated from `{where}/` by `scripts/publish_sweep.py`."
    )


def block(stored: Path) -> str:
    """What goes between a document's markers: the table and the provenance line."""
    return f"{table(stored)}\n\n{provenance_line(stored)}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweep_out", type=Path, help="a scripts/sweep_random.py output directory")
    ap.add_argument("doc", type=Path, help="the document holding the <!-- NAME --> and <!-- /NAME --> lines")
    ap.add_argument("--block", required=True, help="the block's name, also the stored directory's")
    ap.add_argument("--store", type=Path, default=STORE, help=f"where the cells are stored (default {STORE})")
    args = ap.parse_args()
    stored = store_sweep(args.sweep_out, args.store / args.block)
    for cell in cells(stored):
        wrong = publish_run.summary_problems(cell)
        if wrong:
            raise SystemExit(f"{cell}: summary.json is not what its rows give: {'; '.join(wrong[:4])}")
    args.doc.write_text(replace_block(args.doc.read_text(), args.block, block(stored)))
    print(f"wrote {args.doc} ({args.block}) from {stored}")


if __name__ == "__main__":
    main()

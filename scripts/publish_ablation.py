"""Publish a ``planboot ablate noise`` run's table into a document, generated from the stored runs.

    python scripts/publish_ablation.py RUN_DIR DOC --block NAME [--figure PNG]

RUN_DIR is a ``planboot ablate noise TASK`` output directory. The script copies what the table is
computed from to ``docs/runs/NAME/`` (``--store`` for another root): ``ablation.csv`` and
``summary.json``, and of each ``level_<σ>/seed_<k>/`` run directory its ``results.csv`` and
``config.json`` where it has them (a seed whose planning failed has no rows; no demonstrations, no
checkpoints). Between DOC's ``<!-- NAME -->`` and ``<!-- /NAME -->`` lines
it writes:

- the table: per level, the seeds that got a demonstration, the iteration-0 and final normalised
  return (mean ± s.e. over every seed, a seed without a demonstration counted as 0, as
  ``experiments.ablation`` does), and the final normalised return at σ = 0 against the level's:
  P(σ = 0 > level) with its 95 % CI, Welch's and the Mann-Whitney test (``experiments.stats``);
- the seeds without a demonstration, each with the reason the ablation recorded;
- one line: the command (reconstructed from config.json), the commit(s) and the CPU kind(s) of the
  runs (config.json ``provenance``, ``resumed``) and the stored directory.

Every value comes from the stored rows: ``ablation.csv`` and ``summary.json`` are recomputed from
the runs' ``results.csv`` (``experiments.ablation``'s own ``_summary``) and must agree; only a
failed seed's reason is taken from ``ablation.csv``. With ``--figure`` the ablation's plot
(``experiments.ablation.plot_ablation``) is drawn from the recomputed summary there.
``tests/experiments/test_published_ablation.py`` regenerates every such block and fails on any
difference.
"""

from __future__ import annotations

import argparse
import csv
import importlib.util
import json
import math
import shlex
import shutil
from pathlib import Path

import numpy as np

from planboot.experiments.ablation import ANGLE_PER_METRE, _summary, plot_ablation
from planboot.experiments.reproduce import _mwu_cell, _poi_cell, _welch_cell
from planboot.experiments.stats import probability_of_improvement, significance_tests
from planboot.experiments.store import RunStore
from planboot.tasks.spec import load_task

REPO = Path(__file__).resolve().parents[1]
STORE = REPO / "docs" / "runs"
SCRIPT = "scripts/publish_ablation.py"
TOP = ("ablation.csv", "summary.json")


def _publish_run():
    spec = importlib.util.spec_from_file_location("publish_run", Path(__file__).with_name("publish_run.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


publish_run = _publish_run()
# of each run directory: its rows and what ran (the table is computed from the rows, not from its summary.json)
STORED = ("config.json", "results.csv")


def run_dirs(root: Path) -> list[Path]:
    """The ``level_<σ>/seed_<k>`` run directories of an ablation, by level and seed."""
    key = lambda p: (float(p.parent.name.removeprefix("level_")), int(p.name.removeprefix("seed_")))  # noqa: E731
    return sorted((p for p in root.glob("level_*/seed_*") if p.is_dir()), key=key)


def store_runs(run_dir: Path, dest: Path) -> Path:
    """Copy ``TOP`` and each run directory's ``STORED`` files (those it has) to ``dest``."""
    if run_dir.resolve() == dest.resolve():
        return dest
    missing = [n for n in TOP if not (run_dir / n).is_file()]
    if missing:
        raise SystemExit(f"{run_dir}: not a finished ablation (no {', '.join(missing)})")
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in TOP:
        shutil.copy2(run_dir / name, dest / name)
    for d in run_dirs(run_dir):
        to = dest / d.relative_to(run_dir)
        to.mkdir(parents=True)
        for name in STORED:
            if (d / name).is_file():
                shutil.copy2(d / name, to / name)
    return dest


def _read_csv(path: Path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def recomputed(stored: Path) -> tuple[list[dict], dict, list[str]]:
    """(rows, summary, problems): ablation.csv's rows recomputed from the runs' results.csv (a failed
    seed's reason from ablation.csv), the summary ``experiments.ablation`` writes from them, and
    where the stored ablation.csv and summary.json differ from these."""
    published = json.loads((stored / "summary.json").read_text())
    levels = [e["level"] for e in published["levels"]]
    given = {(float(r["level"]), int(r["seed"])): r for r in _read_csv(stored / "ablation.csv")}
    rows, problems, iterations = [], [], None
    for d in run_dirs(stored):
        level, seed = float(d.parent.name.removeprefix("level_")), int(d.name.removeprefix("seed_"))
        # the config.json's own task, as recorded (not revalidated: its task file's path is the machine's that ran it)
        cfg = json.loads((d / "config.json").read_text())["experiment"]
        name, start, iterations = cfg["task"]["name"], cfg["task"]["object"]["start"], cfg["iterations"]
        done = {r["iteration"]: r for r in RunStore(d).rows() if r["task"] == name and r["init"] == "planner"}
        g = given.get((level, seed))
        if done:
            rows.append(
                {
                    "level": level,
                    "seed": seed,
                    "planned": True,
                    **{
                        k: done.get(i, {}).get(field, math.nan)
                        for k, i, field in (
                            ("iteration0", 0, "normalized_return"),
                            ("final", iterations, "normalized_return"),
                            ("object0", 0, "object_final"),
                            ("object_final", iterations, "object_final"),
                        )
                    },
                    "error": "",
                }
            )
        elif g is not None and g["planned"] == "0" and g["error"]:
            rows.append(
                {
                    "level": level,
                    "seed": seed,
                    "planned": False,
                    "iteration0": 0.0,
                    "final": 0.0,
                    "object0": start,
                    "object_final": start,
                    "error": g["error"],
                }
            )
        else:
            problems.append(f"{d.relative_to(stored)}: no rows, and ablation.csv gives no planning failure")
    rows.sort(key=lambda r: (r["level"], r["seed"]))
    for r in rows:
        g = given.pop((r["level"], r["seed"]), None)
        want = {k: str(int(v) if k == "planned" else v) for k, v in r.items()}
        if g is None:
            problems.append(f"ablation.csv: no row of level {r['level']:g}, seed {r['seed']}")
        elif {k: g.get(k) for k in want} != want or set(g) != set(want):
            problems.append(f"ablation.csv: level {r['level']:g}, seed {r['seed']}: {g} stored, {want} from the rows")
    problems += [f"ablation.csv: level {lv:g}, seed {s}: no run directory" for lv, s in given]
    summary = _summary(rows, levels, iterations)
    summary["failed_runs"] = published.get("failed_runs", [])
    summary = json.loads(json.dumps(summary))
    if summary != published:
        problems.append("summary.json differs from what the rows give")
    return rows, summary, problems


def level_text(level: float) -> str:
    """σ in words: ``0``, ``5 mm, 0.01 rad``, ``2 cm, 0.04 rad``."""
    if level == 0:
        return "0"
    where = f"{level * 1e3:g} mm" if level < 0.01 else f"{level * 1e2:g} cm"
    return f"{where}, {ANGLE_PER_METRE * level:g} rad"


def command(stored: Path, summary: dict) -> str:
    """The ``planboot ablate noise`` command of the stored runs, as a user types it."""
    exp = json.loads((run_dirs(stored)[0] / "config.json").read_text())["experiment"]
    name, default = exp["task"]["name"], load_task(exp["task"]["name"])
    seeds = {e["seeds"] for e in summary["levels"]}
    if len(seeds) != 1:
        raise SystemExit(f"levels with different seed counts {sorted(seeds)}: not one ablate command")
    words = ["planboot", "ablate", "noise", name, "--levels", ",".join(f"{e['level']:g}" for e in summary["levels"])]
    words += ["--seeds", str(seeds.pop()), "--iterations", str(exp["iterations"])]
    if exp["rollouts"] != default.search.rollouts:
        words += ["--rollouts", str(exp["rollouts"])]
    if exp["task"]["sim"]["engine"] != default.sim.engine:
        words += ["--engine", exp["task"]["sim"]["engine"]]
    for text in exp.get("overrides", []):
        words += ["--set", text]
    return shlex.join(words)


def table(rows: list[dict], summary: dict) -> str:
    """The table and the list of seeds without a demonstration."""
    n = summary["iterations"]
    lines = [
        f"| noise σ | seeds planned | iteration 0 | after {n} updates | P(σ = 0 > σ) [95% CI] "
        "| Welch t (df), p | Mann-Whitney U, p |",
        "|---|---|---|---|---|---|---|",
    ]
    finals = {e["level"]: np.array([r["final"] for r in rows if r["level"] == e["level"]]) for e in summary["levels"]}
    base = finals.get(0.0)
    for e in summary["levels"]:
        vs = {}
        if base is not None and e["level"] != 0:
            vs = significance_tests(base, finals[e["level"]])
            poi = probability_of_improvement(base, finals[e["level"]])
            vs.update(p_improvement=poi[0], p_improvement_ci=None if poi[1] is None else list(poi[1:]))
        cells = [
            level_text(e["level"]),
            f"{e['planned']}/{e['seeds']}",
            f"{e['iteration0_mean']:.3f} ± {e['iteration0_se']:.3f}",
            f"{e['final_mean']:.3f} ± {e['final_se']:.3f}",
            _poi_cell(vs),
            _welch_cell(vs),
            _mwu_cell(vs),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    failed = [r for r in rows if not r["planned"]]
    if failed:
        lines += ["", "Seeds without a demonstration:", ""]
        lines += [f"- σ = {level_text(r['level'])}, seed {r['seed']}: {r['error']}" for r in failed]
    return "\n".join(lines) + "\n"


def block(stored: Path, figure: Path | None = None) -> str:
    """What goes between a document's markers: the table, the failures, the provenance line."""
    rows, summary, wrong = recomputed(stored)
    if wrong:
        raise SystemExit(f"{stored}: {'; '.join(wrong[:4])}")
    runs = [s for d in run_dirs(stored) for s in publish_run.sessions(json.loads((d / "config.json").read_text()))]
    line = publish_run.provenance_line(
        {"provenance": runs[0], "resumed": runs[1:]}, stored, command(stored, summary), SCRIPT
    )
    if figure is not None:
        plot_ablation(
            summary, figure, json.loads((run_dirs(stored)[0] / "config.json").read_text())["experiment"]["task"]["name"]
        )
    return f"{table(rows, summary)}\n{line}\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a planboot ablate noise output directory")
    ap.add_argument("doc", type=Path, help="the document holding the <!-- NAME --> and <!-- /NAME --> lines")
    ap.add_argument("--block", required=True, help="the block's name, also the stored directory's")
    ap.add_argument("--store", type=Path, default=STORE, help=f"where the runs are stored (default {STORE})")
    ap.add_argument("--figure", type=Path, default=None, help="draw the ablation's plot from the stored rows here")
    args = ap.parse_args()
    stored = store_runs(args.run_dir, args.store / args.block)
    body = block(stored, args.figure)
    args.doc.write_text(publish_run.replace_block(args.doc.read_text(), args.block, body))
    print(f"wrote {args.doc} ({args.block}) from {stored}" + (f", and {args.figure}" if args.figure else ""))


if __name__ == "__main__":
    main()

"""Carry finished arms of a published reproduction into a re-run of its other arms.

    python scripts/carry_arms.py RUN_DIR docs/reproduction --arms ppo,bc-ppo,sac

RUN_DIR is a ``planboot reproduce`` output directory that re-ran some arms (say planner and random)
with today's code. The published directory holds those arms too, and others (the SB3 baselines),
computed before. This appends, task by task, the published rows of ``--arms`` to RUN_DIR's
``results.csv`` and writes RUN_DIR's ``config.json`` as ``planboot reproduce --baselines`` would have
extended it (the published experiment: the same task, the same settings of the re-run arms, the
carried arms' seeds and SB3 settings), so that ``planboot reproduce --report`` summarises all arms.

It refuses unless the published experiment is RUN_DIR's with exactly ``--arms`` added
(``experiments.store.adds_arms``: every re-run arm's seeds and settings as published), and unless
every carried arm's runs are complete in the published rows. What it carried is recorded in
``config.json``'s ``carried_arms``: for each arm, where from, how many rows, and the provenance the
published ``config.json`` recorded (none, for runs older than provenance), which
``scripts/publish_reproduction.py`` writes into ``COMMAND.md``.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from planboot.experiments.store import adds_arms, upgraded_config
from planboot.io import atomic_write_bytes, atomic_write_json


def carry(run_task: Path, published_task: Path, arms: list[str], source: str) -> int:
    """Carry ``arms`` of ``published_task`` into ``run_task`` (one task's run directories); the rows carried."""
    # both in today's layout (a built-in task's path is this checkout's), as RunStore compares them
    new_cfg = upgraded_config(json.loads((run_task / "config.json").read_text()))
    old_cfg = upgraded_config(json.loads((published_task / "config.json").read_text()))
    if "carried_arms" in new_cfg:
        raise SystemExit(f"{run_task}: arms were carried into it already ({', '.join(new_cfg['carried_arms'])})")
    added = adds_arms(new_cfg["experiment"], old_cfg["experiment"])
    if sorted(added) != sorted(arms):
        raise SystemExit(
            f"{published_task}: its experiment is not {run_task}'s with arms {', '.join(arms)} added "
            f"(it adds: {', '.join(added) or 'none, or it differs in more than its arms'})"
        )
    exp = old_cfg["experiment"]
    header, rows = _rows(published_task / "results.csv")
    carried = [r for r in rows if r["init"] in arms]
    for arm in arms:
        seeds = (exp.get("arm_seeds") or {}).get(arm, exp["seeds"])
        for seed in seeds:
            have = {int(r["iteration"]) for r in carried if r["init"] == arm and int(r["seed"]) == seed}
            if have != set(range(int(exp["iterations"]) + 1)):
                raise SystemExit(f"{published_task}: {arm} seed {seed} is not complete ({len(have)} rows)")
    new_header, _ = _rows(run_task / "results.csv")
    if new_header != header:
        raise SystemExit(f"{run_task}/results.csv: its columns are not {published_task}'s")
    # the stored lines as they are (no float is re-printed); the run's own rows of --arms, which only
    # a carry interrupted before its config.json was written leaves, are replaced
    col = header.index("init")
    keep = lambda lines, want: [ln for ln in lines[1:] if (ln.split(",")[col] in arms) == want]  # noqa: E731
    mine = (run_task / "results.csv").read_text().splitlines(keepends=True)
    theirs = (published_task / "results.csv").read_text().splitlines(keepends=True)
    lines = [mine[0], *keep(mine, False), *keep(theirs, True)]
    atomic_write_bytes(run_task / "results.csv", "".join(lines).encode())
    new_cfg["experiment"] = exp
    new_cfg["carried_arms"] = {
        arm: {
            "from": source,
            "rows": sum(1 for r in carried if r["init"] == arm),
            "provenance": old_cfg.get("provenance"),
            "versions": old_cfg.get("versions"),
        }
        for arm in arms
    }
    atomic_write_json(run_task / "config.json", new_cfg)
    return len(carried)


def _rows(path: Path) -> tuple[list[str], list[dict]]:
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="the reproduction that re-ran the other arms")
    ap.add_argument("published", type=Path, help="the published reproduction holding --arms")
    ap.add_argument("--arms", required=True, help="comma-separated arms to carry, e.g. ppo,bc-ppo,sac")
    args = ap.parse_args()
    arms = [a for a in args.arms.split(",") if a]
    tasks = json.loads((args.published / "summary.json").read_text())["tasks"]
    for task in tasks:
        if not (args.run_dir / task / "config.json").exists():
            sys.exit(f"{args.run_dir / task}: no run of task {task}")
    for task in tasks:
        n = carry(args.run_dir / task, args.published / task, arms, f"{args.published.as_posix()}/{task}")
        print(f"{task}: carried {n} rows of {', '.join(arms)}")


if __name__ == "__main__":
    main()

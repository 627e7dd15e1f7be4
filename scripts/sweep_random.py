"""The random baselines' exploration, swept: README, "The random baselines".

    python scripts/sweep_random.py drawer OUT [--seeds 2] [--iterations 15]
    python scripts/sweep_random.py tball OUT
    python scripts/sweep_random.py microwave OUT [--iterations 20]
    python scripts/sweep_random.py drawer OUT --grid dmp.random_weight_std=400,1000,2500

DMP tasks: a grid over the random arm's initial exploration σ (``search.random_weight_std``,
relative to the forcing scale, as the planner arm's ``search.weight_std``) and the random DMP's
weight scale (``dmp.random_weight_std``). MLP tasks: random NPG's initial log-std
(``mlp.random_init_log_std``). Every cell is ``planboot run``'s random arm, seeds 0..N-1, in its own
run directory ``OUT/<key>=<value>,.../`` (resumable); all cells go into one queue on one process
pool. Writes ``OUT/sweep.csv`` (one row per cell: mean ± s.e. over seeds of the final normalised
return, the best during the search, and how many seeds ever moved the object) and prints it.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import itertools
import os
from pathlib import Path

import numpy as np

from planboot.experiments.executors import execute
from planboot.experiments.run_config import Experiment
from planboot.experiments.runner import jobs_of, start_run
from planboot.experiments.stats import standard_error
from planboot.experiments.store import RunStore
from planboot.planning.ompl_planner import quiet_ompl
from planboot.tasks.spec import load_task

GRIDS = {
    "dmp": {"search.random_weight_std": [0.02, 0.05, 0.1, 0.2], "dmp.random_weight_std": [10.0, 50.0, 150.0, 400.0]},
    "mlp": {"mlp.random_init_log_std": [-1.0, -0.5, 0.0, 0.5]},
}


def with_values(task, values: dict):
    for key, v in values.items():
        table, name = key.split(".")
        task = dataclasses.replace(task, **{table: dataclasses.replace(getattr(task, table), **{name: v})})
    return task


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("task")
    ap.add_argument("out", type=Path)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2,...",
        help="the values of one swept key instead of the default grid's",
    )
    args = ap.parse_args()
    quiet_ompl()
    base = load_task(args.task)
    grid = dict(GRIDS[base.policy])
    for g in args.grid:
        key, values = g.split("=", 1)
        grid[key] = [float(v) for v in values.split(",")]
    its = args.iterations or base.search.iterations
    cells, jobs = [], []
    for combo in itertools.product(*grid.values()):
        values = dict(zip(grid, combo))
        task = with_values(base, values)
        task = dataclasses.replace(task, search=dataclasses.replace(task.search, iterations=its))
        exp = Experiment(task, ("random",), tuple(range(args.seeds)), its, task.search.rollouts)
        store = RunStore(args.out / ",".join(f"{k}={v:g}" for k, v in values.items()))
        start_run(exp, store, log=lambda *a: None)
        cells.append((values, store))
        jobs += jobs_of(exp, store.root)[0]
    failures = execute(jobs, "process", workers=args.workers)
    for f in failures:
        print("FAILED", f.job.name, f.job.out, f.error)
    out_rows = []
    for values, store in cells:
        rows = store.rows()
        final = [r["normalized_return"] for r in rows if r["iteration"] == its]
        best = [max(r["normalized_return"] for r in rows if r["seed"] == s) for s in range(args.seeds)]
        start = base.object.start
        moved = sum(
            any(abs(r["object_final"] - start) > 1e-3 for r in rows if r["seed"] == s) for s in range(args.seeds)
        )
        out_rows.append(
            {
                **values,
                "seeds": args.seeds,
                "iterations": its,
                "final_mean": float(np.mean(final)),
                "final_se": standard_error(final),
                "best_mean": float(np.mean(best)),
                "seeds_moved_object": moved,
            }
        )
    with open(args.out / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(out_rows[0]))
        w.writeheader()
        w.writerows(out_rows)
    for r in sorted(out_rows, key=lambda r: -r["final_mean"]):
        print(", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in r.items()))


if __name__ == "__main__":
    main()

"""The random baselines' exploration, swept: docs/random_baselines.md.

    python scripts/sweep_random.py drawer OUT [--seeds 2] [--iterations 15]
    python scripts/sweep_random.py tball OUT
    python scripts/sweep_random.py microwave OUT [--iterations 20]
    python scripts/sweep_random.py drawer OUT --grid dmp.random_weight_std=400,1000,2500

DMP tasks: a grid over the random arm's initial exploration σ (``pi2cma.random_weight_std``,
relative to the forcing scale, as the planner arm's ``pi2cma.weight_std``) and the random DMP's
weight scale (``dmp.random_weight_std``). MLP tasks: random NPG's initial log-std
(``mlp.random_init_log_std``). Every cell is ``planboot run TASK --init random --seeds N
--iterations E --set KEY=V ...`` (the keys set as ``--set`` does, recorded in its config.json), in
its own run directory ``OUT/<key>=<value>,.../`` (resumable); all cells go into one queue on one
process pool. Writes ``OUT/sweep.csv`` (one row per cell: mean ± s.e. over seeds of the final
normalised return, the best during the search, and how many seeds ever moved the object) and prints
it; ``scripts/publish_sweep.py`` publishes the cells' table from their run directories. A ``--grid``
key replaces the default grid's key of that name and adds any other.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
from pathlib import Path

import numpy as np

from planboot.experiments.executors import execute
from planboot.experiments.report import finish_run
from planboot.experiments.run_config import Experiment
from planboot.experiments.runner import jobs_of, run_job, start_run
from planboot.experiments.stats import standard_error
from planboot.experiments.store import RunStore
from planboot.planning.ompl_planner import quiet_ompl
from planboot.tasks.spec import load_task

GRIDS = {
    "dmp": {"pi2cma.random_weight_std": [0.02, 0.05, 0.1, 0.2], "dmp.random_weight_std": [10.0, 50.0, 150.0, 400.0]},
    "mlp": {"mlp.random_init_log_std": [-1.0, -0.5, 0.0, 0.5]},
}


def cell_experiment(name: str, values: dict, seeds: int, iterations: int | None) -> Experiment:
    """The random arm of ``planboot run NAME --init random --seeds SEEDS --iterations E --set K=V ...``
    for the cell ``values`` ({key: value}); E is the task file's ``[search] iterations`` when None."""
    overrides = tuple(f"{k}={v:g}" for k, v in values.items())
    task = load_task(name, overrides)
    its = iterations or task.search.iterations
    return Experiment(task, ("random",), tuple(range(seeds)), its, task.search.rollouts, overrides=overrides)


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
    cells, exps, jobs = [], [], []
    for combo in itertools.product(*grid.values()):
        values = dict(zip(grid, combo))
        exp = cell_experiment(args.task, values, args.seeds, its)
        store = RunStore(args.out / ",".join(f"{k}={v:g}" for k, v in values.items()))
        start_run(exp, store, log=lambda *a: None, checkpoints="last")
        cells.append((values, store))
        exps.append(exp)
        jobs += jobs_of(exp, store.root)[0]
    failures = execute(jobs, "process", run=run_job, workers=args.workers, log=lambda *a: None)
    for f in failures:
        print("FAILED", f.job.init, f.job.seed, f.job.out, f.error)
    out_rows = []
    for (values, store), exp in zip(cells, exps):
        finish_run(exp, store, [f for f in failures if Path(f.job.out) == store.root])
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

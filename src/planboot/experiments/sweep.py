"""Parameter studies on Ray Tune: ``planboot sweep TASK --grid KEY=V1,V2 ... --seeds N``.

Every point of the grid (the product of the ``--grid`` values) is one Tune trial. A trial is a
planboot experiment of the task with the point's values set as ``--set`` overrides
(``tasks.spec.apply_overrides``: validated exactly as the task file), its arms on seeds 0..N-1, in
its own run directory ``OUT/trials/NAME/`` (planboot's format: results.csv, checkpoints,
summary.json, ...). Tune schedules the trials (``max_concurrent_trials`` = ``--workers``) on a local
Ray instance, or on a cluster with ``--address``; Tune's own experiment state is ``OUT/tune/``.

An interrupted sweep resumes with the same command: ``Tuner.restore`` skips the finished trials,
and an unfinished trial's run directory resumes after its last stored iteration, so nothing is
computed twice. The result is ``OUT/sweep.csv`` / ``sweep.md`` / ``sweep.json`` (one row per point
and arm: final normalised return, mean ± standard error over seeds, and the success rate) and
``OUT/sweep.png`` (final normalised return against each swept parameter, one line per value of
the others).
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import itertools
import json
import math
from pathlib import Path

from planboot.errors import ConfigError
from planboot.experiments.executors import ray_session
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.experiments.store import CHECKPOINTS
from planboot.experiments.tracking import check_trackers
from planboot.io import atomic_write_bytes, atomic_write_json
from planboot.tasks.spec import TaskSpec, parse_override, task_from_mapping, upgrade_task_dict


@dataclasses.dataclass(frozen=True)
class Grid:
    """The swept keys and their values, in the order given (``--grid KEY=V1,V2``)."""

    keys: tuple[str, ...]
    values: tuple[tuple[str, ...], ...]

    def points(self) -> list[tuple[tuple[str, str], ...]]:
        """Every point, as (key, value text) pairs; the first key varies slowest."""
        return [tuple(zip(self.keys, combo)) for combo in itertools.product(*self.values)]


def parse_grid(texts: list[str]) -> Grid:
    """``["npg.dapg_lambda0=0,0.01,0.1", "search.rollouts=10,20"]`` -> a :class:`Grid`; a one-line
    error naming ``--grid`` for a malformed one (no ``=``, no values, a key given twice)."""
    if not texts:
        raise ConfigError("--grid", None, "at least one KEY=V1,V2,... (e.g. npg.dapg_lambda0=0,0.01,0.1)")
    keys, values = [], []
    for text in texts:
        key, sep, rest = text.partition("=")
        vals = tuple(v.strip() for v in rest.split(",")) if sep else ()
        if not sep or not key.strip() or not vals or any(not v for v in vals):
            raise ConfigError(
                "--grid", text, "KEY=V1,V2,... with at least one value (e.g. npg.dapg_lambda0=0,0.01,0.1)"
            )
        key = key.strip()
        parse_override(f"{key}={vals[0]}")  # the key's syntax, as --set checks it
        if key in keys:
            raise ConfigError("--grid", text, f"each key once ({key} is given twice)")
        if len(set(vals)) != len(vals):
            raise ConfigError("--grid", text, "distinct values")
        keys.append(key)
        values.append(vals)
    return Grid(tuple(keys), tuple(values))


def point_name(point) -> str:
    """A trial's directory name: ``dapg_lambda0=0.1,rollouts=10`` (the last part of each key; a
    short hash when that is not unique or not a safe file name)."""
    name = ",".join(f"{k.rsplit('.', 1)[-1]}={v}" for k, v in point)
    safe = all(c.isalnum() or c in "=,._-" for c in name) and len(name) < 120
    return name if safe else "point-" + hashlib.sha256(repr(point).encode()).hexdigest()[:10]


@dataclasses.dataclass(frozen=True)
class Sweep:
    task: TaskSpec  # the task before the grid's overrides
    grid: Grid
    inits: tuple[str, ...]
    seeds: int
    iterations: int | None
    rollouts: int | None
    out: Path
    checkpoints: str = "last"  # each trial's: its newest only (what resume needs), or "all"
    trackers: tuple[str, ...] | None = None  # each trial's --log (None: the trial directory's own choice)

    def trial_task(self, point) -> TaskSpec:
        return task_from_mapping(self.task.to_dict(), [f"{k}={v}" for k, v in point])

    def trial_dir(self, point) -> Path:
        return self.out / "trials" / point_name(point)


def plan_sweep(
    task: TaskSpec,
    grid_texts: list[str],
    inits,
    seeds: int,
    iterations,
    rollouts,
    out,
    checkpoints: str = "last",
    trackers=None,
) -> Sweep:
    """Check everything before anything runs: the grid, each point's task (validated as a file, a
    bad value a one-line error naming it), the arms and budgets; and that ``out`` holds no other
    sweep. ``checkpoints`` and ``trackers`` are each trial's (``run_experiment``'s): what it keeps and
    where it also logs, not part of the sweep (a resume may change them)."""
    if checkpoints not in CHECKPOINTS:
        raise ConfigError("--checkpoints", checkpoints, f"one of {', '.join(CHECKPOINTS)}")
    if trackers is not None:
        trackers = tuple(check_trackers(trackers))
    grid = parse_grid(grid_texts)
    sweep = Sweep(
        task,
        grid,
        tuple(inits or ("planner",)),
        seeds,
        iterations,
        rollouts,
        Path(out).resolve(),
        checkpoints,
        trackers,
    )
    names = {}
    for point in grid.points():
        make_experiment(sweep.trial_task(point), list(sweep.inits), seeds, iterations, rollouts)
        names.setdefault(point_name(point), point)
    if len(names) != len(grid.points()):  # (distinct values make distinct names; a guard all the same)
        raise ConfigError("--grid", grid_texts, "points with distinct names")
    spec = {
        "task": task.to_dict(),
        "grid": {k: list(v) for k, v in zip(grid.keys, grid.values)},
        "inits": list(sweep.inits),
        "seeds": seeds,
        "iterations": iterations,
        "rollouts": rollouts,
    }
    path = sweep.out / "sweep_config.json"
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if isinstance(old, dict) and isinstance(old.get("task"), dict):  # written before a newer table: today's layout
            old = {**old, "task": json.loads(json.dumps(upgrade_task_dict(old["task"])))}
        if old != json.loads(json.dumps(spec)):
            raise ConfigError(
                "--out",
                str(sweep.out),
                "a new directory, or the one of this same sweep (it holds another sweep's configuration)",
            )
    else:
        sweep.out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, spec)
    return sweep


def _trial(config: dict, sweep: Sweep) -> None:
    """One Tune trial: the point's experiment into its run directory (resumes), then its report."""
    from ray import tune  # optional: ray[tune]; this runs in a Tune trial

    point = tuple(tuple(p) for p in config["point"])
    task = sweep.trial_task(point)
    exp = make_experiment(
        task, list(sweep.inits), sweep.seeds, sweep.iterations, sweep.rollouts, overrides=[f"{k}={v}" for k, v in point]
    )
    res = run_experiment(
        exp,
        sweep.trial_dir(point),
        workers=1,
        executor="serial",
        log=lambda *a: None,
        checkpoints=sweep.checkpoints,
        trackers=None if sweep.trackers is None else list(sweep.trackers),
    )
    report = {"failures": len(res["failures"])}
    for arm in res["summary"].values():
        if "final_mean" in arm:
            report[f"{arm['init']}/final_mean"] = arm["final_mean"]
            report[f"{arm['init']}/final_se"] = arm["final_se"]
    tune.report(report)


def run_sweep(sweep: Sweep, workers: int = 1, address: str | None = None, log=print) -> list[dict]:
    """Run (or resume) the sweep on Ray Tune; write the table and the plot; return the rows."""
    # Tune's older progress output (read when the sweep runs: its newer one prints a table per
    # trial), set only while Ray works for the sweep, as what ray_session sets
    with ray_session(workers, address, extra_env={"RAY_AIR_NEW_OUTPUT": "0"}):
        from ray import tune  # optional: ray[tune], imported inside ray_session's environment

        trainable = tune.with_resources(tune.with_parameters(_trial, sweep=sweep), {"cpu": 1})
        path = sweep.out / "tune"
        points = [list(map(list, p)) for p in sweep.grid.points()]
        if tune.Tuner.can_restore(str(path)):
            log(f"resuming {sweep.out} (finished trials are kept)")
            tuner = tune.Tuner.restore(str(path), trainable=trainable, resume_errored=True, restart_errored=False)
        else:
            tuner = tune.Tuner(
                trainable,
                param_space={"point": tune.grid_search(points)},
                tune_config=tune.TuneConfig(max_concurrent_trials=workers),
                run_config=tune.RunConfig(
                    name="tune",
                    storage_path=str(sweep.out),
                    verbose=0,
                    failure_config=tune.FailureConfig(max_failures=1),
                ),
            )
        log(
            f"sweep: {len(points)} points x {sweep.seeds} seeds of {', '.join(sweep.inits)} on Ray Tune, "
            f"{workers} at once; trial run directories under {sweep.out / 'trials'}"
        )
        tuner.fit()
    rows = sweep_rows(sweep)
    write_outputs(sweep, rows)
    return rows


def sweep_rows(sweep: Sweep) -> list[dict]:
    """One row per (point, arm), from each trial's run directory (its summary.json): planboot's own
    record, whatever Tune kept."""
    rows = []
    for point in sweep.grid.points():
        path = sweep.trial_dir(point) / "summary.json"
        summary = json.loads(path.read_text()) if path.is_file() else {}
        for init in sweep.inits:
            arm = summary.get(f"{sweep.task.name}/{init}", {})
            rows.append(
                {
                    **dict(point),
                    "init": init,
                    "method": arm.get("method", init),
                    "seeds": arm.get("seeds", 0),
                    "final_iteration": arm.get("final_iteration"),
                    "final_mean": arm.get("final_mean"),
                    "final_se": arm.get("final_se"),
                    "final_success_rate": arm.get("final_success_rate"),
                    "failed": len(arm.get("failed", [])),
                    "run_dir": str(sweep.trial_dir(point)),
                }
            )
    return rows


def _num(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def sweep_markdown(sweep: Sweep, rows: list[dict]) -> str:
    keys = list(sweep.grid.keys)
    head = [*keys, "method", "seeds", "final normalised return (mean ± s.e.)", "success"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        fm = "—" if r["final_mean"] is None else f"{r['final_mean']:.3f} ± {r['final_se'] or 0:.3f}"
        sr = "—" if r["final_success_rate"] is None else f"{100 * r['final_success_rate']:.0f}%"
        lines.append("| " + " | ".join([*(str(r[k]) for k in keys), r["method"], str(r["seeds"]), fm, sr]) + " |")
    return (
        f"{sweep.task.name}: final normalised return at iteration {rows[0]['final_iteration'] if rows else '?'}, "
        f"mean ± standard error over seeds 0..{sweep.seeds - 1}\n\n" + "\n".join(lines) + "\n"
    )


def write_outputs(sweep: Sweep, rows: list[dict]) -> None:
    """sweep.csv, sweep.md, sweep.json and sweep.png in the sweep's directory (atomically)."""
    cols = [
        *sweep.grid.keys,
        "init",
        "method",
        "seeds",
        "final_iteration",
        "final_mean",
        "final_se",
        "final_success_rate",
        "failed",
        "run_dir",
    ]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(sweep.out / "sweep.csv", buf.getvalue().encode())
    atomic_write_bytes(sweep.out / "sweep.md", sweep_markdown(sweep, rows).encode())
    atomic_write_json(
        sweep.out / "sweep.json",
        {"task": sweep.task.name, "grid": dict(zip(sweep.grid.keys, map(list, sweep.grid.values))), "rows": rows},
    )
    plot_sweep(sweep, rows, sweep.out / "sweep.png")


def plot_sweep(sweep: Sweep, rows: list[dict], path: Path) -> None:
    """Final normalised return (mean ± s.e.) against each swept parameter: one panel per key, one
    line per (arm, values of the other keys). Numeric values on a linear axis, others categorical."""
    import matplotlib  # heavy, and only for the plot: its file back end chosen before pyplot is imported

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(sweep.grid.keys)
    fig, axes = plt.subplots(1, len(keys), figsize=(4.5 * len(keys), 3.6), squeeze=False)
    for ax, key in zip(axes[0], keys):
        values = list(sweep.grid.values[keys.index(key)])
        numeric = all(_num(v) is not None for v in values)
        others = [k for k in keys if k != key]
        groups: dict[tuple, list[dict]] = {}
        for r in rows:
            groups.setdefault((r["init"], *(r[k] for k in others)), []).append(r)
        for gkey, grows in groups.items():
            pts = [(values.index(r[key]), r) for r in grows if r["final_mean"] is not None]
            pts.sort(key=lambda p: _num(p[1][key]) if numeric else p[0])
            if not pts:
                continue
            x = [_num(r[key]) if numeric else i for i, r in pts]
            y = [r["final_mean"] for _, r in pts]
            e = [r["final_se"] or 0.0 for _, r in pts]
            # each point's own method: along npg.dapg_lambda0 the λ0 = 0 point is NPG, the others DAPG
            label = " / ".join(dict.fromkeys(r["method"] for _, r in pts)) + "".join(
                f", {k.rsplit('.', 1)[-1]}={v}" for k, v in zip(others, gkey[1:])
            )
            ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label=label)
        if not numeric:
            ax.set_xticks(range(len(values)), values)
        ax.set_xlabel(key)
        ax.set_ylabel("final normalised return")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(f"{sweep.task.name}: mean ± s.e. over {sweep.seeds} seed(s)", fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())

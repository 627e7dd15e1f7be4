"""How good must the kinematic estimate be? The planner-initialised experiment at several noise levels.

``ablate_noise`` runs, for each noise level σ and each seed k, the planner arm of Algorithm 1 on a
planner model perturbed by ``tasks.spec.NoiseSpec`` with seed k (so every seed is its own draw of
the model's errors) and the simulator's truth unchanged. One level σ (metres) sets every term:

    origin_std = grasp_std = σ                    (m)
    axis_std   = ANGLE_PER_METRE · σ              (rad; 2 rad/m: σ = 0.05 m ↔ 0.1 rad ≈ 5.7°)
    limits_std = σ for a prismatic joint, ANGLE_PER_METRE · σ for a revolute one

It writes ``OUT/level_<σ>/seed_<k>/`` run directories (``planboot run``'s format), ``ablation.csv``
(one row per level and seed), ``summary.json`` and ``ablation.png``: iteration-0 and final
normalised return, mean ± s.e. over seeds, against σ. A seed whose noisy model cannot be planned
(``PlanningError``) is recorded with the failing stage; it counts as a normalised return of 0 (no
demonstration: the robot does nothing), and the plot says how many seeds planned.
"""

from __future__ import annotations

import csv
import dataclasses
import io
from pathlib import Path

import numpy as np

from planboot import suites
from planboot.errors import ConfigError, PlanningError
from planboot.experiments.executors import execute
from planboot.experiments.plots import save_figure
from planboot.experiments.runner import Experiment, Progress, count_rows, finish_run, jobs_of, run_job, start_run
from planboot.experiments.stats import standard_error
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_bytes, atomic_write_json
from planboot.tasks.spec import NoiseSpec, TaskSpec, override_texts

ANGLE_PER_METRE = 2.0  # rad of angular σ per metre of positional σ


def noise_at(task: TaskSpec, level: float, seed: int) -> NoiseSpec:
    revolute = suites.of(task).object_model(task).joint_type == "revolute"
    ang = ANGLE_PER_METRE * level
    return NoiseSpec(axis_std=ang, origin_std=level, grasp_std=level, limits_std=ang if revolute else level, seed=seed)


def ablate_noise(
    task: TaskSpec,
    levels,
    seeds: int = 3,
    iterations: int | None = None,
    rollouts: int | None = None,
    out: str | Path = "runs/ablate_noise",
    executor: str = "process",
    workers: int = 1,
    address: str | None = None,
    log=print,
    overrides=(),
) -> dict:
    """The planner arm of ``task`` at each noise level in ``levels`` (m; angles ``ANGLE_PER_METRE``
    times that), ``seeds`` model draws each; ``overrides``: the ``--set`` texts ``task`` was loaded
    with (recorded in each run's config.json; they may not set ``noise``, which the ablation sets)."""
    bad = [o for o in override_texts(overrides) if o.split("=", 1)[0].strip().split(".")[0].strip() == "noise"]
    if bad:
        raise ConfigError("--set", bad[0], "no noise.* key with ablate noise (the ablation sets [noise] itself)")
    levels = [float(v) for v in levels]
    if not levels or any(not np.isfinite(v) or v < 0 for v in levels) or len(set(levels)) != len(levels):
        raise ConfigError("--levels", ",".join(map(str, levels)), "distinct noise levels >= 0 (metres)")
    if seeds < 1:
        raise ConfigError("--seeds", seeds, "an integer >= 1")
    out = Path(out)
    iterations = task.search.iterations if iterations is None else iterations
    rollouts = task.search.rollouts if rollouts is None else rollouts
    cells, failed_plans = [], {}
    stores = []
    import contextlib

    with contextlib.ExitStack() as stack:
        for level in levels:
            for k in range(seeds):
                t = dataclasses.replace(
                    task,
                    noise=noise_at(task, level, k),
                    search=dataclasses.replace(task.search, iterations=iterations, rollouts=rollouts),
                )
                exp = Experiment(t, ("planner",), (k,), iterations, rollouts, overrides=override_texts(overrides))
                store = RunStore(out / f"level_{level:g}" / f"seed_{k}")
                stack.enter_context(store.lock())
                unplanned = start_run(exp, store, log=lambda *a: None)
                if unplanned:  # demos.shared: planned here, before the runs
                    failed_plans[(level, k)] = str(unplanned["planner"])
                    log(f"noise {level:g} m, seed {k}: no demonstration ({failed_plans[(level, k)]})")
                    continue
                cells.append((level, k, exp, store))
                stores.append((exp, store))
        jobs = [j for _, _, exp, store in cells for j in jobs_of(exp, store.root)[0]]
        total = len(jobs) * (iterations + 1)
        log(
            f"noise ablation of {task.name}: levels {', '.join(f'{v:g}' for v in levels)} m x {seeds} seeds, "
            f"{len(jobs)} runs of {iterations} updates"
        )
        progress = Progress(total, "ablate")
        poll = lambda: progress.update(count_rows(stores))  # noqa: E731
        failures = execute(
            jobs, executor, run=run_job, workers=workers, address=address, poll=poll, log=lambda *a: None
        )
        progress.close()
        # a run whose own planning failed (each seed plans its demos in its run): no demonstration
        by_dir = {f.job.out: f for f in failures}
        for level, k, exp, store in list(cells):
            f = by_dir.get(str(store.root))
            if f is not None and f.kind == PlanningError.__name__:
                failed_plans[(level, k)] = f.error.split(": ", 1)[1]
                log(f"noise {level:g} m, seed {k}: no demonstration ({failed_plans[(level, k)]})")
                cells.remove((level, k, exp, store))
        failures = [f for f in failures if f.kind != PlanningError.__name__]
        for f in failures:
            log(f"run {f.job.name} failed: {f.error}")
        rows = []
        for level, k, exp, store in cells:
            finish_run(exp, store, failures)
            done = {r["iteration"]: r for r in store.completed(task.name, "planner", k)}
            rows.append(
                {
                    "level": level,
                    "seed": k,
                    "planned": True,
                    "iteration0": done.get(0, {}).get("normalized_return", float("nan")),
                    "final": done.get(iterations, {}).get("normalized_return", float("nan")),
                    "object0": done.get(0, {}).get("object_final", float("nan")),
                    "object_final": done.get(iterations, {}).get("object_final", float("nan")),
                    "error": "",
                }
            )
        for (level, k), err in failed_plans.items():
            rows.append(
                {
                    "level": level,
                    "seed": k,
                    "planned": False,
                    "iteration0": 0.0,
                    "final": 0.0,
                    "object0": task.object.start,
                    "object_final": task.object.start,
                    "error": err,
                }
            )
        rows.sort(key=lambda r: (r["level"], r["seed"]))
        summary = _summary(rows, levels, iterations)
        summary["failed_runs"] = [f.to_dict() for f in failures]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows({**r, "planned": int(r["planned"])} for r in rows)
        atomic_write_bytes(out / "ablation.csv", buf.getvalue().encode())
        atomic_write_json(out / "summary.json", summary)
        plot_ablation(summary, out / "ablation.png", task.name)
        return summary


def _summary(rows, levels, iterations) -> dict:
    out = {
        "levels": [],
        "iterations": iterations,
        "mapping": {
            "origin_std_m": "level",
            "grasp_std_m": "level",
            "axis_std_rad": f"{ANGLE_PER_METRE} * level",
            "limits_std": f"level (prismatic, m) or {ANGLE_PER_METRE} * level (revolute, rad)",
        },
    }
    for level in levels:
        rs = [r for r in rows if r["level"] == level]
        entry = {"level": level, "seeds": len(rs), "planned": sum(r["planned"] for r in rs)}
        for key in ("iteration0", "final", "object0", "object_final"):
            v = np.array([r[key] for r in rs], dtype=float)
            v = v[np.isfinite(v)]
            entry[f"{key}_mean"] = float(v.mean()) if len(v) else None
            entry[f"{key}_se"] = standard_error(v)
        out["levels"].append(entry)
    return out


def plot_ablation(summary: dict, path: Path, name: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lv = [e["level"] for e in summary["levels"]]
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for key, label, c in (
        ("iteration0", "iteration 0 (the cloned plan)", "tab:gray"),
        ("final", f"after {summary['iterations']} updates", "tab:blue"),
    ):
        m = np.array([e[f"{key}_mean"] if e[f"{key}_mean"] is not None else np.nan for e in summary["levels"]])
        se = np.array([e[f"{key}_se"] for e in summary["levels"]])
        ax.errorbar(lv, m, yerr=se, marker="o", capsize=3, color=c, label=label)
    for e in summary["levels"]:
        if e["planned"] < e["seeds"]:
            ax.annotate(
                f"{e['planned']}/{e['seeds']} planned",
                (e["level"], 0),
                fontsize=7,
                ha="left",
                va="bottom",
                rotation=90,
                xytext=(3, 4),
                textcoords="offset points",
            )
    ax.set_xlabel(f"kinematic-model noise σ (m; angles {ANGLE_PER_METRE:g}·σ rad)")
    ax.set_ylabel("normalised return  1 - R / R_idle")
    ax.set_title(f"{name}: planner init vs error of the kinematic estimate")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    fig.tight_layout()
    return save_figure(fig, path)[0]

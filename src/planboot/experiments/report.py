"""What a finished (or interrupted) run reports: its summary.json and curves.png, the cost of its
demonstrations (the bootstrap block), and the table ``planboot run`` prints.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from planboot.experiments.demo_prep import DEMO_DIRS, demo_dir
from planboot.experiments.plots import curves, object_axis
from planboot.experiments.ppb import horizon_line, success_criterion
from planboot.experiments.run_config import Experiment
from planboot.experiments.stats import estimate_text, summarise
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_json
from planboot.planning.demo import DemoSet
from planboot.registry import method_label, method_labels
from planboot.tasks.spec import TaskSpec


def finish_run(exp: Experiment, store: RunStore, failures=()) -> dict:
    """Write the run's summary.json (failed runs included) and curves.png; returns both."""
    task = exp.resolved_task()
    rows = [r for r in store.rows() if r["task"] == task.name]
    summary = rows_summary(task, exp.inits, exp.iterations, rows)
    methods = {
        **method_labels(task),
        **{i: method_label(task, i) for i in sorted({*exp.inits, *(r["init"] for r in rows)})},
    }
    # in (init, seed) order, whatever order the workers finished in: the same summary from any executor
    failed = sorted(
        (f.to_dict() for f in failures if f.job.task.name == task.name), key=lambda f: (f["init"], f["seed"])
    )
    for f in failed:  # listed with its arm: which seeds failed, and why
        arm = summary.setdefault(
            f"{task.name}/{f['init']}",
            {"task": task.name, "init": f["init"], "method": methods.get(f["init"], f["init"]), "seeds": 0},
        )
        arm.setdefault("failed", []).append(
            {"seed": f["seed"], "error": f["error"], "kind": f["kind"], "attempts": f["attempts"]}
        )
    for init in DEMO_DIRS:  # each arm whose demos are its own (planned, recorded or the suite's expert's)
        arm = summary.get(f"{task.name}/{init}")
        if arm is not None and init in exp.inits:
            arm["bootstrap"] = bootstrap_summary(store.root, task, init, exp.seeds)
    atomic_write_json(store.root / "summary.json", summary)
    if rows:
        label, goal = object_axis(task.to_dict())
        curves(
            rows,
            store.root / "curves.png",
            labels=methods,
            object_label=label,
            goal=goal,
            steps_per_episode=task.n_steps,
        )
    return {"out": str(store.root), "summary": summary, "failures": failed}


def rows_summary(task: TaskSpec, inits, iterations: int, rows: list[dict]) -> dict:
    """summary.json as the rows alone give it (no failures, no bootstrap block: those need the
    run's failures and its demonstrations): per arm its method, statistics and success criterion.
    ``rows``: the task's rows of results.csv."""
    # every arm named, whatever arms exist (method_label gives an unknown init back as itself)
    methods = {
        **method_labels(task),
        **{i: method_label(task, i) for i in sorted({*inits, *(r["init"] for r in rows)})},
    }
    summary = summarise(rows, iteration_final=iterations, methods=methods, steps_per_episode=task.n_steps)
    for arm in summary.values():
        arm["success_criterion"] = success_criterion(task)
    return summary


def bootstrap_summary(out: Path, task: TaskSpec, init: str, seeds) -> dict:
    """What the bootstrap of an arm fitted to demonstrations cost, per seed and on average: the
    planning wall time (Algorithm 2, all ``demos.n`` attempts; 0 for recorded demos) and the
    simulator episodes spent executing the demos (already in the ``episodes`` column), with how many
    demos were kept and how far they moved the object when executed. ``missing``: the seeds whose
    demonstrations are not in the run directory (one copied without its ``demos/``, e.g. a published
    reproduction's rows in a fresh checkout): what they cost is not known here, and not counted."""
    per_seed, long, missing, expert = [], [], [], None
    for seed in seeds:
        root = demo_dir(out, task, init, seed)
        if not DemoSet.exists(root):
            missing.append(int(seed))
            continue
        rep = json.loads((root / "report.json").read_text())
        moved = [e["executed_progress"] for e in rep["executed"] if e["demo"] in rep["kept"]]
        long += [{**e, "demo": f"{e['demo']} of seed {seed}"} for e in rep.get("longer_than_horizon", [])]
        expert = rep.get("expert", expert)
        per_seed.append(
            {
                "seed": int(seed),
                "planning_seed": rep.get("planning_seed"),
                "planning_seconds": float(rep.get("planning_seconds", 0.0)),
                "episodes": len(rep["executed"]),
                "planned": rep["planned"] or len(rep["executed"]),
                "kept": len(rep["kept"]),
                "executed_progress_min": min(moved),
                "executed_progress_max": max(moved),
            }
        )
    out_d = {
        "shared": bool(task.demos.shared) if init == "planner" else True,
        "per_seed": per_seed,
        "horizon": task.horizon,
        "longer_than_horizon": long,
        "missing": missing,
        **({"expert": expert} if expert is not None else {}),
    }
    if per_seed:
        out_d.update(bootstrap_means(per_seed))
    return out_d


def bootstrap_means(per_seed: list[dict]) -> dict:
    """A bootstrap block's averages over its ``per_seed`` entries: planning wall time and demo episodes."""
    return {
        "planning_seconds_mean": float(np.mean([p["planning_seconds"] for p in per_seed])),
        "episodes_mean": float(np.mean([p["episodes"] for p in per_seed])),
    }


def format_summary(summary: dict) -> str:
    """The table ``planboot run`` prints: normalised return at iteration 0 and at the end, mean ±
    s.e. over seeds, the final interquartile mean with its 95 % stratified-bootstrap CI over seeds
    (``experiments.stats.iqm_ci``), and where the object ended (mean over seeds) with the success rate."""
    w = max([len(s.get("method", s["init"])) for s in summary.values()] + [6])
    free = any(s.get("final_left_tee_rate") is not None for s in summary.values())
    suite = any(str(s.get("success_criterion", "")).startswith("suite") for s in summary.values())
    head = "suite success" if suite else "success"
    lines = [
        f"{'task':<10} {'method':<{w}} {'seeds':>5}  {'iteration 0':>17}  {'final':>17}  {'IQM [95% CI]':<24}  "
        f"{'object 0 → final':>16} {head:>7}"
        + (f" {'left tee 0 → final':>18}" if free else "")
        + "   (normalised return, mean ± s.e., final IQM [95 % bootstrap CI over seeds]; "
        "object q_O at the end of the episode, mean)"
    ]
    for s in summary.values():
        if "final_mean" not in s:  # every seed of this arm failed
            lines.append(f"{s['task']:<10} {s.get('method', s['init']):<{w}} {0:>5}  (no completed run)")
            continue
        iqm = estimate_text(s.get("final_iqm"), s.get("final_iqm_ci"))
        line = (
            f"{s['task']:<10} {s.get('method', s['init']):<{w}} {s['seeds']:>5}  "
            f"{s['iteration0_mean']:>8.3f} ± {s['iteration0_se']:<6.3f}  "
            f"{s['final_mean']:>8.3f} ± {s['final_se']:<6.3f}  {iqm:<24}  "
            f"{s['iteration0_object_mean']:>7.3f} → {s['final_object_mean']:<6.3f} {s['final_success_rate']:>{len(head)}.0%}"
        )
        if free:
            a, b = s.get("iteration0_left_tee_rate"), s.get("final_left_tee_rate")
            line += f" {'' if a is None else f'{a:.0%}':>9} → {'' if b is None else f'{b:.0%}':<6}"
        lines.append(line + f"   (iteration {s['final_iteration']})")
    for s in summary.values():
        b = s.get("bootstrap")
        if b and b["per_seed"]:
            where = "one set shared by every seed" if b["shared"] else "each seed its own"
            lines.append(
                f"{s['task']}/{s['init']} demonstrations ({where}): planning {b['planning_seconds_mean']:.1f} s "
                f"and {b['episodes_mean']:.3g} executed episodes per seed (counted in `episodes`)"
            )
            for p in b["per_seed"] if not b["shared"] else b["per_seed"][:1]:
                lines.append(
                    f"  seed {p['seed']}: kept {p['kept']} of {p['planned']}, executed: object "
                    f"{100 * p['executed_progress_min']:.0f}-{100 * p['executed_progress_max']:.0f}% of the way"
                )
            long = b.get("longer_than_horizon", [])
            if long:
                shown = (
                    long
                    if not b["shared"]
                    else [
                        {**e, "demo": e["demo"].split(" of seed")[0]} for e in long if e["demo"].endswith(" of seed 0")
                    ]
                )
                lines.append(f"  {horizon_line(shown, b['horizon'])}")
    for s in summary.values():
        for f in s.get("failed", []):
            lines.append(f"FAILED {s['task']}/{s['init']}/seed {f['seed']}: {f['error']}")
    return "\n".join(lines)

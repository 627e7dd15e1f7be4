"""The paper's Figure 3 in one command: every task, planner vs random initialisation, over many seeds.

``reproduce`` runs, for each task, the same experiment ``planboot run`` runs (planner and random
init, ``seeds`` seeds, the task file's budgets, or the smaller ``QUICK`` ones), with all
(task, init, seed) runs of all tasks in one queue on one executor, so that the cores stay busy to the
end. It writes::

    OUT/<task>/          a run directory per task, in ``planboot run``'s format (resumable)
    OUT/figure3.png/.pdf one panel per task: normalised return vs iteration, mean ± s.e. over seeds per
                         init (microwave: environment samples on the top axis)
    OUT/summary.json/.md per task and init: iteration-0 and final means ± s.e., seeds, and a two-sided
                         Welch t-test and Mann-Whitney U test between the inits at the final iteration

Rerunning the same command on the same OUT resumes every unfinished run after its last stored
iteration; the results equal an uninterrupted run's, whatever the executor and worker count.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

from planboot.errors import ConfigError
from planboot.experiments.executors import execute
from planboot.experiments.runner import (
    Experiment, Progress, count_rows, finish_run, jobs_of, make_experiment, plural, run_job, start_run, stored_rows,
)
from planboot.experiments.stats import compare_inits
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_bytes, atomic_write_json
from planboot.registry import method_label, method_labels
from planboot.tasks.spec import load_task, with_engine

# Figure 3's panels a, b, c, and the microwave from its first placement (the arm 10 cm from the handle)
TASKS = ("microwave", "microwave-near", "drawer", "tball")
PAPER_SEEDS = 20
# --suite NAME: a benchmark suite's tasks instead (planboot.suites; README, "Suite tasks")
SUITE_TASKS = {"kitchen": ("kitchen-microwave", "kitchen-slide-cabinet", "kitchen-hinge-cabinet",
                           "kitchen-light-switch")}

# --quick: 3 seeds and shorter searches, about 6.5 minutes on 2 cores, 4.5 on MuJoCo (measured: README).
QUICK_SEEDS = 3
QUICK_ITERATIONS = {"drawer": 20, "microwave": 15, "microwave-near": 15, "tball": 30,
                    **{name: 10 for name in SUITE_TASKS["kitchen"]}}

# Wall seconds per iteration of one run on one core of the development machine (2-core, shared),
# measured from full `planboot run` runs: (run time × cores) / (runs × (iterations + 1)). Used only
# to print the expected time before a reproduction starts; the progress display measures its own.
SECONDS_PER_ITERATION = {"drawer": 2.0, "microwave": 6.3, "microwave-near": 6.3, "tball": 1.1}
DEFAULT_SECONDS_PER_ITERATION = 3.0


@dataclass(frozen=True)
class Plan:
    experiments: tuple[Experiment, ...]
    out: Path

    def run_dir(self, exp: Experiment) -> Path:
        return self.out / exp.task.name


def plan_reproduction(tasks=None, seeds: int | None = None, quick: bool = False,
                      iterations: int | None = None, rollouts: int | None = None,
                      out: str | Path = "runs/reproduce", engine: str | None = None,
                      suite: str | None = None) -> Plan:
    """The experiments of a reproduction (validated; nothing is run or written); ``engine``
    overrides every task's ``[sim] engine``; ``suite`` (``SUITE_TASKS``) picks a suite's tasks
    when ``tasks`` is None."""
    if suite is not None and suite not in SUITE_TASKS:
        raise ConfigError("--suite", suite, f"one of {', '.join(SUITE_TASKS)}")
    tasks = list((SUITE_TASKS[suite] if suite else TASKS) if tasks is None else tasks)
    if not tasks:
        raise ConfigError("--tasks", "", "a comma-separated list of tasks")
    if len(set(tasks)) != len(tasks):
        raise ConfigError("--tasks", ",".join(tasks), "each task once")
    seeds = seeds if seeds is not None else (QUICK_SEEDS if quick else PAPER_SEEDS)
    exps = []
    for name in tasks:
        task = with_engine(load_task(name), engine)
        its = iterations if iterations is not None else (QUICK_ITERATIONS.get(task.name) if quick else None)
        exps.append(make_experiment(task, ["planner", "random"], seeds, its, rollouts))
    names = [e.task.name for e in exps]
    if len(set(names)) != len(names):
        raise ConfigError("--tasks", ",".join(tasks), "tasks with distinct names")
    return Plan(tuple(exps), Path(out))


def expected_seconds(plan: Plan, workers: int, done: int = 0) -> float:
    """Expected wall time from the measured per-iteration costs, spread over ``workers``."""
    work, longest = 0.0, 0.0
    for e in plan.experiments:
        per = SECONDS_PER_ITERATION.get(e.task.name, DEFAULT_SECONDS_PER_ITERATION)
        per *= e.rollouts / max(e.task.search.rollouts, 1)
        one = per * (e.iterations + 1)
        work += one * len(e.inits) * len(e.seeds)
        longest = max(longest, one)
    total_its = sum(len(e.inits) * len(e.seeds) * (e.iterations + 1) for e in plan.experiments)
    work *= 1.0 - done / max(total_its, 1)
    return max(work / workers, longest if done == 0 else 0.0)


def reproduce(plan: Plan, executor: str = "process", workers: int = 1, address: str | None = None,
              log=print, checkpoints: str | None = "last") -> dict:
    """Run (or resume) every run of ``plan``; write the figure and the summaries; return the summary.

    ``checkpoints``: a reproduction keeps only each run's newest checkpoint by default (what resume
    needs; 20 seeds of every iteration's would be hundreds of MB); "all" keeps every iteration's."""
    out = plan.out
    out.mkdir(parents=True, exist_ok=True)
    stores = [(e, RunStore(plan.run_dir(e))) for e in plan.experiments]
    with contextlib.ExitStack() as stack:
        for _, store in stores:
            stack.enter_context(store.lock())
        jobs, unplanned = [], []
        for e, store in stores:
            ready, failed = jobs_of(e, store.root, start_run(e, store, log, checkpoints))
            jobs += ready
            unplanned += failed
        # longest runs first, so that no core idles at the end waiting for one long run
        cost = {e.task.name: SECONDS_PER_ITERATION.get(e.task.name, DEFAULT_SECONDS_PER_ITERATION)
                * (e.iterations + 1) for e in plan.experiments}
        jobs.sort(key=lambda j: -cost[j.task.name])
        total = sum(len(e.inits) * len(e.seeds) * (e.iterations + 1) for e in plan.experiments)
        done = count_rows(stores)
        n_workers = workers if executor != "serial" else 1
        eta = expected_seconds(plan, n_workers, done)
        eta_text = f"{eta / 60:.0f} min" if eta >= 90 else f"{eta:.0f} s"
        budgets = ", ".join(f"{e.task.name} {plural(len(e.seeds), 'seed')} x {plural(e.iterations, 'iteration')}"
                            for e in plan.experiments)
        log(f"reproducing {', '.join(e.task.name for e in plan.experiments)}: {len(jobs)} runs ({budgets}), "
            f"{total - done} of {total} iterations to go on {plural(n_workers, executor + ' worker')}; "
            f"expected about {eta_text} (from measured per-iteration costs)")
        progress = Progress(total, "reproduce")
        finals = {(e.task.name, i, s): e.iterations for e in plan.experiments for i in e.inits for s in e.seeds}

        per_it = {e.task.name: cost[e.task.name] / (e.iterations + 1) for e in plan.experiments}
        work = sum(per_it[e.task.name] * len(e.inits) * len(e.seeds) * (e.iterations + 1) for e in plan.experiments)

        def poll():
            mine = stored_rows(stores)
            finished = {(r["task"], r["init"], r["seed"]) for r in mine
                        if finals[(r["task"], r["init"], r["seed"])] == r["iteration"]}
            done_work = sum(per_it[r["task"]] for r in mine) / work
            progress.update(len(mine), f"runs {len(finished)}/{len(jobs)} done", work_done=done_work)

        poll()
        failures = unplanned + execute(jobs, executor, run=run_job, workers=workers, address=address, poll=poll, log=log)
        progress.close()
        per_task = {e.task.name: finish_run(e, store, failures) for e, store in stores}
        rows = {e.task.name: [r for r in store.rows() if r["task"] == e.task.name] for e, store in stores}
        summary = {
            "tasks": {
                e.task.name: {
                    "policy": e.task.policy,
                    "methods": method_labels(e.task),
                    "seeds": len(e.seeds),
                    "iterations": e.iterations,
                    "rollouts": e.rollouts,
                    "arms": per_task[e.task.name]["summary"],
                    "final_test": compare_inits(rows[e.task.name], e.iterations),
                }
                for e in plan.experiments
            },
            "failed": [f.to_dict() for f in failures],
            "executor": executor,
            "workers": n_workers,
        }
        atomic_write_json(out / "summary.json", summary)
        atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
        figure3(plan, rows, out / "figure3.png")
        return summary


# ------------------------------------------------------------------------------------------------
# Statistics
# ------------------------------------------------------------------------------------------------


def summary_markdown(summary: dict) -> str:
    lines = ["# planboot reproduction: planner vs random initialisation", "",
             "Normalised return 1 − R/R_idle, mean ± s.e. over seeds; object q_O at the end of the "
             "evaluation episode (mean); success at the final iteration (a suite's task: the suite's own "
             "criterion, e.g. FrankaKitchen's episode_task_completions; else q_O within 10 % of the goal); "
             "tests at the final iteration, two-sided.", "",
             "| task | method | seeds | iteration 0 | final | object 0 → final | success | Welch t (df), p | Mann-Whitney U, p |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, t in summary["tasks"].items():
        test = t["final_test"]
        for init in ("planner", "random"):
            s = t["arms"].get(f"{name}/{init}")
            if s is None or "final_mean" not in s:
                lines.append(f"| {name} | {t['methods'][init]} | 0 | – | – | – | – | – | – |")
                continue
            if init == "planner":
                welch = ("–" if test["welch_t"] is None else
                         f"{test['welch_t']:.2f} ({test['welch_df']:.1f}), p = {test['welch_p']:.2g}")
                mwu = ("–" if test["mannwhitney_u"] is None else
                       f"{test['mannwhitney_u']:.1f}, p = {test['mannwhitney_p']:.2g}")
            else:
                welch = mwu = ""
            lines.append(
                f"| {name} | {s['method']} | {s['seeds']} | {s['iteration0_mean']:.3f} ± {s['iteration0_se']:.3f} "
                f"| {s['final_mean']:.3f} ± {s['final_se']:.3f} (it {s['final_iteration']}) "
                f"| {s['iteration0_object_mean']:.3f} → {s['final_object_mean']:.3f} "
                f"| {s['final_success_rate']:.0%} | {welch} | {mwu} |")
    if summary["failed"]:
        lines += ["", "Failed runs:", ""]
        lines += [f"- {f['task']}/{f['init']}/seed {f['seed']}: {f['error']}" for f in summary["failed"]]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------------------------------
# Figure 3
# ------------------------------------------------------------------------------------------------

PANEL_TITLES = {"microwave": "a) microwave closing (MLP)", "drawer": "b) drawer opening (DMP)",
                "tball": "c) t-ball (DMP)", "microwave-near": "a') microwave closing, arm 10 cm from the handle (MLP)"}


def make_figure3(plan: Plan, rows: dict[str, list[dict]]):
    """The figure (one panel per task), not yet saved; see :func:`figure3`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    from planboot.experiments.plots import COLORS, mean_se

    exps = plan.experiments
    fig, axes = plt.subplots(1, len(exps), figsize=(5 * len(exps), 4.2), dpi=120, squeeze=False)
    for ax, e in zip(axes[0], exps):
        name = e.task.name
        for init in e.inits:
            per_it: dict[int, dict[int, float]] = {}
            for r in rows.get(name, []):
                if r["init"] == init:
                    per_it.setdefault(r["iteration"], {})[r["seed"]] = r["normalized_return"]
            if not per_it:
                continue
            its, mean, se, n = mean_se(per_it)
            c = COLORS.get(init)
            ax.plot(its, mean, color=c, label=f"{method_label(e.task, init)} (n={n.max()})")
            ax.fill_between(its, mean - se, mean + se, color=c, alpha=0.25)
        ax.set_title(PANEL_TITLES.get(name, name))
        ax.set_xlabel("iteration (policy updates)")
        ax.set_ylabel("normalised return  1 - R / R_idle")
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
        if e.task.policy == "mlp":  # the paper plots the MLP task against samples as well
            per = (e.rollouts + 1) * e.task.n_steps  # environment steps per iteration (exploration + evaluation)
            sec = ax.secondary_xaxis("top", functions=(lambda i, per=per: i * per / 1e3,
                                                       lambda s, per=per: s * 1e3 / per))
            sec.set_xlabel("environment samples (thousands)")
    fig.tight_layout()
    return fig


def figure3(plan: Plan, rows: dict[str, list[dict]], path: str | Path) -> list[Path]:
    """Write ``path`` (.png) and the same figure as .pdf, atomically; returns both paths."""
    from planboot.experiments.plots import save_figure

    path = Path(path)
    return save_figure(make_figure3(plan, rows), path, path.with_suffix(".pdf"))

"""The paper's Figure 3 in one command: every task, planner vs random initialisation, over many seeds.

``reproduce`` runs, for each task, the same experiment ``planboot run`` runs (planner and random
init, ``seeds`` seeds, the task file's budgets, or the smaller ``QUICK`` ones), with all
(task, init, seed) runs of all tasks in one queue on one executor, so that the cores stay busy to the
end. It writes::

    OUT/<task>/          a run directory per task, in ``planboot run``'s format (resumable)
    OUT/figure3.png/.pdf one column per task: normalised return against environment samples, mean ±
                         s.e. over seeds per init with each seed's trace, and the success rate under it
    OUT/summary.json/.md per task and init: iteration-0 and final means ± s.e., seeds, the final IQM
                         with its 95 % bootstrap CI, success rate, episodes to a normalised return of
                         0.8, and the planner against each other arm at the final iteration:
                         P(planner > arm) with its CI, two-sided Welch t-test and Mann-Whitney U test
                         (``experiments.stats``)

``--suite NAME`` reproduces a benchmark suite's tasks instead (``SUITE_TASKS``: the kitchen's four,
Meta-World's six). A task whose suite has an expert of its own (Meta-World's scripted policies) adds
the ``expert`` arm: that expert recorded in the task's scenes, fitted and searched as the planner's
demonstrations are.

A task with ``[variation]`` (``tasks.variation``: drawer-varied, microwave-varied, tball-varied)
runs its own arms, planner, planner-fixed, replan and random (``VARIED_ARMS``; replan plans every
scene and learns nothing: one row), and after its runs each arm's final policy is evaluated on held-out
scenes (``experiments.evaluate.final_evaluation``: ``contexts`` of them, default the task's
``[variation] final_contexts``, evaluation seed 0; ``OUT/<task>/evaluation.json``). summary.json's
``held_out`` and summary.md's second table hold it: per arm the success rate over the seeds'
episodes, the mean normalised return with its 95 % t interval, the object's final value, the
replan arm's planning seconds per episode, and the planner against each arm on the per-seed
success rates.

Rerunning the same command on the same OUT resumes every unfinished run after its last stored
iteration; the results equal an uninterrupted run's, whatever the executor and worker count.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

from planboot import suites
from planboot.errors import ConfigError, RunDirectoryError
from planboot.experiments.executors import execute
from planboot.experiments.jobs import run_job
from planboot.experiments.plots import (
    arm_series,
    colors_of,
    draw_arm,
    draw_success,
    object_axis,
    samples_axes,
    save_figure,
)
from planboot.experiments.progress import Progress, plural, stored_rows
from planboot.experiments.report import finish_run
from planboot.experiments.run_config import Experiment, make_experiment
from planboot.experiments.runner import jobs_of, start_run
from planboot.experiments.stats import (
    REFERENCE,
    THRESHOLD,
    bootstrap_settings,
    compare_inits,
    estimate_text,
    verdict,
)
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_bytes, atomic_write_json
from planboot.registry import EVALUATION_ONLY, EXPERT, VARIED_ONLY, method_label, method_labels
from planboot.tasks.spec import load_task, with_engine

# Figure 3's panels a, b, c, and the microwave from its first placement (the arm 10 cm from the handle)
TASKS = ("microwave", "microwave-near", "drawer", "tball")
PAPER_SEEDS = 20
# --suite NAME: a benchmark suite's tasks instead (planboot.suites; README, "Suite tasks")
SUITE_TASKS = {
    "kitchen": ("kitchen-microwave", "kitchen-slide-cabinet", "kitchen-hinge-cabinet", "kitchen-light-switch"),
    "metaworld": (
        "metaworld-drawer-open",
        "metaworld-door-open",
        "metaworld-window-open",
        "metaworld-faucet-open",
        "metaworld-lever-pull",
        "metaworld-handle-pull",
    ),
}

# --quick: 3 seeds and shorter searches.
QUICK_SEEDS = 3
QUICK_ITERATIONS = {
    "drawer": 20,
    "microwave": 15,
    "microwave-near": 15,
    "tball": 30,
    "drawer-varied": 20,
    "microwave-varied": 15,
    "tball-varied": 30,
    **{name: 10 for name in SUITE_TASKS["kitchen"]},
    **{name: 5 for name in SUITE_TASKS["metaworld"]},
}

# Wall seconds per iteration of one run on one core of the development machine (2-core, shared),
# measured from full `planboot run` runs: (run time × cores) / (runs × (iterations + 1)). Used only
# to print the expected time before a reproduction starts; the progress display measures its own.
SECONDS_PER_ITERATION = {"drawer": 2.0, "microwave": 6.3, "microwave-near": 6.3, "tball": 1.1}
# the same on MuJoCo, from the 20-seed reproduction (docs/reproduction: its stretches without other work)
SECONDS_PER_ITERATION_MUJOCO = {
    "drawer": 0.5,
    "microwave": 2.2,
    "microwave-near": 2.2,
    "tball": 0.4,
    # Meta-World's env, 11 episodes of 320 steps (from the 5-seed fixed-scene runs, 2026-12-24)
    **{name: 0.9 for name in SUITE_TASKS["metaworld"]},
}
DEFAULT_SECONDS_PER_ITERATION = 3.0
# an SB3 arm's cost is per environment step it trains on (one core, MuJoCo engine; SAC's 256 x 256
# networks with one gradient step per environment step are by far the costliest). SAC's: measured
# on 2 workers with nothing else running (2026-12-21, the drawer's and the t-ball's SAC runs:
# 111.6k steps in 851 s of wall time), 0.015 s a step; with other work sharing the cores it was 0.049
SB3_SECONDS_PER_STEP = {"ppo": 0.0012, "bc-ppo": 0.0012, "sac": 0.015}
# the replan arm plans Algorithm 2 in each scene it is evaluated in (about a second each, issue 34;
# not measured here) and runs one episode there: its one row's cost is this per curve scene
REPLAN_SECONDS_PER_SCENE = 2.0
# the arms of a task with [variation] (tasks.variation): the planner's, the paper's method on the
# task file's scene alone (planner-fixed), the planner alone in every scene (replan), random
VARIED_ARMS = ("planner", *VARIED_ONLY, "random")
# --baselines: the SB3 arms a reproduction adds, each on BASELINE_SEEDS seeds (the issue: >= 5)
BASELINE_SEEDS = 5


def arms_of(task) -> tuple[str, ...]:
    """The arms a reproduction runs on ``task`` beside its ``--baselines``: planner and random (a
    varied task's ``VARIED_ARMS``), and the suite's own expert where it has one (Meta-World's
    scripted policies: ``expert``)."""
    arms = VARIED_ARMS if task.variation.varied else ("planner", "random")
    return (*arms, EXPERT) if suites.of(task).expert_source(task) is not None else arms


def run_iterations(e: Experiment, init: str) -> int:
    """The last iteration of an (init, seed) run of ``e``: 0 for an arm with no search (replan)."""
    return 0 if init in EVALUATION_ONLY else e.iterations


def iteration_seconds(e: Experiment, init: str) -> float:
    """Expected seconds of one iteration of one (init, seed) run of ``e`` on one core."""
    if init in EVALUATION_ONLY:
        return REPLAN_SECONDS_PER_SCENE * e.task.variation.curve_contexts
    if init in SB3_SECONDS_PER_STEP:
        return SB3_SECONDS_PER_STEP[init] * (e.rollouts + 1) * e.task.n_steps
    table = SECONDS_PER_ITERATION_MUJOCO if e.task.sim.engine == "mujoco" else SECONDS_PER_ITERATION
    per = table.get(e.task.name, DEFAULT_SECONDS_PER_ITERATION)
    return per * e.rollouts / max(e.task.search.rollouts, 1)


@dataclass(frozen=True)
class Plan:
    experiments: tuple[Experiment, ...]
    out: Path
    contexts: int | None = None  # held-out scenes of a varied task's final evaluation (None: its final_contexts)

    def run_dir(self, exp: Experiment) -> Path:
        return self.out / exp.task.name


def plan_reproduction(
    tasks=None,
    seeds: int | None = None,
    quick: bool = False,
    iterations: int | None = None,
    rollouts: int | None = None,
    out: str | Path = "runs/reproduce",
    engine: str | None = None,
    suite: str | None = None,
    baselines=(),
    baseline_seeds: int | None = None,
    overrides=(),
    contexts: int | None = None,
) -> Plan:
    """The experiments of a reproduction (validated; nothing is run or written); ``engine``
    overrides every task's ``[sim] engine``; ``suite`` (``SUITE_TASKS``) picks a suite's tasks
    when ``tasks`` is None; ``baselines`` (SB3 arms: ppo, sac, bc-ppo) are added to planner and
    random, each on ``baseline_seeds`` seeds (default ``BASELINE_SEEDS``, at most ``seeds``).
    ``overrides`` (``--set KEY=VALUE``) are set in every task (``load_task``), before ``engine``.
    A varied task runs ``VARIED_ARMS`` (:func:`arms_of`); ``contexts``: the held-out scenes its final
    policies are evaluated on (default its ``[variation] final_contexts``)."""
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
        task = with_engine(load_task(name, overrides), engine)
        its = iterations if iterations is not None else (QUICK_ITERATIONS.get(task.name) if quick else None)
        base = baseline_seeds if baseline_seeds is not None else min(BASELINE_SEEDS, seeds)
        exps.append(
            make_experiment(
                task,
                [*arms_of(task), *baselines],
                seeds,
                its,
                rollouts,
                arm_seeds={b: base for b in baselines},
                overrides=overrides,
            )
        )
    names = [e.task.name for e in exps]
    if len(set(names)) != len(names):
        raise ConfigError("--tasks", ",".join(tasks), "tasks with distinct names")
    if contexts is not None and not any(e.task.variation.varied for e in exps):
        raise ConfigError("--contexts", contexts, "a reproduction with a task of [variation] (drawer-varied, ...)")
    if contexts is not None and (not isinstance(contexts, int) or contexts < 1):
        raise ConfigError("--contexts", contexts, "an integer >= 1")
    return Plan(tuple(exps), Path(out), contexts)


def rows_per_run(rows) -> dict[tuple[str, str, int], int]:
    """How many rows each (task, init, seed) run holds."""
    have: dict[tuple[str, str, int], int] = {}
    for r in rows:
        key = (r["task"], r["init"], r["seed"])
        have[key] = have.get(key, 0) + 1
    return have


def expected_seconds(plan: Plan, workers: int, rows=(), restart=()) -> float:
    """Expected wall time of what is left, from the measured per-iteration costs of each run's arm,
    spread over ``workers``: each (task, init, seed) run's iterations without a stored row in
    ``rows`` (``stored_rows``). Counting what is left per arm, not as a share of all iterations,
    matters on a resume: the rows left are often one costly arm's (SAC's), not the average's.
    ``restart``: the unfinished runs that go again from their start (:func:`restarted_runs`: their
    stored rows are recomputed and checked), counted whole."""
    have = rows_per_run(rows)
    restart = set(restart)
    work, longest = 0.0, 0.0
    for e in plan.experiments:
        for init, seed in e.runs():
            key = (e.task.name, init, seed)
            n = run_iterations(e, init) + 1
            left = n if key in restart else max(n - have.get(key, 0), 0)
            one = iteration_seconds(e, init) * left
            work += one
            longest = max(longest, one)
    return max(work / max(workers, 1), longest)


def restarted_runs(stores, rows) -> set[tuple[str, str, int]]:
    """The unfinished (task, init, seed) runs of ``stores`` (experiment, store) that a resume
    recomputes from their start (:meth:`RunStore.restarts`, the runner's own rule)."""
    last: dict[tuple[str, str, int], int] = {}
    for r in rows:
        key = (r["task"], r["init"], r["seed"])
        last[key] = max(last.get(key, -1), r["iteration"])
    out = set()
    for e, store in stores:
        for init, seed in e.runs():
            it = last.get((e.task.name, init, seed))
            if it is not None and it < run_iterations(e, init) and store.restarts(init, seed, it):
                out.add((e.task.name, init, seed))
    return out


def rows_done(stores, rows, restart, since: float | None = None) -> list[dict]:
    """The stored ``rows`` that count as done for progress: all but those of a ``restart`` run
    (:func:`restarted_runs`) that its recomputation has not reached yet (it writes a checkpoint at
    each row that came out again, and newer rows only after them). ``since``: when the
    recomputation began; a checkpoint older than that (left from an earlier run, ``--checkpoints
    all``) does not say how far it got."""
    where = {(e.task.name, init, seed): store for e, store in stores for init, seed in e.runs()}
    reached = {}
    for key in restart:
        newest = where[key].newest_checkpoint(key[1], key[2], since)
        reached[key] = -1 if newest is None else newest
    return [r for r in rows if (k := (r["task"], r["init"], r["seed"])) not in reached or r["iteration"] <= reached[k]]


def reproduce(
    plan: Plan,
    executor: str = "process",
    workers: int = 1,
    address: str | None = None,
    log=print,
    checkpoints: str | None = "last",
    trackers=None,
) -> dict:
    """Run (or resume) every run of ``plan``; write the figure and the summaries; return the summary.

    ``checkpoints``: a reproduction keeps only each run's newest checkpoint by default (what resume
    needs; 20 seeds of every iteration's would be hundreds of MB); "all" keeps every iteration's.
    ``trackers``: TensorBoard / W&B (``experiments.tracking``), default each run directory's own."""
    out = plan.out
    out.mkdir(parents=True, exist_ok=True)
    stores = [(e, RunStore(plan.run_dir(e))) for e in plan.experiments]
    with contextlib.ExitStack() as stack:
        for _, store in stores:
            stack.enter_context(store.lock())
        jobs, unplanned = [], []
        for e, store in stores:
            ready, failed = jobs_of(e, store.root, start_run(e, store, log, checkpoints, trackers))
            jobs += ready
            unplanned += failed
        # longest runs first, so that no core idles at the end waiting for one long run
        per_it = {(e.task.name, init): iteration_seconds(e, init) for e in plan.experiments for init in e.inits}
        jobs.sort(key=lambda j: -per_it[(j.task.name, j.init)] * (j.iterations + 1))
        total = sum(run_iterations(e, i) + 1 for e in plan.experiments for i, _ in e.runs())
        have = stored_rows(stores)
        restart = restarted_runs(stores, have)
        began = time.time()  # what a restarted run's recomputation writes from here on shows its progress
        done = len(rows_done(stores, have, restart, began))
        n_workers = workers if executor != "serial" else 1
        eta = expected_seconds(plan, n_workers, have, restart)
        eta_text = f"{eta / 60:.0f} min" if eta >= 90 else f"{eta:.0f} s"
        budgets = ", ".join(
            f"{e.task.name} {plural(len(e.seeds), 'seed')} x {plural(e.iterations, 'iteration')}"
            + "".join(f", {i} {len(s)}" for i, s in e.arm_seeds)
            for e in plan.experiments
        )
        log(
            f"reproducing {', '.join(e.task.name for e in plan.experiments)}: {len(jobs)} runs ({budgets}), "
            f"{total - done} of {total} iterations to go on {plural(n_workers, executor + ' worker')}"
            + (
                f" ({plural(len(restart), 'unfinished run')} without {'its' if len(restart) == 1 else 'their'} "
                f"checkpoint: recomputed from {'its' if len(restart) == 1 else 'their'} start, "
                f"{plural(sum(n for k, n in rows_per_run(have).items() if k in restart), 'stored row')} checked)"
                if restart
                else ""
            )
            + f"; expected about {eta_text} (from measured per-iteration costs)"
        )
        progress = Progress(total, "reproduce")
        finals = {(e.task.name, i, s): run_iterations(e, i) for e in plan.experiments for i, s in e.runs()}

        work = sum(per_it[(e.task.name, i)] * (run_iterations(e, i) + 1) for e in plan.experiments for i, _ in e.runs())

        def poll():
            mine = rows_done(stores, stored_rows(stores), restart, began)
            finished = {
                (r["task"], r["init"], r["seed"])
                for r in mine
                if finals[(r["task"], r["init"], r["seed"])] == r["iteration"]
            }
            done_work = sum(per_it[(r["task"], r["init"])] for r in mine) / work
            progress.update(len(mine), f"runs {len(finished)}/{len(jobs)} done", work_done=done_work)

        poll()
        failures = unplanned + execute(
            jobs, executor, run=run_job, workers=workers, address=address, poll=poll, log=log
        )
        progress.close()
        return write_summary(plan, stores, failures, executor, n_workers, evaluate=True, log=log)


def write_summary(
    plan: Plan,
    stores,
    failures=(),
    executor: str | None = None,
    workers: int | None = None,
    evaluate: bool = False,
    log=print,
) -> dict:
    """Every task's summary.json and curves.png (``finish_run``), then the reproduction's
    summary.json, summary.md and Figure 3 from the rows ``stores`` (experiment, store) hold; returns
    the summary. ``incomplete`` lists each (task, init, seed) run with fewer rows than its
    iterations + 1 (a failed run, or one of a run still under way, :func:`report`). ``evaluate``:
    evaluate a varied task's final policies on the held-out scenes (:func:`held_out`), else report
    the evaluation its run directory holds."""
    out = plan.out
    per_task = {e.task.name: finish_run(e, store, failures) for e, store in stores}
    rows = {e.task.name: [r for r in store.rows() if r["task"] == e.task.name] for e, store in stores}
    incomplete = []
    for e, _ in stores:
        name = e.task.name
        have = rows_per_run(r for r in rows[name] if r["iteration"] <= e.iterations)
        incomplete += [
            {"task": name, "init": i, "seed": sd, "rows": have.get((name, i, sd), 0), "of": run_iterations(e, i) + 1}
            for i, sd in e.runs()
            if have.get((name, i, sd), 0) < run_iterations(e, i) + 1
        ]
    held = {
        e.task.name: held_out(plan, e, store, [r for r in incomplete if r["task"] == e.task.name], evaluate, log)
        for e, store in stores
        if e.task.variation.varied
    }
    summary = {
        "tasks": {
            e.task.name: {
                "policy": e.task.policy,
                "methods": {**method_labels(e.task), **{i: method_label(e.task, i) for i in e.inits}},
                "inits": list(e.inits),
                "seeds": len(e.seeds),
                # each arm's seeds as run (the SB3 arms have fewer): an unfinished arm's "n of m" cell
                "arm_seeds": {i: sum(1 for j, _ in e.runs() if j == i) for i in e.inits},
                "iterations": e.iterations,
                "rollouts": e.rollouts,
                "steps_per_episode": e.task.n_steps,
                "arms": per_task[e.task.name]["summary"],
                # planner vs random (the paper's comparison); every other arm's is its arm's "vs_planner"
                "final_test": compare_inits(rows[e.task.name], e.iterations),
                **({"held_out": held[e.task.name]} if e.task.name in held else {}),
            }
            for e, _ in stores
        },
        "statistics": {**bootstrap_settings(), "threshold": THRESHOLD, "reference": REFERENCE},
        "failed": [f.to_dict() for f in failures],
        "incomplete": incomplete,
        "executor": executor,
        "workers": workers,
    }
    atomic_write_json(out / "summary.json", summary)
    atomic_write_bytes(out / "summary.md", summary_markdown(summary).encode())
    figure3(plan, rows, out / "figure3.png")
    return summary


def report(plan: Plan, log=print) -> dict:
    """``planboot reproduce --report``: the summaries and Figure 3 of ``plan`` from the rows its run
    directories already hold, running nothing (no demo is planned, no config.json changed).

    Each task's run directory must hold this experiment, or one it adds arms to (an arm with no rows
    is listed with 0 seeds: one reproduction's SAC arms can be reported beside another's, on the
    tasks where they ran). Runs with missing rows are listed as ``incomplete`` (and said so in
    summary.md); their seeds count only at the iterations they reached.

    It takes no lock, so it reports a reproduction that is still running: it only reads the rows
    (a row being appended is left out, :meth:`RunStore.rows`) and writes its files atomically; the
    running reproduction writes them again when it ends."""
    stores = [(e, RunStore(plan.run_dir(e))) for e in plan.experiments]
    for e, store in stores:
        if not (store.root / "config.json").exists():
            raise ConfigError(
                "--report",
                str(store.root),
                f"a run directory of this reproduction ({e.task.name} has none: run it first, without --report)",
            )
        why = store.mismatch({"experiment": e.to_dict()})
        if why is not None:
            raise RunDirectoryError(
                f"--report: {str(store.root)!r} holds a different experiment ({why}); "
                "expected the command that created it, with --report"
            )
    summary = write_summary(plan, stores, log=log)
    if summary["incomplete"]:
        log(f"report: {len(summary['incomplete'])} runs incomplete (listed in summary.md)")
    return summary


def held_out(plan: Plan, e: Experiment, store: RunStore, incomplete: list[dict], evaluate: bool, log=print) -> dict:
    """summary.json's ``held_out`` of a varied task: its final policies on ``plan.contexts`` held-out
    scenes (``experiments.evaluate.final_evaluation``; each (init, seed) evaluated once, kept under
    the run directory's ``evaluation/``), or, with ``evaluate`` false (``--report``), the evaluation
    of those scenes its run directory holds. Not evaluated while a run is incomplete (a policy not
    final yet): ``pending`` says why."""
    from planboot.experiments.evaluate import contexts_key, final_contexts, final_evaluation  # heavy: learners

    contexts = final_contexts(e.task, plan.contexts)
    head = {"contexts": len(contexts), "contexts_key": contexts_key(contexts), "evaluation_seed": 0}
    if incomplete:
        return {**head, "pending": f"{plural(len(incomplete), 'run')} incomplete: final policies not all stored"}
    if evaluate:
        ev = final_evaluation(store.root, log=log, n=len(contexts))
    else:
        path = store.root / "evaluation.json"
        ev = json.loads(path.read_text()) if path.is_file() else None
        if ev is None or ev.get("contexts_key") != head["contexts_key"]:
            return {**head, "pending": "not evaluated on these scenes (run the reproduction without --report)"}
    label, _ = object_axis(e.task.to_dict())
    return {**head, "contexts_source": ev["contexts_source"], "object": label, "arms": ev["summary"]}


# ------------------------------------------------------------------------------------------------
# Statistics
# ------------------------------------------------------------------------------------------------


def summary_markdown(summary: dict) -> str:
    """summary.md: one row per arm of every task (the experiment's inits, in its order), with
    what each column is in the text above the table."""
    st = summary.get("statistics") or {**bootstrap_settings(), "threshold": THRESHOLD, "reference": REFERENCE}
    level, reps, seed, thr = st["ci_level"], st["bootstrap_reps"], st["bootstrap_seed"], st["threshold"]
    ref = st.get("reference", REFERENCE)
    # the success criteria the arms record (summary.json's ``success_criterion``), each named once
    named = [a.get("success_criterion") for t in summary["tasks"].values() for a in t["arms"].values()]
    criteria = "; ".join(dict.fromkeys(c for c in named if c)) or "not recorded"
    lines = [
        f"# planboot reproduction: {ref} against every other initialisation",
        "",
        "Columns: **seeds**; **iteration 0** and **final**: normalised return 1 − R/R_idle, mean ± s.e. "
        f"over seeds; **IQM [{level:.0%} CI]**: interquartile mean of the final normalised return over seeds "
        f"(rliable `aggregate_iqm`) with its {level:.0%} percentile interval from rliable's stratified "
        f"bootstrap over seeds ({reps} resamples, NumPy seed {seed}); **object 0 → final**: q_O at the end "
        "of the evaluation episode (mean); **success**: fraction of seeds successful at the final "
        f"iteration, by the task's own criterion ({criteria}); **samples to {thr:g}**: seeds whose "
        f"evaluation reached a normalised return of {thr:g}, and the median over them of the simulator "
        "episodes spent by then (the `episodes` column: the planner's demo executions included; env "
        f"steps = episodes × the task's steps per episode); **P({ref} > arm) [{level:.0%} CI]**: "
        "probability of improvement (rliable `probability_of_improvement`, each arm resampled "
        f"independently, same bootstrap); **Welch t (df), p** and **Mann-Whitney U, p**: two-sided "
        f"tests of {ref} against the arm at the final iteration (scipy `ttest_ind(equal_var=False)`, "
        '`mannwhitneyu`; U is the planner\'s). "–": undefined (fewer than two seeds, or no variance).',
        "",
        f"| task | method | seeds | iteration 0 | final | IQM [{level:.0%} CI] | object 0 → final | success "
        f"| samples to {thr:g} | P({ref} > arm) [{level:.0%} CI] | Welch t (df), p | Mann-Whitney U, p |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, t in summary["tasks"].items():
        arms = t["arms"]
        inits = list(t.get("inits") or [])
        inits += sorted({a.get("init", k.split("/", 1)[-1]) for k, a in arms.items()} - set(inits))
        inits.sort(key=lambda i: i != ref)  # the reference arm first, the others in the experiment's order
        for init in inits:
            s = arms.get(f"{name}/{init}")
            label = (s or {}).get("method") or t["methods"].get(init, init)
            state = _arm_state(s)
            if state == "not run":
                lines.append(
                    f"| {name} | {label} | {_seeds_cell(s, t, init)} (not run) | – | – | – | – | – | – | – | – | – |"
                )
                continue
            if state == "no seed finished":
                lines.append(
                    f"| {name} | {label} | {_seeds_cell(s, t, init)} | {s['iteration0_mean']:.3f} ± "
                    f"{s['iteration0_se']:.3f} | no seed finished | – | – | – | – | – | – | – |"
                )
                continue
            vs = s.get("vs_planner")
            lines.append(
                f"| {name} | {label} | {_seeds_cell(s, t, init)} | {s['iteration0_mean']:.3f} ± {s['iteration0_se']:.3f} "
                f"| {s['final_mean']:.3f} ± {s['final_se']:.3f} (it {s['final_iteration']}) | {_iqm_cell(s)} "
                f"| {s['iteration0_object_mean']:.3f} → {s['final_object_mean']:.3f} "
                f"| {s['final_success_rate']:.0%} | {_samples_cell(s.get('samples_to_threshold'))} "
                f"| {_poi_cell(vs)} | {_welch_cell(vs)} | {_mwu_cell(vs)} |"
            )
    lines += held_out_markdown(summary)
    if summary["failed"]:
        lines += ["", "Failed runs:", ""]
        lines += [f"- {f['task']}/{f['init']}/seed {f['seed']}: {f['error']}" for f in summary["failed"]]
    if summary.get("incomplete"):
        lines += [
            "",
            "Incomplete runs (rows of iterations 0.., of each run's iterations + 1; an arm's final "
            "columns count only its seeds that reached the final iteration):",
            "",
        ]
        lines += [
            f"- {r['task']}/{r['init']}/seed {r['seed']}: {r['rows']} of {r['of']} rows" for r in summary["incomplete"]
        ]
    return "\n".join(lines) + "\n"


def held_out_markdown(summary: dict) -> list[str]:
    """summary.md's lines for the varied tasks' held-out evaluation (none without a varied task)."""
    held = {name: t["held_out"] for name, t in summary["tasks"].items() if "held_out" in t}
    if not held:
        return []
    lines = [
        "",
        "## Held-out scenes",
        "",
        "Each arm's final policy (its last stored iteration) in scenes drawn from the task's `[variation]` "
        "ranges with evaluation seed 0, which no training draw uses (`planboot evaluate`): one episode "
        "per scene and seed. Columns: **success**: fraction of all the seeds' episodes that succeeded; "
        "**normalised return [95% CI]**: mean over seeds of each seed's mean, with its t interval; "
        "**object**: the object's final value (mean over episodes; for a free object, the distance it "
        "travelled); **planning s/episode**: Algorithm 2 before each episode (replan only); **planner "
        "against arm**: Welch and Mann-Whitney on the per-seed success rates (`stats.verdict`).",
        "",
        "| task | method | seeds | scenes | success | normalised return [95% CI] | object | planning s/episode "
        "| Welch p | Mann-Whitney p | planner against arm |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, h in held.items():
        t = summary["tasks"][name]
        if "pending" in h:
            lines.append(f"| {name} | (all) | | {h['contexts']} | {h['pending']} | | | | | | |")
            continue
        for init, a in h["arms"].items():
            label = t["methods"].get(init, init)
            ci = a.get("normalized_return_ci")
            ret = f"{a['normalized_return']:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")
            plan = a.get("planning_seconds_per_episode")
            vs = a.get("against_planner") or {}
            welch = "" if vs.get("welch_p") is None else f"{vs['welch_p']:.2g}"
            mw = "" if vs.get("mannwhitney_p") is None else f"{vs['mannwhitney_p']:.2g}"
            words = vs["verdict"].replace(f"{init} ", "arm ", 1) if vs.get("verdict") else ""
            lines.append(
                f"| {name} | {label} | {a['seeds']} | {h['contexts']} | {a['success']:.0%} | {ret} "
                f"| {a['object_final']:.3f} | {'' if plan is None else f'{plan:.2f}'} | {welch} | {mw} | {words} |"
            )
        lines.append("")
        lines.append(f"{name}: object = {h['object']}; scenes: {h['contexts_source']}.")
    return lines


def results_table(summary: dict) -> str:
    """The README's results table: one row per arm of every task (the reference arm first), its
    final normalised return as mean ± s.e. and as the interquartile mean with its bootstrap CI (two
    statistics, each with its own spread), the success rate, and the reference arm against it:
    P(reference > arm) with its interval, the Welch and Mann-Whitney p, and the comparison in words
    (``stats.verdict``: "planner better", "arm ahead, n.s.", "level"...). An arm the experiment names but no run holds rows
    for is "not run". ``scripts/publish_reproduction.py --readme`` writes it into README.md."""
    st = summary.get("statistics") or {"ci_level": 0.95}
    ref = st.get("reference", REFERENCE)
    level = st["ci_level"]
    lines = [
        f"| task | arm | seeds | final: mean ± s.e. | IQM [{level:.0%} CI] | success "
        f"| P({ref} > arm) [{level:.0%} CI] | Welch p | Mann-Whitney p | {ref} against arm |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, t in summary["tasks"].items():
        inits = list(t.get("inits") or [])
        inits.sort(key=lambda i: i != ref)
        for init in inits:
            a = t["arms"].get(f"{name}/{init}")
            label = (a or {}).get("method") or t["methods"].get(init, init)
            state = _arm_state(a)
            if state != "finished":
                lines.append(f"| {name} | {label} | {_seeds_cell(a, t, init)} | {state} | | | | | | |")
                continue
            vs = a.get("vs_planner") or {}
            poi = (
                ""
                if vs.get("p_improvement") is None
                else estimate_text(vs["p_improvement"], vs.get("p_improvement_ci"), 2)
            )
            welch = "" if vs.get("welch_p") is None else f"{vs['welch_p']:.2g}"
            mw = "" if vs.get("mannwhitney_p") is None else f"{vs['mannwhitney_p']:.2g}"
            words = verdict(vs).replace(f"{init} ", "arm ", 1) if vs else ""
            lines.append(
                f"| {name} | {label} | {_seeds_cell(a, t, init)} | {a['final_mean']:.3f} ± {a['final_se']:.3f} | {_iqm_cell(a)} "
                f"| {a['final_success_rate']:.0%} | {poi} | {welch} | {mw} | {words} |"
            )
    return "\n".join(lines) + "\n"


def _n_final(arm: dict | None) -> int:
    """How many of the arm's seeds reached the final iteration (0 for an arm with no rows). A
    summary written before ``n_final`` was recorded: all its seeds, if it has a final mean."""
    if not arm or not arm.get("seeds"):
        return 0
    if "n_final" in arm:
        return int(arm["n_final"])
    m = arm.get("final_mean")
    return arm["seeds"] if m is not None and math.isfinite(m) else 0


def _arm_state(arm: dict | None) -> str:
    """``"not run"`` (no rows), ``"no seed finished"`` (rows, but no seed at the final iteration
    yet) or ``"finished"`` (a seed at the final iteration at least: the final columns are over those).
    The same for a summary in memory (an unfinished arm's final mean is nan) and one read back from
    JSON (there it is null)."""
    if not arm or not arm.get("seeds"):
        return "not run"
    return "finished" if _n_final(arm) else "no seed finished"


def _seeds_cell(arm: dict | None, task: dict, init: str) -> str:
    """``"5"``, or ``"3 of 5"`` when only 3 of the arm's 5 seeds reached the final iteration (runs
    still under way, or not begun): the final columns are over those 3; ``"0 of 5"`` for an arm with
    no rows. The 5 is the seeds the experiment runs for the arm (``arm_seeds``), or, in a summary
    written before it was recorded, the seeds that have rows."""
    n = _n_final(arm)
    of = (task.get("arm_seeds") or {}).get(init, (arm or {}).get("seeds", 0))
    return f"{of}" if n == of else f"{n} of {of}"


def _iqm_cell(arm: dict) -> str:
    return estimate_text(arm.get("final_iqm"), arm.get("final_iqm_ci"))


def _samples_cell(s: dict | None) -> str:
    """``"3/3: 41 episodes (16.4k steps)"``, or ``"0/3: not reached"``; ``"2/2 (+1 under way): ..."``
    with a seed whose run has not reached the threshold or the final iteration yet."""
    if not s:
        return "–"
    head = f"{s['reached']}/{s['seeds']}" + (f" (+{s['pending']} under way)" if s.get("pending") else "")
    if s.get("median_episodes") is None:
        return f"{head}: not reached"
    steps = s.get("median_env_steps")
    return f"{head}: {s['median_episodes']:g} episodes" + ("" if steps is None else f" ({steps / 1e3:.3g}k steps)")


def _poi_cell(vs: dict | None) -> str:
    return "" if not vs else estimate_text(vs.get("p_improvement"), vs.get("p_improvement_ci"), digits=2)


def _welch_cell(vs: dict | None) -> str:
    if not vs:
        return ""
    return "–" if vs["welch_t"] is None else f"{vs['welch_t']:.2f} ({vs['welch_df']:.1f}), p = {vs['welch_p']:.2g}"


def _mwu_cell(vs: dict | None) -> str:
    if not vs:
        return ""
    return "–" if vs["mannwhitney_u"] is None else f"{vs['mannwhitney_u']:.1f}, p = {vs['mannwhitney_p']:.2g}"


# ------------------------------------------------------------------------------------------------
# Figure 3
# ------------------------------------------------------------------------------------------------

PANEL_TITLES = {
    "microwave": "a) microwave closing (MLP)",
    "drawer": "b) drawer opening (DMP)",
    "tball": "c) t-ball (DMP)",
    "microwave-near": "a') microwave closing, arm 10 cm from the handle (MLP)",
}


def make_figure3(plan: Plan, rows: dict[str, list[dict]]):
    """The figure (one column per task), not yet saved; see :func:`figure3`.

    Top row: normalised return against environment samples (each arm against its own mean
    ``episodes`` per iteration: the planner arm's include its demo executions), mean ± s.e. over
    seeds with each seed's trace thin beneath, and a top axis in environment steps; bottom row,
    under each: the success rate (fraction of seeds whose evaluation succeeded) per iteration.
    The legend names each arm (``method_label``) and its number of seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    exps = plan.experiments
    fig, axes = plt.subplots(
        2,
        len(exps),
        figsize=(5 * len(exps), 5.8),
        dpi=120,
        squeeze=False,
        sharex="col",
        gridspec_kw={"height_ratios": (3, 1.2)},
    )
    for k, e in enumerate(exps):
        name = e.task.name
        ax, ax_ok = axes[0][k], axes[1][k]
        series = arm_series(r for r in rows.get(name, []) if r["init"] in e.inits)
        colors = colors_of(e.inits)
        for init in e.inits:
            if init in series:
                draw_arm(ax, series[init], colors[init], method_label(e.task, init))
                draw_success(ax_ok, series[init], colors[init])
        ax.set_title(PANEL_TITLES.get(name, name))
        ax.set_ylabel("normalised return  1 - R / R_idle")
        samples_axes(ax, ax_ok, e.task.n_steps)
        ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def figure3(plan: Plan, rows: dict[str, list[dict]], path: str | Path) -> list[Path]:
    """Write ``path`` (.png) and the same figure as .pdf, atomically; returns both paths."""
    path = Path(path)
    return save_figure(make_figure3(plan, rows), path, path.with_suffix(".pdf"))

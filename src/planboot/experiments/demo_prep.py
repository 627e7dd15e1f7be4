"""The demonstrations of a run directory: where each arm's live, which planning seed each run seed
plans with, planning them (Algorithm 2) or reading recorded ones, and the lines that report them.

A fitted arm's :class:`~planboot.planning.demo.DemoSet` is planned (or read) once and saved in the
run directory, so a resumed run fits the same demonstrations again.
"""

from __future__ import annotations

from pathlib import Path

from planboot import suites
from planboot.experiments.ppb import collect_demos, horizon_line, recorded_demos, training_contexts
from planboot.experiments.rollouts import SEED_STRIDE, task_for_seed  # noqa: F401 (re-exported: the runner, jobs)
from planboot.experiments.run_config import Experiment
from planboot.planning.demo import DemoSet
from planboot.registry import DEMO_SOURCE
from planboot.robot.bags import import_line, read_demos
from planboot.tasks import variation
from planboot.tasks.spec import TaskSpec

DEMO_DIRS = {"planner": "demos", "demo": "demos_recorded", "expert": "demos_expert"}  # each fitted arm's DemoSet


def demo_dir(out: str | Path, task: TaskSpec, init: str, seed: int) -> Path | None:
    """Where the demonstrations of (init, seed) live in run directory ``out``: ``demos/seed_<s>/``
    for the planner arm (each seed plans its own), ``demos/`` when ``demos.shared`` is set,
    ``demos_recorded/`` for recorded ones (``--init demo:FILE``), ``demos_expert/`` for the suite's
    expert's (``--init expert``); None for an arm without demos."""
    source = DEMO_SOURCE.get(init)  # bc-ppo clones the planner arm's demos
    if source is None:
        return None
    root = Path(out) / DEMO_DIRS[source]
    return root / f"seed_{seed}" if source == "planner" and not task.demos.shared else root


def plan_demos(task: TaskSpec, root: Path, log=print) -> DemoSet:
    """Algorithm 2, ``task.demos.n`` times, each demo executed in the simulator (``ppb.collect_demos``);
    saved into ``root`` (its ``report.json``, written last, marks the set complete)."""
    ds = collect_demos(task, log=log)
    ds.save(root)
    return ds


def demo_lines(ds: DemoSet, label: str = "") -> list[str]:
    """What planning and executing a DemoSet gave, one line per kept demo (``plan`` and ``run`` print it)."""
    lines = []
    for demo, ex in zip(ds.demos, (e for e in ds.report["executed"] if e["demo"] in ds.report["kept"])):
        st = demo.report["stages"]
        lines.append(
            f"  {label}demo {demo.report['index']}: "
            + ", ".join(f"{k} {v['seconds']:.2f}s" for k, v in st.items())
            + f"; reached {100 * demo.report['reached_fraction']:.0f}% of the object path"
            f" ({demo.report['stop_reason']}), {demo.duration:.2f}s long;"
            f" executed: object {100 * ex['executed_progress']:.0f}% of the way"
        )
    if ds.report["dropped"]:
        lines.append(f"  {label}kept {len(ds.demos)} of {ds.report['planned']} demonstrations")
    diagnosed = [d for d in ds.demos if d.report.get("diagnosis")]
    if diagnosed:  # why the first of them stopped short, and what to change (the others stop alike)
        d = diagnosed[0]
        lines.append(f"  {label}demo {d.report['index']}: {d.report['diagnosis']}")
    warn = horizon_line(ds.report.get("longer_than_horizon", []), ds.report.get("horizon", 0.0), label)
    if warn:
        lines.append(f"  {warn}")
    return lines


def prepare_demos(exp: Experiment, out: Path, log=print) -> None:
    """With ``demos.shared``: plan and execute the demonstrations once, for every seed, and keep them
    in the run directory. (Otherwise each seed's run plans its own: ``jobs.run_one``.)"""
    task = exp.resolved_task()
    root = demo_dir(out, task, "planner", 0)
    if DemoSet.exists(root):
        return
    log(
        f"planning {task.demos.n} demonstration{'s' if task.demos.n > 1 else ''} for {task.name}, shared by "
        "every seed (Algorithm 2) ..."
    )
    for line in demo_lines(plan_demos(task, root, log=log)):
        log(line)


def prepare_recorded_demos(exp: Experiment, out: Path, log=print) -> None:
    """Read, validate and execute the recorded demonstrations once (``--init demo:FILE``: a demo
    file, or a ROS bag imported with ``robot.bags``' defaults)."""
    root = out / DEMO_DIRS["demo"]
    if DemoSet.exists(root):
        return
    task = exp.resolved_task()
    demos = read_demos(exp.demo_file, task)
    log(f"recorded demonstrations for {task.name}: {len(demos)} from {exp.demo_file}")
    if "bag" in demos[0].report:  # a ROS bag, imported with the defaults: what the import did
        log(f"  {import_line(demos[0].report['bag'])}")
    recorded_demos(task, demos, log).save(root)


def expert_demos(task: TaskSpec, log=print) -> DemoSet:
    """The suite's own expert (``Suite.expert_demo``: Meta-World's scripted policy) recorded in the
    task's scene, or in each scene Algorithm 2 plans on for a varied task (``ppb.training_contexts``,
    drawn with the task's planning seed: one set for every run seed), each demo's report saying
    its scene; then executed as recorded demonstrations are (``ppb.recorded_demos``)."""
    world = suites.of(task)
    contexts = training_contexts(task)
    demos = []
    for m, ctx in enumerate([None] if contexts is None else contexts):
        demo = world.expert_demo(task if ctx is None else variation.task_at(task, ctx))
        if ctx is not None:
            demo.report.update(context=ctx, context_index=m)
        demos.append(demo)
    ok = sum(bool(d.report.get("success")) for d in demos)
    log(
        f"expert demonstrations for {task.name}: {world.expert_source(task)}, recorded in "
        f"{len(demos)} scene{'s' if len(demos) > 1 else ''} ({ok} reached the suite's success)"
    )
    ds = recorded_demos(task, demos, log)
    ds.report["expert"] = {  # what the expert did in each scene: recorded here, and alone on the suite's env
        "source": world.expert_source(task),
        "recorded_success": [bool(d.report.get("success")) for d in demos],
        "ceiling": [d.report.get("ceiling") for d in demos],
    }
    return ds


def prepare_expert_demos(exp: Experiment, out: Path, log=print) -> None:
    """Record and execute the suite's expert's demonstrations once (``--init expert``), for every seed."""
    root = out / DEMO_DIRS["expert"]
    if not DemoSet.exists(root):
        expert_demos(exp.resolved_task(), log).save(root)

"""planboot reproduce on a varied task (issue 34): its arms (planner, planner-fixed, replan, random,
an SB3 baseline), every arm's final policy on held-out scenes, and the held-out table of summary.md."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from planboot.experiments.evaluate import contexts_key, final_contexts
from planboot.experiments.reproduce import VARIED_ARMS, plan_reproduction, report, run_iterations
from planboot.experiments.store import RunStore
from planboot.registry import method_label

# a tiny budget: 2 seeds, 1 iteration, 2 training scenes, 2 curve scenes a row, 3 held-out scenes
SETS = ["demos.contexts=2", "variation.curve_contexts=2"]
ARGS = ["--tasks", "tball-varied", "--seeds", "2", "--iterations", "1", "--rollouts", "2", "--contexts", "3"]
ARGS += [x for s in SETS for x in ("--set", s)]


def test_a_varied_task_runs_its_arms_and_the_held_out_contexts_are_planned():
    plan = plan_reproduction(tasks=["tball-varied", "tball"], seeds=2, iterations=1, contexts=7, baselines=("ppo",))
    varied, plain = plan.experiments
    assert varied.inits == ("planner", "planner-fixed", "replan", "random", "ppo") == (*VARIED_ARMS, "ppo")
    assert plain.inits == ("planner", "random", "ppo")
    assert plan.contexts == 7 and len(final_contexts(varied.task, plan.contexts)) == 7
    assert [run_iterations(varied, i) for i in varied.inits] == [1, 1, 0, 1, 1]  # replan: one row, no search
    quick = plan_reproduction(tasks=["drawer-varied", "microwave-varied", "tball-varied"], quick=True)
    assert [(len(e.seeds), e.iterations) for e in quick.experiments] == [(3, 20), (3, 15), (3, 30)]


@pytest.mark.slow
def test_reproduce_a_varied_task_evaluates_every_arm_on_held_out_scenes(tmp_path):
    pytest.importorskip("stable_baselines3")
    out = tmp_path / "rep"
    cmd = [sys.executable, "-m", "planboot.cli", "reproduce", *ARGS, "--baselines", "ppo", "--executor", "serial"]
    r = subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    arms = ["planner", "planner-fixed", "replan", "random", "ppo"]
    for name in ("summary.json", "summary.md", "figure3.png", "figure3.pdf"):
        assert (out / name).is_file(), name
    run = out / "tball-varied"
    for name in ("results.csv", "config.json", "summary.json", "curves.png", "evaluation.json"):
        assert (run / name).is_file(), name
    rows = RunStore(run).rows()
    per_arm = {i: sorted((r["seed"], r["iteration"]) for r in rows if r["init"] == i) for i in arms}
    assert per_arm.pop("replan") == [(0, 0), (1, 0)]  # evaluated, not trained: one row a seed
    assert all(v == [(0, 0), (0, 1), (1, 0), (1, 1)] for v in per_arm.values())

    summary = json.loads((out / "summary.json").read_text())
    assert summary["incomplete"] == [] and summary["failed"] == []
    task = summary["tasks"]["tball-varied"]
    held = task["held_out"]
    # the scenes: 3 drawn with evaluation seed 0 (planboot run's final evaluation, with --contexts 3)
    ev = json.loads((run / "evaluation.json").read_text())
    assert held["contexts"] == len(ev["contexts"]) == 3 and held["contexts_key"] == ev["contexts_key"]
    assert "pending" not in held and sorted(held["arms"]) == sorted(arms)
    for init in arms:
        a = held["arms"][init]
        assert a["seeds"] == 2 and a["episodes"] == 6 and 0.0 <= a["success"] <= 1.0
        for seed in (0, 1):  # each (init, seed) evaluated once, kept for a resume
            assert (run / "evaluation" / held["contexts_key"] / f"{init}_seed{seed}.json").is_file()
        assert (a["planning_seconds_per_episode"] is not None) == (init == "replan")
        assert ("against_planner" in a) == (init != "planner")
    assert held["object"].startswith("distance along")  # the t-ball: the ball's distance

    md = (out / "summary.md").read_text()
    table = md.split("## Held-out scenes", 1)[1]
    tball = load_tball_varied()
    for init in arms:  # one row per arm, with its success and its object value
        a = held["arms"][init]
        line = next(ln for ln in table.splitlines() if ln.startswith(f"| tball-varied | {method_label(tball, init)} |"))
        assert f"| 2 | 3 | {a['success']:.0%} |" in line and f"| {a['object_final']:.3f} |" in line
    assert md in r.stdout  # what the command printed

    # --report: the same held-out table from what the run directory holds, nothing evaluated again
    for p in (run / "evaluation").rglob("*.json"):
        p.chmod(0o444)
    logs = []
    plan = plan_reproduction(
        tasks=["tball-varied"],
        seeds=2,
        iterations=1,
        rollouts=2,
        out=out,
        baselines=("ppo",),
        overrides=SETS,
        contexts=3,
    )
    again = report(plan, log=logs.append)
    assert again["tasks"]["tball-varied"]["held_out"] == held and not any("evaluating" in x for x in logs)
    # other scenes than the run directory's evaluation: said, not made up
    other = plan_reproduction(
        tasks=["tball-varied"], seeds=2, iterations=1, rollouts=2, out=out, baselines=("ppo",), overrides=SETS
    )
    pending = report(other, log=logs.append)["tasks"]["tball-varied"]["held_out"]
    assert pending["contexts"] == 20 and "not evaluated" in pending["pending"] and "arms" not in pending
    assert pending["contexts_key"] == contexts_key(final_contexts(other.experiments[0].task))


def load_tball_varied():
    from planboot.tasks.spec import load_task

    return load_task("tball-varied", SETS)

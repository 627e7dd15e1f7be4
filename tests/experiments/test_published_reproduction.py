"""docs/reproduction/ and docs/reproduction_kitchen/: the published reproductions agree with the
results.csv and config.json files beside them.

``published_problems`` recomputes each reproduction's summary.json from its committed rows and its
runs' config.json (the store's reader, the summaries' own functions: the arm labels from the task
each config.json records, ``registry.method_label``, never from the published summary), and
compares every published field with it, both ways (a field published but not recomputed is
reported too). The arms' ``bootstrap`` blocks (planning wall time, demo executions) come from the
demonstrations, which are not published: what the rows and config.json determine of them is
checked (the seeds, the planning seeds, the demos planned, the executions the iteration-0 rows
count, the means), the rest (planning seconds, executed progress) is taken as published. Then
summary.md must be what ``summary_markdown`` writes from the recomputed summary, the README's table
what ``results_table`` writes, and COMMAND.md must name the engine the config.json files record and
the executor summary.json says. The tamper tests at the end show that it reports a hand-edited
table cell, a swapped label, a missing arm and an extra field.
"""

from __future__ import annotations

import json
import math
import re
import shutil
from collections import Counter
from pathlib import Path

import pytest
from repo_scripts import load_script

from planboot.experiments.demo_prep import SEED_STRIDE
from planboot.experiments.ppb import success_criterion
from planboot.experiments.report import bootstrap_means
from planboot.experiments.reproduce import PAPER_SEEDS, SUITE_TASKS, TASKS, results_table, summary_markdown
from planboot.experiments.stats import REFERENCE, THRESHOLD, bootstrap_settings, compare_inits, summarise
from planboot.experiments.store import RunStore
from planboot.registry import method_label, method_labels
from planboot.tasks.spec import task_from_dict

REPO = Path(__file__).resolve().parents[2]


PUBLISH = load_script("publish_reproduction")  # COMMAND.md's generated lines
DOCS = REPO / "docs" / "reproduction"
KITCHEN = REPO / "docs" / "reproduction_kitchen"
METAWORLD = REPO / "docs" / "reproduction_metaworld"
README = REPO / "README.md"
# each published reproduction: its directory, its tasks in the order it ran them (summary.md's), its README markers
PUBLISHED = {
    "reproduction": (DOCS, TASKS, "reproduction-table"),
    "kitchen": (KITCHEN, SUITE_TASKS["kitchen"], "kitchen-table"),
    "metaworld": (METAWORLD, SUITE_TASKS["metaworld"], "metaworld-table"),
}


def _diff(want, got, path: str, out: list[str]) -> None:
    """Append to ``out`` where JSON values ``want`` (recomputed) and ``got`` (published) differ:
    the same keys both ways, lists of the same length, floats to 1e-12 relative (a JSON round trip
    keeps them exactly; the bootstrap CIs are seeded), nan as JSON's null or nan."""
    if isinstance(want, dict):
        if not isinstance(got, dict):
            out.append(f"{path}: {got!r} published, a mapping recomputed")
            return
        if set(want) - set(got):
            out.append(f"{path}: {sorted(set(want) - set(got))} recomputed but not published")
        if set(got) - set(want):
            out.append(f"{path}: {sorted(set(got) - set(want))} published but not recomputed")
        for k in sorted(set(want) & set(got)):
            _diff(want[k], got[k], f"{path}{k}" if path.endswith(":") else f"{path}.{k}", out)
    elif isinstance(want, (list, tuple)):
        if not isinstance(got, list) or len(got) != len(want):
            out.append(f"{path}: {got!r} published, {list(want)!r} recomputed")
            return
        for i, (x, y) in enumerate(zip(want, got, strict=True)):
            _diff(x, y, f"{path}[{i}]", out)
    elif isinstance(want, float) and math.isnan(want):
        if not (got is None or (isinstance(got, float) and math.isnan(got))):
            out.append(f"{path}: {got!r} published, nan recomputed")
    elif isinstance(want, float) and isinstance(got, (int, float)) and not isinstance(got, bool):
        if not math.isclose(want, got, rel_tol=1e-12, abs_tol=1e-15):
            out.append(f"{path}: {got!r} published, {want!r} recomputed")
    elif want != got or isinstance(want, bool) != isinstance(got, bool):
        out.append(f"{path}: {got!r} published, {want!r} recomputed")


def _bootstrap_problems(block: dict, exp: dict, task: dict, rows: list[dict], init: str, path: str) -> list[str]:
    """What the rows and config.json determine of a published ``bootstrap`` block (see
    ``runner.bootstrap_summary``): each seed is listed (per_seed) or ``missing``; per seed its
    planning seed (planning.seed + SEED_STRIDE x seed), ``demos.n`` demos planned, the demo
    executions that iteration 0's rows count (the arm's, and bc-ppo's, which clones the same seed's
    demos: one evaluation episode more each); the means over per_seed; each demo longer than the
    horizon of a listed seed. Planning seconds and executed progress are not in the rows."""
    out = []
    shared = bool(task["demos"]["shared"]) if init == "planner" else True
    if block.get("shared") != shared:
        out.append(f"{path}.shared: {block.get('shared')!r} published, {shared!r} in config.json")
    if block.get("horizon") != task["horizon"]:
        out.append(f"{path}.horizon: {block.get('horizon')!r} published, {task['horizon']!r} in config.json")
    per_seed = block.get("per_seed", [])
    listed = [p["seed"] for p in per_seed]
    seeds = exp.get("arm_seeds", {}).get(init, exp["seeds"])
    if sorted(listed + block.get("missing", [])) != sorted(seeds) or listed != sorted(listed):
        out.append(f"{path}: seeds {listed} + missing {block.get('missing')} published, {seeds} run")
    if not set(block.get("carried_over", [])) <= set(listed):
        out.append(f"{path}.carried_over: {block['carried_over']} not all in per_seed")
    first = {(r["init"], r["seed"]): r["episodes"] for r in rows if r["iteration"] == 0}
    for p in per_seed:
        s, where = p["seed"], f"{path}.per_seed[seed {p['seed']}]"
        # a recorded arm's demos (demo:FILE, the suite's expert) are not planned: no planning seed
        want = None if init in ("demo", "expert") else task["planning"]["seed"] + (0 if shared else SEED_STRIDE * s)
        if p["planning_seed"] != want:
            out.append(f"{where}.planning_seed: {p['planning_seed']} published, {want} from config.json")
        if p["planned"] != task["demos"]["n"] or not 0 < p["kept"] <= p["planned"]:
            out.append(f"{where}: kept {p['kept']} of {p['planned']} published, demos.n = {task['demos']['n']}")
        for arm in (init, "bc-ppo"):
            if (arm, s) in first and first[(arm, s)] != p["episodes"] + 1:
                out.append(
                    f"{where}.episodes: {p['episodes']} published, {arm}'s iteration-0 row counts "
                    f"{first[(arm, s)]} (the demo executions and one evaluation episode)"
                )
    if per_seed:
        _diff(
            bootstrap_means(per_seed), {k: block.get(k) for k in ("planning_seconds_mean", "episodes_mean")}, path, out
        )
    for e in block.get("longer_than_horizon", []):
        m = re.fullmatch(r"\d+ of seed (\d+)", e["demo"])
        if m is None or int(m.group(1)) not in listed or not e["duration"] > task["horizon"]:
            out.append(f"{path}.longer_than_horizon: {e} (not a listed seed's demo longer than {task['horizon']} s)")
    return out


def recompute(root: Path, tasks, published: dict) -> tuple[dict, list[str]]:
    """The summary.json of the reproduction in ``root`` (tasks in the order it ran them), as
    ``reproduce.write_summary`` computes it, from each task's results.csv and config.json; with the
    problems found in what it takes from ``published`` (its bootstrap blocks, its executor)."""
    problems, out_tasks, incomplete, engines, configs = [], {}, [], set(), {}
    for name in tasks:
        configs[name] = json.loads((root / name / "config.json").read_text())
        exp = configs[name]["experiment"]
        td = exp["task"]
        task = task_from_dict(td)
        engines.add(td["sim"]["engine"])
        inits = list(exp["inits"])
        seeds_of = {i: list(exp.get("arm_seeds", {}).get(i, exp["seeds"])) for i in inits}
        rows = [r for r in RunStore(root / name).rows() if r["task"] == name]
        labels = {**method_labels(td), **{i: method_label(td, i) for i in sorted({*inits, *(r["init"] for r in rows)})}}
        arms = summarise(rows, iteration_final=exp["iterations"], methods=labels, steps_per_episode=task.n_steps)
        for arm in arms.values():
            arm["success_criterion"] = success_criterion(task)
        pub_arms = ((published.get("tasks") or {}).get(name) or {}).get("arms") or {}
        for init in ("planner", "demo", "expert"):
            key = f"{name}/{init}"
            if key in arms and init in inits:
                block = (pub_arms.get(key) or {}).get("bootstrap")
                if block is None:
                    arms[key]["bootstrap"] = "a bootstrap block (not published)"
                else:
                    problems += _bootstrap_problems(block, exp, td, rows, init, f"summary.json:{key}.bootstrap")
                    arms[key]["bootstrap"] = block
        have = Counter((r["init"], r["seed"]) for r in rows if r["iteration"] <= exp["iterations"])
        incomplete += [
            {"task": name, "init": i, "seed": s, "rows": have[(i, s)], "of": exp["iterations"] + 1}
            for i in inits
            for s in seeds_of[i]
            if have[(i, s)] < exp["iterations"] + 1
        ]
        out_tasks[name] = {
            "policy": td["policy"],
            "methods": {**method_labels(td), **{i: method_label(td, i) for i in inits}},
            "inits": inits,
            "seeds": len(exp["seeds"]),
            "arm_seeds": {i: len(seeds_of[i]) for i in inits},
            "iterations": exp["iterations"],
            "rollouts": exp["rollouts"],
            "steps_per_episode": task.n_steps,
            "arms": arms,
            "final_test": compare_inits(rows, exp["iterations"]),
        }
    # how the summary was computed: only COMMAND.md says (a --report summary ran nothing: no executor)
    command = (root / "COMMAND.md").read_text()
    executor, workers = published.get("executor"), published.get("workers")
    said = "- summary: `--report`" if executor is None else f"- executor: {executor}, {workers} workers"
    if f"\n{said}" not in command:
        problems.append(f"COMMAND.md: no {said!r} line (summary.json's executor {executor!r}, workers {workers!r})")
    if f"\n- engine: {', '.join(sorted(engines))}\n" not in command:
        problems.append(f"COMMAND.md: no '- engine: {', '.join(sorted(engines))}' line (the runs' config.json)")
    if "```bash\nplanboot reproduce" not in command:
        problems.append("COMMAND.md: no planboot reproduce command")
    # which code computed which arms: generated from the config.json files (their provenance)
    computed = "\n".join(PUBLISH.computed_by(configs)) + "\n"
    if computed not in command.split(PUBLISH.NOTES, 1)[0]:
        problems.append("COMMAND.md: its account of which code computed which arms is not what config.json gives")
    summary = {
        "tasks": out_tasks,
        "statistics": {**bootstrap_settings(), "threshold": THRESHOLD, "reference": REFERENCE},
        "failed": [],  # a --report summary has none; a run that failed is in incomplete
        "incomplete": incomplete,
        "executor": executor,
        "workers": workers,
    }
    return summary, problems


def _block(text: str, marker: str) -> str | None:
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->\n"
    if text.count(start) != 1 or text.count(end) != 1:
        return None
    return text.split(start, 1)[1].split(end, 1)[0]


def published_problems(root: Path, tasks, readme: Path | None = None, marker: str | None = None) -> list[str]:
    """Everything in the reproduction published in ``root`` (and in ``readme``'s table between its
    ``marker`` lines) that its rows and config.json files do not give: [] when all agree."""
    published = json.loads((root / "summary.json").read_text())
    want, problems = recompute(root, tasks, published)
    _diff(want, published, "summary.json:", problems)
    md = (root / "summary.md").read_text()
    if md != summary_markdown(want):
        wrong = sorted(set(md.splitlines()) ^ set(summary_markdown(want).splitlines()))
        problems.append("summary.md differs from the recomputed summary's: " + " / ".join(wrong[:4]))
    if readme is not None:
        got = _block(readme.read_text(), marker)
        table = results_table(json.loads(json.dumps(want, sort_keys=True)))  # as published: summary.json's order
        if got != table:
            wrong = sorted(set((got or "").splitlines()) ^ set(table.splitlines()))
            problems.append(
                f"{readme.name}: the {marker} block differs from the recomputed summary's table: "
                + " / ".join(wrong[:4])
            )
    return problems


@pytest.mark.parametrize("which", sorted(PUBLISHED))
def test_every_published_field_is_what_the_rows_and_configs_give(which):
    root, tasks, marker = PUBLISHED[which]
    assert published_problems(root, tasks, README, marker) == []


def test_every_task_has_20_seeds_of_every_iteration_for_planner_and_random():
    published = json.loads((DOCS / "summary.json").read_text())
    assert set(published["tasks"]) == set(TASKS)
    for name in TASKS:
        t = published["tasks"][name]
        rows = [r for r in RunStore(DOCS / name).rows() if r["task"] == name]
        for init in ("planner", "random"):
            got = {(r["seed"], r["iteration"]) for r in rows if r["init"] == init}
            assert got == {(s, i) for s in range(PAPER_SEEDS) for i in range(t["iterations"] + 1)}, (name, init)
        cfg = json.loads((DOCS / name / "config.json").read_text())["experiment"]
        assert cfg["seeds"] == list(range(PAPER_SEEDS))
    # every arm of every task finished, SB3 SAC's included (run on all four tasks: COMMAND.md)
    assert published["failed"] == [] and published["incomplete"] == []


def test_the_kitchen_has_5_seeds_of_every_iteration_for_every_arm():
    """FrankaKitchen's four tasks, every arm (SAC's included) at 5 seeds of every iteration, scored
    by the suite's own success."""
    pub = json.loads((KITCHEN / "summary.json").read_text())
    assert set(pub["tasks"]) == set(SUITE_TASKS["kitchen"]) and pub["failed"] == [] and pub["incomplete"] == []
    for name, t in pub["tasks"].items():
        rows = [r for r in RunStore(KITCHEN / name).rows() if r["task"] == name]
        assert t["inits"] == ["planner", "random", "ppo", "bc-ppo", "sac"]
        for init in t["inits"]:
            got = {(r["seed"], r["iteration"]) for r in rows if r["init"] == init}
            assert got == {(s, i) for s in range(5) for i in range(t["iterations"] + 1)}, (name, init)
            assert "episode_task_completions" in t["arms"][f"{name}/{init}"]["success_criterion"]


def test_metaworld_has_5_seeds_of_every_iteration_for_planner_random_and_expert_and_3_of_ppo():
    """Meta-World's six tasks: planner, random and the expert arm at 5 seeds, SB3 PPO from scratch at
    3, every iteration, scored by the suite's own success; the expert's ceiling is recorded."""
    pub = json.loads((METAWORLD / "summary.json").read_text())
    assert set(pub["tasks"]) == set(SUITE_TASKS["metaworld"]) and pub["failed"] == [] and pub["incomplete"] == []
    for name, t in pub["tasks"].items():
        rows = [r for r in RunStore(METAWORLD / name).rows() if r["task"] == name]
        assert t["inits"] == ["planner", "random", "expert", "ppo"]
        for init in t["inits"]:
            n = 3 if init == "ppo" else 5
            got = {(r["seed"], r["iteration"]) for r in rows if r["init"] == init}
            assert got == {(s, i) for s in range(n) for i in range(t["iterations"] + 1)}, (name, init)
            assert "info['success']" in t["arms"][f"{name}/{init}"]["success_criterion"]
        expert = t["arms"][f"{name}/expert"]["bootstrap"]["expert"]
        assert expert["source"].startswith("metaworld.policies: ") and len(expert["ceiling"]) == 1


# ------------------------------------------------------------------------------------------------
# The check reports what a hand edit changes
# ------------------------------------------------------------------------------------------------


@pytest.fixture
def copy(tmp_path):
    """The kitchen reproduction (the smaller one: 5 seeds) and the README, copied to edit."""
    root = tmp_path / "reproduction_kitchen"
    shutil.copytree(KITCHEN, root)
    shutil.copy2(README, tmp_path / "README.md")
    return root, tmp_path / "README.md"


def _problems(root, readme):
    return published_problems(root, SUITE_TASKS["kitchen"], readme, "kitchen-table")


def _republish(root: Path, readme: Path, summary: dict) -> None:
    """Write ``summary`` as the publisher would: summary.json, summary.md (in the run's task order)
    and the README's table, all three consistent with each other."""
    (root / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    ordered = {**summary, "tasks": {n: summary["tasks"][n] for n in SUITE_TASKS["kitchen"]}}
    (root / "summary.md").write_text(summary_markdown(ordered))
    text = readme.read_text()
    readme.write_text(text.replace(_block(text, "kitchen-table"), results_table(summary)))


def test_the_untouched_copy_has_no_problem(copy):
    assert _problems(*copy) == []


@pytest.mark.parametrize("where", ["README.md", "summary.md"])
def test_a_hand_edited_table_cell_is_reported(copy, where):
    root, readme = copy
    path = readme if where == "README.md" else root / "summary.md"
    task = json.loads((root / "summary.json").read_text())["tasks"]["kitchen-microwave"]
    arm = task["arms"]["kitchen-microwave/planner"]
    cell = f"{arm['final_mean']:.3f} ± {arm['final_se']:.3f}"
    text = path.read_text()
    assert text.count(cell) == 1
    path.write_text(text.replace(cell, f"{arm['final_mean'] + 0.001:.3f} ± {arm['final_se']:.3f}"))
    problems = _problems(root, readme)
    assert len(problems) == 1 and problems[0].startswith(where) and cell in problems[0]


def test_a_hand_edited_summary_number_is_reported_even_where_the_tables_agree(copy):
    root, readme = copy
    summary = json.loads((root / "summary.json").read_text())
    summary["tasks"]["kitchen-microwave"]["arms"]["kitchen-microwave/planner"]["final_mean"] += 0.01
    _republish(root, readme, summary)
    problems = _problems(root, readme)
    assert any(
        p.startswith("summary.json:tasks.kitchen-microwave.arms.kitchen-microwave/planner.final_mean:")
        for p in problems
    ), problems


def test_a_swapped_label_is_reported_even_where_every_published_file_agrees(copy):
    """The labels come from each run's config.json: two arms' labels swapped consistently in
    summary.json, summary.md and the README are still reported."""
    root, readme = copy
    summary = json.loads((root / "summary.json").read_text())
    t = summary["tasks"]["kitchen-light-switch"]
    a, b = t["arms"]["kitchen-light-switch/planner"], t["arms"]["kitchen-light-switch/random"]
    a["method"], b["method"] = b["method"], a["method"]
    t["methods"]["planner"], t["methods"]["random"] = t["methods"]["random"], t["methods"]["planner"]
    _republish(root, readme, summary)
    problems = _problems(root, readme)
    for key in (
        "arms.kitchen-light-switch/planner.method",
        "arms.kitchen-light-switch/random.method",
        "methods.planner",
        "methods.random",
    ):
        assert any(p.startswith(f"summary.json:tasks.kitchen-light-switch.{key}:") for p in problems), (key, problems)


def test_a_dropped_arm_and_an_extra_field_are_reported(copy):
    root, readme = copy
    summary = json.loads((root / "summary.json").read_text())
    del summary["tasks"]["kitchen-hinge-cabinet"]["arms"]["kitchen-hinge-cabinet/sac"]
    summary["tasks"]["kitchen-slide-cabinet"]["arms"]["kitchen-slide-cabinet/ppo"]["final_median"] = 0.5
    _republish(root, readme, summary)
    problems = _problems(root, readme)
    assert (
        "summary.json:tasks.kitchen-hinge-cabinet.arms: ['kitchen-hinge-cabinet/sac'] recomputed but not published"
    ) in problems
    assert (
        "summary.json:tasks.kitchen-slide-cabinet.arms.kitchen-slide-cabinet/ppo: ['final_median'] published "
        "but not recomputed"
    ) in problems


def test_a_bootstrap_block_at_odds_with_the_rows_is_reported(copy):
    root, readme = copy
    summary = json.loads((root / "summary.json").read_text())
    block = summary["tasks"]["kitchen-microwave"]["arms"]["kitchen-microwave/planner"]["bootstrap"]
    block["per_seed"][2]["episodes"] = 2  # the iteration-0 rows count 1 demo execution
    block["episodes_mean"] = 1.2
    _republish(root, readme, summary)
    problems = _problems(root, readme)
    # reported twice: the planner arm's iteration-0 row and bc-ppo's (which clones the same demos) count 1
    assert sum("bootstrap.per_seed[seed 2].episodes: 2 published" in p for p in problems) == 2, problems
    assert problems == [p for p in problems if "bootstrap" in p]


def test_commandmd_names_what_each_config_json_records(copy):
    """COMMAND.md's account of which code computed which arms is regenerated from the config.json
    files: a commit typed into it, or a config.json whose provenance it does not name, is reported."""
    root, readme = copy
    command = root / "COMMAND.md"
    text = command.read_text()
    generated = "\n".join(
        PUBLISH.computed_by({t: json.loads((root / t / "config.json").read_text()) for t in SUITE_TASKS["kitchen"]})
    )
    assert generated in text and "## Which code computed which arms" in generated
    command.write_text(text.replace(generated, generated.replace("not recorded", "commit `0123456789`", 1)))
    assert any("which code computed which arms" in p for p in _problems(root, readme))
    command.write_text(text)
    cfg_path = root / SUITE_TASKS["kitchen"][0] / "config.json"
    cfg = json.loads(cfg_path.read_text())
    cfg["provenance"] = {
        "git": {"commit": "f" * 40, "dirty": True},
        "cpu": {"numpy_avx512": False, "openblas": "Haswell"},
    }
    cfg_path.write_text(json.dumps(cfg))
    assert any("which code computed which arms" in p for p in _problems(root, readme))

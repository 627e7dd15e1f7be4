"""The public Python API (``planboot/__init__.py``): the README's Python section runs, its numbers are
the command line's, and every exported name is documented."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import planboot
from planboot.errors import ConfigError, RunDirectoryError, TaskError

README = Path(__file__).resolve().parents[1] / "README.md"


def readme_python() -> str:
    """The first ```python block of the README's "From Python" section."""
    text = README.read_text()
    section = text[text.index("## From Python") :]
    section = section[: section.index("\n## ", 1)]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


def test_the_readme_python_section_runs_and_agrees_with_the_run_directory(tmp_path, monkeypatch, capsys):
    code = readme_python()
    assert len(code.strip().splitlines()) <= 25  # "about 20 lines"
    monkeypatch.chdir(tmp_path)
    ns: dict = {}
    exec(compile(code, "README.md", "exec"), ns)
    out = capsys.readouterr().out.splitlines()
    demo_line = next(line for line in out if line.startswith("demo: "))
    assert int(re.search(r"opened (\d+)% of the way", demo_line).group(1)) >= 50
    updates = [line for line in out if line.startswith("update ")]
    assert [int(line.split()[1].rstrip(":")) for line in updates] == [0, 1, 2, 3]
    learned, run = ns["learned"], ns["run"]
    # learn() in this process and the run directory's seed 0 are the same computation: same numbers
    rows = run.rows("planner", 0)
    assert [r["iteration"] for r in rows] == [0, 1, 2, 3]
    np.testing.assert_allclose(
        [r.normalized_return for r in learned.results], [r["normalized_return"] for r in rows], rtol=0, atol=1e-12
    )
    assert [r.episodes for r in learned.results] == [r["episodes"] for r in rows]
    assert learned.policy.goal.shape == (7,)
    # the final policy is the search's mean, not the fitted DMP it started from
    np.testing.assert_array_equal(learned.policy.get_params(), learned.learner.search.mean)
    assert any(line.startswith("planner → LWR → PI²-CMA: ") for line in out)
    assert any(line.startswith("random → PI²-CMA: ") for line in out)
    assert (tmp_path / "runs" / "from_python" / "results.csv").is_file()
    assert len(run.rows()) == 2 * 2 * 4


def test_a_run_directory_reads_back(tmp_path):
    run = planboot.run_experiment(
        "drawer", inits=["planner"], seeds=1, iterations=1, rollouts=2, out=tmp_path / "r", log=None
    )
    again = planboot.open_run(tmp_path / "r")
    assert again.rows() == run.rows() and len(run.rows()) == 2
    assert again.inits == ["planner"] and again.seeds("planner") == [0]
    assert again.task == planboot.load_task(
        {**planboot.load_task("drawer").to_dict(), "search": {"iterations": 1, "rollouts": 2, "algorithm": ""}}
    )
    newest, first = again.checkpoint("planner", 0), again.checkpoint("planner", 0, 0)
    assert set(newest) == set(first) and "mean" in newest
    assert len(again.updates("planner", 0)) == 1
    df = again.to_dataframe()
    assert list(df["iteration"]) == [0, 1] and set(df["method"]) == {"planner → LWR → PI²-CMA"}
    with pytest.raises(RunDirectoryError, match="no checkpoint of planner seed 0 iteration 7"):
        again.checkpoint("planner", 0, 7)
    with pytest.raises(RunDirectoryError, match="not a run directory"):
        planboot.open_run(tmp_path)
    assert run.failures() == []
    (tmp_path / "r" / "curves.png").unlink()
    assert planboot.plot_run(tmp_path / "r") == tmp_path / "r" / "curves.png"  # what planboot plot redraws
    assert (tmp_path / "r" / "curves.png").stat().st_size > 0
    with pytest.raises(RunDirectoryError, match="has no results.csv; expected a run directory"):
        planboot.plot_run(tmp_path)


def test_the_failed_runs_are_read_from_the_summary(tmp_path):
    """Run.failures: what planboot run's exit status 1 is decided on, per failed (arm, seed)."""
    import json

    (tmp_path / "config.json").write_text(json.dumps({"experiment": {"inits": ["planner", "random"]}}))
    failed = {
        "seed": 1,
        "error": "PlanningError: planning stage 'object_plan' failed: time limit reached",
        "kind": "PlanningError",
        "attempts": 1,
    }
    (tmp_path / "summary.json").write_text(
        json.dumps(
            {
                "drawer/planner": {"task": "drawer", "init": "planner", "seeds": 1, "failed": [failed]},
                "drawer/random": {"task": "drawer", "init": "random", "seeds": 2},
            }
        )
    )
    assert planboot.open_run(tmp_path).failures() == [{"init": "planner", **failed}]


def test_load_task_takes_a_name_a_path_a_mapping_or_a_spec(tmp_path):
    by_name = planboot.load_task("drawer")
    assert planboot.load_task(by_name.path) == by_name
    assert planboot.load_task(by_name.to_dict()) == by_name
    assert planboot.load_task(by_name) is by_name
    assert planboot.load_task("drawer", engine="mujoco").sim.engine == "mujoco"
    d = {k: v for k, v in by_name.to_dict().items() if k not in ("path", "name")}
    d["object"] = {**d["object"], "urdf": str(by_name.resolve(by_name.object.urdf))}
    mine = planboot.load_task(d)  # no path: relative paths from the working directory
    assert mine.name == "task" and mine.object.urdf.endswith("drawer.urdf")
    with pytest.raises(TaskError, match="expected a task name, a path to a .toml file, a mapping"):
        planboot.load_task(3)
    with pytest.raises(TaskError, match=r"search\.rollouts: got 0"):
        planboot.load_task({**by_name.to_dict(), "search": {"rollouts": 0}})


def test_learn_and_plan_check_their_arguments():
    with pytest.raises(ConfigError, match="init: got 'demo'"):
        planboot.learn("drawer", "demo")
    with pytest.raises(ConfigError, match="iterations: got 0"):
        planboot.learn("drawer", "random", iterations=0)
    with pytest.raises(ConfigError, match="rollouts: got 1"):
        planboot.learn("drawer", "random", rollouts=1)
    with pytest.raises(ConfigError, match="n: got 0"):
        planboot.plan_demos("drawer", n=0)


def test_learn_from_random_needs_no_demos_and_reports_every_iteration():
    seen = []
    learned = planboot.learn("drawer", "random", iterations=2, rollouts=2, callback=seen.append)
    assert [r.iteration for r in seen] == [0, 1, 2] and seen == learned.results
    assert learned.final.episodes == 2 * 3 + 1  # per update K exploration + 1 evaluation, plus the first


def test_make_env_in_both_conventions():
    with planboot.make_env("drawer") as env:
        assert env.action_space.dtype == np.float64 and env.action_space.high[0] > 1  # rad/s
    with planboot.make_env("drawer", standard=True) as env:
        assert env.action_space.dtype == np.float32 and float(env.action_space.high[0]) == 1.0


def test_every_public_name_resolves_and_is_documented():
    for name in planboot.__all__:
        obj = getattr(planboot, name)
        assert inspect.getdoc(obj), name
    for fn in (
        planboot.load_task,
        planboot.plan_demos,
        planboot.make_env,
        planboot.learn,
        planboot.run_experiment,
        planboot.open_run,
        planboot.register_learner,
        planboot.register_search,
    ):
        doc = inspect.getdoc(fn)
        assert "Parameters" in doc or "``" in doc, fn.__name__
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        planboot.nope  # noqa: B018


def test_importing_planboot_loads_no_engine_and_no_torch():
    code = (
        "import sys, planboot; planboot.load_task('drawer'); "
        "print(sorted(m for m in ('torch', 'pybullet', 'mujoco', 'ompl') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"

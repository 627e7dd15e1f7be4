"""The documentation site: ``mkdocs build --strict`` passes (no broken link, no docstring mkdocstrings
cannot read), its key pages are there, and the generated references cover the code: every task-file
key of ``planboot.tasks.spec`` and every option of ``planboot.cli.build_parser()``."""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import get_args, get_origin, get_type_hints

import pytest

from planboot import _docs
from planboot.tasks import spec

ROOT = Path(__file__).resolve().parents[1]
PAGES = [
    "index.html",
    "quickstart/index.html",
    "concepts/index.html",
    "tutorial/index.html",
    "tasks/index.html",
    "run-directory/index.html",
    "reproduce/index.html",
    "engines/index.html",
    "metaworld/index.html",
    "baselines/index.html",
    "varied/index.html",
    "reference/task-file/index.html",
    "reference/cli/index.html",
    "reference/api/index.html",
    "RELIABILITY/index.html",
    "benchmarks/index.html",
    "reproduction/summary/index.html",
    "layout/index.html",
]


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("site")
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(out)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "WARNING" not in proc.stderr, proc.stderr
    return out


def test_the_site_builds_strictly_with_its_pages(site):
    missing = [p for p in PAGES if not (site / p).is_file()]
    assert missing == []
    for image in ("drawer_curves.png", "reproduction/figure3.png", "tball_swing.png"):
        assert (site / image).is_file()
    assert not (site / "hooks.py").exists()


def test_the_generated_pages_are_in_the_site(site):
    task = (site / "reference/task-file/index.html").read_text()
    assert "search.rollouts" in task and "sim.mujoco.motor_impedance" in task and "<!-- planboot:" not in task
    cli = (site / "reference/cli/index.html").read_text()
    assert "--engine" in cli and "planboot reproduce" in cli and "<!-- planboot:" not in cli
    api = (site / "reference/api/index.html").read_text()
    for name in (
        "planboot.api.learn",
        "planboot.api.run_experiment",
        "planboot.registry.register_learner",
        "planboot.experiments.learners.Learner",
        "planboot.experiments.learners.SearchContext",
    ):
        assert f'id="{name}"' in api, name
    # the docstrings' Sphinx roles are shown as code, not as ":class:`...`" (docs/griffe_roles.py)
    roles = re.findall(r":(?:class|func|meth|attr|mod|exc):(?:`|<code>)", api)
    assert roles == [] and "<code>TaskSpec</code>" in api
    assert not (site / "griffe_roles.py").exists()
    # BENCHMARKS.md is included whole (pymdownx.snippets), not linked
    assert "rollout_speedup_2_workers" in (site / "benchmarks/index.html").read_text()


def _fields(cls, prefix=""):
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if cls is spec.TaskSpec and f.name in ("path", "extensions"):
            continue
        key = f"{prefix}.{f.name}" if prefix else f.name
        hint = hints[f.name]
        if dataclasses.is_dataclass(hint):
            yield from _fields(hint, key)
        elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
            yield from _fields(get_args(hint)[0], key)
        else:
            yield key


def test_the_task_reference_covers_every_key_of_the_spec():
    text = _docs.task_reference_markdown()
    keys = list(_fields(spec.TaskSpec))
    assert len(keys) > 90 and sorted(_docs.task_keys()) == sorted(keys)
    documented = re.findall(r"^\| `([^`]+)` \|", text, re.M)
    assert set(keys) <= set(documented)
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\| `([^`]+)` \|.*\| ([^|\n]*) \|$", text, re.M)}
    # the checks each field declares (spec.FIELD_CHECKS), and the reference states them
    declared = {key: f.metadata for key, f, _ in spec.task_fields()}
    assert sorted(declared) == sorted(keys)
    for key, checks in declared.items():
        assert ("> 0" in rows[key]) == bool(checks.get("positive")), key
        assert ("≥ 0" in rows[key]) == bool(checks.get("non_negative")), key
        assert ("numbers" in rows[key]) == ("length" in checks), key
    for key, bound in spec.AT_MOST.items():  # a count with its thousands apart, a number as it is
        assert (f"≤ {bound:,}".replace(",", " ") if isinstance(bound, int) else f"≤ {bound:g}") in rows[key], key
    assert spec.AT_MOST["search.rollouts"] == 10_000 and "≤ 10 000" in rows["search.rollouts"]
    assert spec.AT_MOST["npg.gamma"] == 1 and "≤ 1" in rows["npg.gamma"]
    for key, accepted in spec.choices().items():
        assert all(f'`"{a}"`' in rows[key] for a in accepted), key
    assert '`"rrtstar"`' in rows["planning.planner"] and '`"primitive"`' in rows["sim.mujoco.collision"]
    # each table's docstring is there
    for cls in (spec.RobotSpec, spec.SimSpec, spec.MujocoSimSpec, spec.SearchSpec, spec.PI2CMASpec, spec.NPGSpec):
        assert cls.__doc__.strip().splitlines()[0] in text, cls
    assert "## [sim.mujoco]" in text and "## [[fixtures]]" in text and "## [pi2cma]" in text


def test_the_cli_reference_covers_every_command_and_option():
    from planboot.cli import build_parser

    text = _docs.cli_reference_markdown()

    def commands(parser, prefix=""):  # a group's actions too: demo, demo import
        sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        for name, p in sub.choices.items() if sub else ():
            yield prefix + name, p
            yield from commands(p, f"{prefix}{name} ")

    names = []
    for name, p in commands(build_parser()):
        names.append(name)
        assert f"### `planboot {name}`" in text, name
        section = text[text.index(f"### `planboot {name}`") :]
        section = section[: section.find("\n### ", 1) if "\n### " in section[1:] else len(section)]
        for action in p._actions:
            for option in action.option_strings:
                if option not in ("-h", "--help"):
                    assert f"`{option}" in section, (name, option)
    assert "demo import" in names


def test_the_readme_links_to_pages_that_exist():
    readme = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(((?:docs/)?[^)#]+\.md)\)", readme)
    assert len(links) >= 10
    assert [link for link in links if not (ROOT / link).is_file()] == []


def test_the_tutorials_plugin_example_runs():
    """The tutorial's CEM example, as printed, registers a search that a task file then runs."""
    import re

    import planboot
    from planboot import registry

    text = (Path(__file__).resolve().parents[1] / "docs" / "tutorial.md").read_text()
    section = text[text.index("## Your own policy class or search") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    toml = re.search(r"```toml\n(\[search\].*?)```", section, re.S).group(1)
    try:
        exec(compile(code, "docs/tutorial.md", "exec"), {})
        import tomllib

        tables = tomllib.loads(toml)
        task = planboot.load_task({**planboot.load_task("drawer").to_dict(), **tables})
        assert task.search.algorithm == "cem" and task.table("cem").elite_fraction == 0.3
        learned = planboot.learn(task, "planner", iterations=1, rollouts=3)
        assert [r.iteration for r in learned.results] == [0, 1]
        assert type(learned.learner.search).__name__ == "CEM"
        assert (
            planboot.learn(planboot.load_task("drawer"), "planner", iterations=1, rollouts=3).results[0]
            == learned.results[0]
        )  # the same fitted DMP as PI²-CMA's arm
    finally:
        registry.unregister("cem")

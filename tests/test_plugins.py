"""Extension without forking: a parameter search and a whole learner defined here, in the test,
run end to end through ``planboot run`` (in this process, on worker processes, and as an installed
plugin found through the ``planboot.plugins`` entry-point group)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import planboot
from planboot import registry
from planboot.cli import main
from planboot.errors import ConfigError, TaskError
from planboot.experiments.store import RunStore

# A cross-entropy method over the DMP's parameters, and a learner of its own policy class (a
# piecewise-constant joint velocity profile, searched by the same CEM): a
# plugin module as a user would write one.
PLUGIN = textwrap.dedent('''
    """A planboot plugin: CEM over a parameter vector, and a piecewise-velocity learner."""
    from dataclasses import dataclass

    import numpy as np

    import planboot
    from planboot.errors import TaskError
    from planboot.experiments.rollouts import EXPLORATION, POLICY_INIT, Rollouts, generator, run_policy
    from planboot.registry import FITTED


    @dataclass(frozen=True)
    class CEMSettings:
        elite_fraction: float = 0.5
        weight_std: float = 0.02         # relative, as [pi2cma] weight_std (the DMP learner scales it)
        random_weight_std: float = 0.2

        def __post_init__(self):
            if not 0 < self.elite_fraction <= 1:
                raise TaskError(f"cem.elite_fraction: got {self.elite_fraction!r}; expected a value in (0, 1]")


    class CEM:
        """Diagonal-Gaussian cross-entropy method: the mean and variance of the elite samples."""

        def __init__(self, mean, var, n, elite_fraction):
            self.mean, self.var = np.asarray(mean, float).copy(), np.asarray(var, float).copy()
            self.n, self.n_elite = n, max(1, int(round(elite_fraction * n)))

        def ask(self, rng):
            return self.mean + rng.standard_normal((self.n, len(self.mean))) * np.sqrt(self.var)

        def tell(self, thetas, costs):
            total = np.asarray(costs).sum(axis=1)
            elite = np.argsort(total, kind="stable")[: self.n_elite]
            self.mean = thetas[elite].mean(axis=0)
            self.var = thetas[elite].var(axis=0) + 1e-12
            return {"cost_mean": float(total.mean()), "elite_cost": float(total[elite].mean())}

        def state_dict(self):
            return {"mean": self.mean.copy(), "var": self.var.copy()}

        def load_state_dict(self, d):
            self.mean, self.var = np.array(d["mean"]), np.array(d["var"])


    def cem_search(theta0, blocks, context):
        s = context.settings
        found, covs = context.exploration(s.weight_std if context.fitted else s.random_weight_std)
        var = np.zeros(len(theta0))
        for b, c in zip(found, covs):
            var[b.index] = np.diag(c)
        return CEM(theta0, var, context.rollouts, s.elite_fraction)


    class PiecewiseVelocity:
        """A policy of S x d numbers: a joint velocity per joint (rad/s) held over each of S equal
        segments of the demonstration's duration, then stop; fitted to the demo's mean velocity
        in each segment (an open-loop replay of the plan at a coarse resolution)."""

        SEGMENTS = 20

        def __init__(self, task, env):
            self.task, self.env = task, env
            self.rollouts_per_update = task.search.rollouts
            self.duration = task.horizon

        def init_policy(self, init, demos, seed):
            d, s = self.env.n_joints, self.SEGMENTS
            if init in FITTED:
                demo = demos.demos[0]
                t = demo.t - demo.t[0]
                self.duration = float(min(t[-1], self.task.horizon))
                seg = np.minimum((t / self.duration * s).astype(int), s - 1)
                theta = np.stack([demo.qd[seg == k].mean(axis=0) for k in range(s)]).ravel()
            else:
                theta = generator(seed, init, POLICY_INIT).normal(0.0, 0.1, s * d)
            self.search = CEM(theta, np.full(s * d, 0.02 ** 2), self.rollouts_per_update, 0.5)

        def _episode(self, theta):
            v = theta.reshape(self.SEGMENTS, -1)
            dt, s = self.task.control_dt, self.SEGMENTS
            def act(obs, i):
                k = int(i * dt / self.duration * s)
                return v[k] if k < s else 0 * v[0]
            return run_policy(self.env, act)

        def _rollouts(self, thetas):
            trs = [self._episode(t) for t in thetas]
            costs = np.stack([-t.rewards for t in trs])
            return Rollouts(costs, -costs.sum(axis=1), np.array([t.q_object[-1] for t in trs]),
                            [t.left_rest for t in trs], [t.success for t in trs])

        def evaluate(self, on_step=None):
            return self._rollouts(self.search.mean[None, :])

        def update(self, seed, init, iteration):
            thetas = self.search.ask(generator(seed, init, EXPLORATION, iteration))
            ro = self._rollouts(thetas)
            return self.search.tell(thetas, ro.costs)

        def state_dict(self):
            return {**self.search.state_dict(), "duration": np.array(self.duration)}

        def load_state_dict(self, d):
            self.search.load_state_dict(d)
            self.duration = float(d["duration"])


    def register():
        planboot.register_search("cem", cem_search, label="CEM", settings=CEMSettings)
        planboot.register_learner("piecewise-velocity", PiecewiseVelocity, fit="segment means", search="CEM")
''')

TINY = ["--seeds", "1", "--iterations", "2", "--rollouts", "3", "--workers", "1"]


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    """The plugin module importable (here and in spawned workers), registered; unregistered after."""
    (tmp_path / "cem_plugin.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    mod = importlib.import_module("cem_plugin")
    mod.register()
    yield mod
    for name in ("cem", "piecewise-velocity"):
        registry.unregister(name)
    sys.modules.pop("cem_plugin", None)


def _task_file(tmp_path, extra: str) -> Path:
    src = Path(planboot.load_task("drawer").path)
    text = src.read_text().replace('"assets/', f'"{src.parent}/assets/') + extra
    path = tmp_path / "drawer_plugin.toml"
    path.write_text(text)
    return path


def test_a_registered_search_runs_through_planboot_run(plugin, tmp_path, capsys):
    """[search] algorithm = "cem" with its [cem] table: the DMP fitted as for PI²-CMA (the same
    iteration-0 row), CEM's own statistics in updates/, its state in the checkpoints, its name in
    the labels; and a rerun after deleting the last row resumes to the same numbers."""
    cem = _task_file(tmp_path, "\n[cem]\nelite_fraction = 0.34\n")
    cem.write_text(cem.read_text().replace("[search]\n", '[search]\nalgorithm = "cem"\n'))
    assert planboot.load_task(cem).table("cem").elite_fraction == 0.34
    out = tmp_path / "cem"
    assert main(["run", str(cem), "--init", "planner", "--out", str(out), *TINY]) == 0
    ref = tmp_path / "pi2"
    assert main(["run", "drawer", "--init", "planner", "--out", str(ref), *TINY]) == 0
    rows, ref_rows = RunStore(out).rows(), RunStore(ref).rows()
    assert [r["iteration"] for r in rows] == [0, 1, 2]
    assert rows[0] == ref_rows[0]  # the same fitted DMP, evaluated the same way
    assert [r["episodes"] for r in rows] == [r["episodes"] for r in ref_rows]
    assert rows[1]["return"] != ref_rows[1]["return"]  # a different search moved it
    updates = RunStore(out).updates("planner", 0)
    assert len(updates) == 2 and {"cost_mean", "elite_cost"} <= set(updates[0])
    assert updates[0]["elite_cost"] <= updates[0]["cost_mean"]
    ckpt = RunStore(out).load_checkpoint("planner", 0, 2)
    assert set(ckpt) == {"mean", "var"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drawer/planner"]["method"] == "planner → LWR → CEM"
    config = json.loads((out / "config.json").read_text())
    assert config["experiment"]["task"]["cem"] == {"elite_fraction": 0.34, "weight_std": 0.02, "random_weight_std": 0.2}
    # resume: drop the last row; the rerun recomputes it from iteration 1's checkpoint, identically
    text = (out / "results.csv").read_text().splitlines(keepends=True)
    (out / "results.csv").write_text("".join(text[:-1]))
    assert main(["run", str(cem), "--init", "planner", "--out", str(out), *TINY]) == 0
    assert RunStore(out).rows() == rows


def test_a_plugin_table_is_validated_like_the_task_file(plugin, tmp_path):
    bad = _task_file(tmp_path, "\n[cem]\nelite_fraction = 2.0\n")
    with pytest.raises(TaskError, match=r"cem\.elite_fraction: got 2\.0"):
        planboot.load_task(bad)
    unknown = _task_file(tmp_path, "\n[cem]\nelites = 2\n")
    with pytest.raises(TaskError, match=r"cem\.elites: unknown key; accepted keys are elite_fraction"):
        planboot.load_task(unknown)
    typo = _task_file(tmp_path, "")
    typo.write_text(typo.read_text().replace("[search]\n", '[search]\nalgorithm = "cme"\n'))
    with pytest.raises(TaskError, match=r"search\.algorithm: got 'cme'; expected one of 'pi2cma', 'cem'"):
        planboot.load_task(typo)


def test_a_registered_learner_runs_on_worker_processes(plugin, tmp_path):
    """policy = "piecewise-velocity": a policy class of the user's, with its search. On two spawned
    workers (the registration travels with the jobs) the rows equal a serial run's, and the labels
    name it."""
    task = _task_file(tmp_path, "")
    task.write_text(task.read_text().replace('policy = "dmp"', 'policy = "piecewise-velocity"'))
    spec = planboot.load_task(task)
    assert spec.policy == "piecewise-velocity"
    common = dict(inits=["planner", "random"], seeds=1, iterations=2, rollouts=3, log=None)
    serial = planboot.run_experiment(spec, out=tmp_path / "serial", executor="serial", **common)
    pooled = planboot.run_experiment(spec, out=tmp_path / "pool", workers=2, executor="process", **common)
    key = lambda r: (r["init"], r["seed"], r["iteration"])  # noqa: E731
    assert sorted(serial.rows(), key=key) == sorted(pooled.rows(), key=key)
    assert len(serial.rows()) == 6
    summary = serial.summary()
    assert summary["drawer/planner"]["method"] == "planner → segment means → CEM"
    assert summary["drawer/random"]["method"] == "random → CEM"
    # the plan's segment-mean velocities, replayed open loop, open the drawer; random ones do not
    rows = {r["init"]: r for r in serial.rows() if r["iteration"] == 0}
    assert rows["planner"]["object_final"] > 0.2 and rows["planner"]["normalized_return"] > 0.5  # goal 0.30 m
    assert abs(rows["random"]["object_final"]) < 0.01


def test_an_installed_plugin_is_found_through_its_entry_point(tmp_path):
    """A package that declares ``[project.entry-points."planboot.plugins"]`` is picked up by
    ``planboot run`` in a fresh process, with no import in user code."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "cem_plugin.py").write_text(PLUGIN)
    dist = site / "cem_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: cem-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[planboot.plugins]\ncem = cem_plugin:register\n")
    task = _task_file(tmp_path, "\n[cem]\nelite_fraction = 0.5\n")
    task.write_text(task.read_text().replace("[search]\n", '[search]\nalgorithm = "cem"\n'))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "out"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "planboot.cli",
            "run",
            str(task),
            "--init",
            "planner",
            "--out",
            str(out),
            "--seeds",
            "1",
            "--iterations",
            "1",
            "--rollouts",
            "2",
            "--workers",
            "1",
        ],
        capture_output=True,
        text=True,
        env=env,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert "planner → LWR → CEM" in proc.stdout
    assert [r["iteration"] for r in RunStore(out).rows()] == [0, 1]
    # without the plugin on the path, the same task file is refused in one line naming the key
    bare = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run(
        [sys.executable, "-m", "planboot.cli", "run", str(task), "--out", str(tmp_path / "x")],
        capture_output=True,
        text=True,
        env=bare,
        timeout=300,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "cem: unknown key" in proc.stderr
    assert "the [cem] table of a registered learner or search, and none is named 'cem'" in proc.stderr


def test_no_plugin_takes_a_table_of_the_task_files_own():
    """Every table (and key) of TaskSpec is refused as a learner's or search's name, [safety] among
    them: a plugin named "safety" would take the task's [safety] table, and the safety limits with it."""
    import dataclasses

    from planboot.tasks.spec import TaskSpec

    @dataclasses.dataclass(frozen=True)
    class Limits:
        margin: float = 100.0

    for name in [f.name for f in dataclasses.fields(TaskSpec)]:
        for register in (
            lambda name=name: planboot.register_learner(name, object, settings=Limits),
            lambda name=name: planboot.register_search(name, lambda *a: None, settings=Limits),
        ):
            with pytest.raises(ConfigError) as err:
                register()
            assert str(err.value).count("\n") == 0 and "the task file's tables" in str(err.value), name
            assert name not in registry.POLICIES or name in registry.BUILTIN_POLICIES
            assert name not in registry.SEARCHES or name == registry.DEFAULT_SEARCH
    # registered before the task spec was imported (a fresh process): refused when a task is loaded
    code = textwrap.dedent("""
        import dataclasses, planboot, sys
        assert "planboot.tasks.spec" not in sys.modules
        @dataclasses.dataclass(frozen=True)
        class Limits:
            margin: float = 100.0
        planboot.register_search("safety", lambda *a: None, settings=Limits)
        try:
            planboot.load_task("drawer")
        except planboot.ConfigError as e:
            print(e)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("search name: got 'safety'; expected a name other than the built-in ones")
    assert proc.stdout.count("\n") == 1 and "the task file's tables" in proc.stdout


def test_registering_checks_what_it_is_given():
    with pytest.raises(ConfigError, match="learner name"):
        planboot.register_learner("dmp", object)  # a built-in one
    with pytest.raises(ConfigError, match="learner name"):
        planboot.register_learner("robot", object)  # a task file's own table
    with pytest.raises(ConfigError, match="frozen dataclass"):
        planboot.register_search("mine", lambda *a: None, settings=dict)
    from planboot.experiments.learners import make_learner

    class Half:  # no update, no checkpoints
        rollouts_per_update = 1

        def __init__(self, task, env):
            pass

    planboot.register_learner("half", Half)
    try:
        spec = planboot.load_task({**planboot.load_task("drawer").to_dict(), "policy": "half"})
        with pytest.raises(ConfigError, match=r"missing: init_policy, evaluate, update, state_dict, load_state_dict"):
            make_learner(spec, None, "planner")
    finally:
        registry.unregister("half")

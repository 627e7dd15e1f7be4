"""The run directory: config check on resume, crash-safe CSV rows, npz checkpoints, the summary."""

from __future__ import annotations

import json
import math
import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest

from planboot.errors import RunDirectoryError
from planboot.experiments.stats import summarise
from planboot.experiments.store import COLUMNS, RunStore, format_row

HEADER = "task,init,seed,iteration,episodes,return,normalized_return,success,object_final,left_tee\n"


def _config(**experiment):
    exp = {"task": "drawer", "inits": ["demo", "random"], "seeds": 3, "iterations": 30}
    exp.update(experiment)
    return {"experiment": exp, "versions": {"planboot": "0.1.0", "numpy": np.__version__}}


def _row(i: int, init: str = "demo", seed: int = 0, task: str = "drawer") -> dict:
    return {
        "task": task,
        "init": init,
        "seed": seed,
        "iteration": i,
        "episodes": 10 * (i + 1),
        "return": -1000.0 + i / 3,
        "normalized_return": i / 7,
        "success": i % 2 == 0,
        "object_final": 0.25 * i / 200,
        "left_tee": (i % 3 == 0) if task == "tball" else None,
    }


# ------------------------------------------------------------------ init


def test_init_creates_config_and_header(tmp_path):
    root = tmp_path / "runs" / "a"
    store = RunStore(root)
    cfg = _config()
    assert store.init(cfg) is False
    assert json.loads((root / "config.json").read_text()) == cfg
    assert store.config() == cfg
    assert (root / "results.csv").read_text() == HEADER
    assert HEADER == ",".join(COLUMNS) + "\n"
    assert store.rows() == []
    assert sorted(p.name for p in root.iterdir()) == ["config.json", "results.csv"]  # no temp files left


def test_second_init_same_config_resumes(tmp_path):
    store = RunStore(tmp_path)
    cfg = _config()
    store.init(cfg)
    store.append(_row(0))
    assert RunStore(tmp_path).init(_config()) is True
    assert len(store.rows()) == 1  # resuming keeps the results
    assert store.config() == cfg


def test_resume_ignores_versions_but_not_experiment(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    newer = _config()
    newer["versions"]["planboot"] = "0.2.0"
    assert store.init(newer) is True


def test_a_run_directory_of_the_old_search_layout_resumes(tmp_path):
    """config.json written before [search] was split into budgets and [pi2cma] holds the same
    experiment: it resumes (rows kept), and config.json is rewritten in today's layout; a real
    difference is still refused."""
    from planboot.tasks.spec import load_task

    now = load_task("drawer").to_dict()
    old = {k: v for k, v in now.items() if k != "pi2cma"}
    old["search"] = {"iterations": 30, "rollouts": 10, **now["pi2cma"]}
    (tmp_path / "config.json").write_text(json.dumps(_config(task=old)))
    (tmp_path / "results.csv").write_text(HEADER + format_row(_row(0)))
    store = RunStore(tmp_path)
    assert store.init(_config(task=now)) is True
    assert len(store.rows()) == 1
    assert store.config()["experiment"]["task"]["pi2cma"] == now["pi2cma"]
    assert store.config()["experiment"]["task"]["search"] == {"iterations": 30, "rollouts": 10, "algorithm": ""}
    changed = {**now, "pi2cma": {**now["pi2cma"], "eliteness": 3.0}}
    with pytest.raises(RunDirectoryError, match="pi2cma.eliteness"):
        RunStore(tmp_path).init(_config(task=changed))


def test_a_run_directory_from_before_the_safety_table_resumes(tmp_path):
    """config.json written before [safety] (0.3) has no "safety" in its task: it resumes, its rows
    kept, and is rewritten with the table's defaults. The filled-in defaults are compared as JSON
    (their tuples as lists): a tuple against the stored list once refused the resume with
    'stored [], requested []'."""
    from planboot.tasks.spec import load_task

    now = load_task("drawer").to_dict()
    old = {k: v for k, v in now.items() if k != "safety"}
    (tmp_path / "config.json").write_text(json.dumps(_config(task=old)))
    (tmp_path / "results.csv").write_text(HEADER + format_row(_row(0)) + format_row(_row(1)))
    store = RunStore(tmp_path)
    assert store.init(_config(task=now)) is True
    assert len(store.rows()) == 2
    stored = json.loads((tmp_path / "config.json").read_text())["experiment"]["task"]
    assert stored["safety"] == json.loads(json.dumps(now["safety"]))
    assert stored["safety"]["acceleration_limits"] == [] and stored["safety"]["margin"] == 2
    assert RunStore(tmp_path).init(_config(task=now)) is True  # and again, from the rewritten file
    changed = {**now, "safety": {**now["safety"], "margin": 3.0}}
    with pytest.raises(RunDirectoryError, match="safety.margin"):
        RunStore(tmp_path).init(_config(task=changed))


def test_a_built_in_tasks_run_directory_resumes_from_another_checkout(tmp_path):
    """A run directory of a built-in task, stored by planboot installed elsewhere (a committed run,
    cloned to another path), resumes here: its task path is this installation's file. A task file of
    the user's own at another path is still another experiment."""
    from planboot.tasks.spec import load_task

    now = load_task("drawer").to_dict()
    there = {**now, "path": "/somewhere/else/src/planboot/tasks/drawer.toml"}
    (tmp_path / "config.json").write_text(json.dumps(_config(task=there)))
    (tmp_path / "results.csv").write_text(HEADER + format_row(_row(0)))
    assert RunStore(tmp_path).init(_config(task=now)) is True
    assert json.loads((tmp_path / "config.json").read_text())["experiment"]["task"]["path"] == now["path"]
    own = tmp_path / "own"
    (own / "config.json").parent.mkdir()
    (own / "config.json").write_text(json.dumps(_config(task={**now, "path": "/somewhere/else/my_drawer.toml"})))
    with pytest.raises(RunDirectoryError, match="task.path"):
        RunStore(own).init(_config(task=now))


@pytest.mark.parametrize("change", [{"seeds": 4}, {"inits": ["demo"]}, {"task": "door"}, {"extra": None}])
def test_init_different_config_raises(tmp_path, change):
    store = RunStore(tmp_path)
    cfg = _config()
    store.init(cfg)
    with pytest.raises(RunDirectoryError) as err:
        RunStore(tmp_path).init(_config(**change))
    assert str(tmp_path) in str(err.value)
    assert "different configuration" in str(err.value)
    assert store.config() == cfg  # untouched


def test_init_compares_after_json_round_trip(tmp_path):
    # tuples, numpy arrays and scalars, paths: stored as JSON, compared as JSON
    cfg = _config(seeds=(0, 1, 2), weights=np.array([0.5, 1.5]), n=np.int64(3), out=Path("/x/y"))
    store = RunStore(tmp_path)
    assert store.init(cfg) is False
    stored = store.config()["experiment"]
    assert stored["seeds"] == [0, 1, 2] and stored["weights"] == [0.5, 1.5]
    assert stored["n"] == 3 and stored["out"] == "/x/y"
    assert store.init(_config(seeds=(0, 1, 2), weights=np.array([0.5, 1.5]), n=np.int64(3), out=Path("/x/y"))) is True
    with pytest.raises(RunDirectoryError):
        store.init(_config(seeds=(0, 1, 2), weights=np.array([0.5, 1.25]), n=np.int64(3), out=Path("/x/y")))


# ------------------------------------------------------------------ rows


def test_append_rows_round_trip_with_types(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    rows = [_row(i) for i in range(5)]
    rows.append(
        {
            "task": "drawer",
            "init": 'a,b "q"',
            "seed": np.int64(7),
            "iteration": 0,
            "episodes": 1,
            "return": np.float32(0.1),
            "normalized_return": float("nan"),
            "success": np.bool_(True),
            "object_final": float("-inf"),
            "left_tee": np.bool_(True),
        }
    )
    rows += [_row(i, task="tball") for i in range(3)]
    for r in rows:
        store.append(r)
    got = store.rows()
    assert len(got) == 9
    for r, g in zip(rows[:5] + rows[6:], got[:5] + got[6:]):
        assert g == r  # exact: floats are written with repr
    for g in got:
        assert set(g) == set(COLUMNS)
        assert all(isinstance(g[k], int) for k in ("seed", "iteration", "episodes"))
        assert all(isinstance(g[k], float) for k in ("return", "normalized_return", "object_final"))
        assert isinstance(g["success"], bool) and isinstance(g["task"], str)
    last = got[5]
    assert last["init"] == 'a,b "q"'
    assert last["seed"] == 7 and last["success"] is True
    assert last["return"] == float(np.float32(0.1))
    assert math.isnan(last["normalized_return"]) and last["object_final"] == -math.inf
    assert [g["success"] for g in got[:5]] == [True, False, True, False, True]
    # left_tee: blank for an articulated object (None), 0/1 for a free one
    assert [g["left_tee"] for g in got[:5]] == [None] * 5 and last["left_tee"] is True
    assert [g["left_tee"] for g in got[6:]] == [True, False, False]
    assert store.results.read_text().splitlines()[1].endswith(",")


def test_format_row():
    assert format_row(_row(3)) == "drawer,demo,0,3,40,-999.0,0.42857142857142855,0,0.00375,\n"
    assert format_row(_row(3, task="tball")) == "tball,demo,0,3,40,-999.0,0.42857142857142855,0,0.00375,1\n"


def test_completed_filters_and_sorts(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    for i in range(3):  # two runs' rows interleaved, as parallel workers append them
        store.append(_row(i, seed=1))
        store.append(_row(i, seed=0))
    store.append(_row(0, init="random", seed=1))
    got = store.completed("drawer", "demo", 1)
    assert [r["iteration"] for r in got] == [0, 1, 2]
    assert all(r["seed"] == 1 and r["init"] == "demo" for r in got)
    assert [r["iteration"] for r in store.completed("drawer", "random", 1)] == [0]
    assert store.completed("door", "demo", 1) == []


def test_truncated_last_line_is_ignored(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    store.append(_row(0))
    store.append(_row(1))
    with open(store.results, "a") as f:
        f.write(format_row(_row(2))[:-12])  # power cut mid-write: no newline
    got = store.rows()
    assert [r["iteration"] for r in got] == [0, 1]


def test_row_appended_after_truncated_line_survives(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    store.append(_row(0))
    with open(store.results, "a") as f:
        f.write(format_row(_row(1))[:-12])
    RunStore(tmp_path).init(_config())  # resume
    store.append(_row(1))
    assert [r["iteration"] for r in store.rows()] == [0, 1]


def test_rows_of_missing_file(tmp_path):
    assert RunStore(tmp_path / "nothing").rows() == []


def _append_worker(root: str, init: str, n: int, barrier) -> None:
    store = RunStore(root)
    barrier.wait()
    for i in range(n):
        store.append(_row(i, init=init))


def test_concurrent_appends_from_two_processes(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    ctx = mp.get_context("fork")
    barrier = ctx.Barrier(2)
    procs = [ctx.Process(target=_append_worker, args=(str(tmp_path), f"w{k}", 200, barrier)) for k in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=60)
    assert [p.exitcode for p in procs] == [0, 0]
    lines = store.results.read_text().splitlines(keepends=True)
    assert len(lines) == 401 and lines[0] == HEADER
    assert all(line.endswith("\n") and line.count(",") == len(COLUMNS) - 1 for line in lines)
    rows = store.rows()
    assert len(rows) == 400
    for k in range(2):
        mine = [r for r in rows if r["init"] == f"w{k}"]
        assert mine == [_row(i, init=f"w{k}") for i in range(200)]  # intact and in each writer's order


# ------------------------------------------------------------------ checkpoints


def test_checkpoint_round_trip_exact(tmp_path):
    store = RunStore(tmp_path)
    rng = np.random.default_rng(0)
    arrays = {
        "mean": rng.normal(size=(5, 3)),
        "cov": np.array([[1e-300, -0.0], [np.nan, np.inf]]),
        "iteration": np.int64(7),
        "mask": np.array([True, False, True]),
        "name": np.array("demo"),
        "f32": rng.normal(size=4).astype(np.float32),
        "empty": np.zeros((0, 4)),
        "from_list": [1.5, 2.5],
    }
    store.save_checkpoint("demo", 2, 7, arrays)
    path = tmp_path / "checkpoints" / "demo_seed2" / "iter_0007.npz"
    assert store.checkpoint_path("demo", 2, 7) == path and path.is_file()
    assert [p.name for p in path.parent.iterdir()] == ["iter_0007.npz"]  # no temp file left
    got = store.load_checkpoint("demo", 2, 7)
    assert set(got) == set(arrays)
    for k, v in arrays.items():
        v = np.asarray(v)
        assert got[k].dtype == v.dtype and got[k].shape == v.shape, k
        assert got[k].tobytes() == v.tobytes(), k  # bit for bit (NaN, -0.0, denormals)
    assert got["name"] == "demo" and got["iteration"] == 7


def test_checkpoint_overwrite_and_missing(tmp_path):
    store = RunStore(tmp_path)
    assert store.load_checkpoint("demo", 0, 1) is None
    store.save_checkpoint("demo", 0, 1, {"x": np.arange(3)})
    store.save_checkpoint("demo", 0, 1, {"y": np.ones(2)})
    got = store.load_checkpoint("demo", 0, 1)
    assert list(got) == ["y"]
    np.testing.assert_array_equal(got["y"], [1.0, 1.0])
    assert store.load_checkpoint("demo", 1, 1) is None


def test_a_run_restarts_when_its_last_rows_checkpoint_is_missing(tmp_path):
    """The one rule for recomputing a run from its start, which the runner and the reproduction's
    estimate share: rows stored, the checkpoint of the last one missing (an older one does not help:
    the run cannot go on from there without repeating stored rows)."""
    store = RunStore(tmp_path)
    assert not store.restarts("demo", 0, None)  # no rows: a fresh start, not a restart
    assert store.restarts("demo", 0, 3)  # rows copied without checkpoints/
    store.save_checkpoint("demo", 0, 2, {"x": np.arange(3)})
    assert store.restarts("demo", 0, 3)  # only an older checkpoint
    store.save_checkpoint("demo", 0, 3, {"x": np.arange(3)})
    assert not store.restarts("demo", 0, 3)  # goes on from iteration 3
    assert store.restarts("demo", 1, 3)  # another seed's checkpoint is not this one's


def test_added_arms_extend_the_run_directory(tmp_path):
    # the same experiment with more arms: accepted, config.json updated, the stored rows kept
    store = RunStore(tmp_path)
    store.init(_config())
    store.append(_row(0))
    more = _config(inits=["demo", "random", "ppo"], arm_seeds={"ppo": [0, 1]}, sb3={"ppo": {"n_steps": 2100}})
    assert RunStore(tmp_path).init(more) is True
    assert json.loads((tmp_path / "config.json").read_text())["experiment"]["inits"] == ["demo", "random", "ppo"]
    assert len(store.rows()) == 1
    # ... but a stored arm's settings, its seeds, or anything else may not change
    for bad in (
        _config(inits=["demo", "random", "ppo"], arm_seeds={"ppo": [0]}, sb3={"ppo": {"n_steps": 2100}}),
        _config(inits=["demo", "random", "ppo"], arm_seeds={"ppo": [0, 1]}, sb3={"ppo": {"n_steps": 64}}),
        _config(
            inits=["demo", "random", "ppo", "sac"],
            arm_seeds={"ppo": [0, 1], "random": [0]},
            sb3={"ppo": {"n_steps": 2100}},
        ),
        _config(
            inits=["demo", "random", "ppo", "sac"],
            iterations=31,
            arm_seeds={"ppo": [0, 1]},
            sb3={"ppo": {"n_steps": 2100}},
        ),
        _config(inits=["demo"], arm_seeds={"ppo": [0, 1]}, sb3={"ppo": {"n_steps": 2100}}),
    ):
        with pytest.raises(RunDirectoryError, match="different configuration"):
            RunStore(tmp_path).init(bad)
    assert json.loads((tmp_path / "config.json").read_text())["experiment"] == json.loads(
        json.dumps(more["experiment"])
    )


def test_keep_last_checkpoint_only(tmp_path):
    # config.json's "checkpoints": "last" keeps each (init, seed)'s newest checkpoint, and its row
    store = RunStore(tmp_path)
    store.init({**_config(), "checkpoints": "last"})
    for i in range(4):
        store.save_checkpoint("demo", 0, i, {"x": np.full(2, i)}, row=_row(i))
    store.save_checkpoint("random", 1, 0, {"x": np.zeros(1)})
    assert sorted(p.name for p in (tmp_path / "checkpoints" / "demo_seed0").iterdir()) == ["iter_0003.npz"]
    assert store.load_checkpoint("demo", 0, 2) is None
    np.testing.assert_array_equal(store.load_checkpoint("demo", 0, 3)["x"], [3, 3])
    assert store.load_checkpoint("random", 1, 0) is not None  # other runs untouched
    assert store.restore_row("demo", 0, 3)  # the row it carries, as written
    assert store.results.read_text() == HEADER + format_row(_row(3))
    # the default, and a directory that says nothing (written before the choice): every one kept
    other = RunStore(tmp_path / "b")
    other.init(_config())
    for i in range(3):
        other.save_checkpoint("demo", 0, i, {"x": np.zeros(1)})
    assert len(list((tmp_path / "b" / "checkpoints" / "demo_seed0").iterdir())) == 3
    # a later command's choice replaces the directory's (it is not part of the experiment)
    assert RunStore(tmp_path / "b").init({**_config(), "checkpoints": "last"}) is True
    assert json.loads((tmp_path / "b" / "config.json").read_text())["checkpoints"] == "last"
    assert RunStore(tmp_path / "b").keep == "last"


def test_pickled_checkpoint_is_refused(tmp_path):
    # a checkpoint holding a pickle (object array) is never unpickled
    store = RunStore(tmp_path)
    path = store.checkpoint_path("demo", 0, 3)
    path.parent.mkdir(parents=True)
    with open(path, "wb") as f:
        np.savez(f, ok=np.arange(3), bad=np.array([{"a": 1}, None], dtype=object))
    from planboot.errors import RunDirectoryError

    with pytest.raises(RunDirectoryError, match="allow_pickle"):  # named, in one line, never unpickled
        store.load_checkpoint("demo", 0, 3)


def test_ragged_checkpoint_is_refused_at_save(tmp_path):
    store = RunStore(tmp_path)
    with pytest.raises(ValueError):
        store.save_checkpoint("demo", 0, 4, {"w": [1.0, [2.0, 3.0]]})
    assert not store.checkpoint_path("demo", 0, 4).exists()


def test_object_array_checkpoint_is_refused_at_save(tmp_path):
    store = RunStore(tmp_path)
    try:
        with pytest.raises(ValueError):
            store.save_checkpoint("demo", 0, 5, {"bad": np.array([{"a": 1}, None], dtype=object)})
    finally:
        saved = store.checkpoint_path("demo", 0, 5).exists()
    assert not saved


# ------------------------------------------------------------------ summary


def _summary_rows():
    rows = []
    final = {0: 0.5, 1: 0.7, 2: 0.9}
    first = {0: 0.1, 1: 0.2, 2: 0.6}
    for seed in range(3):
        for it in range(3):
            r = _row(it, seed=seed)
            r["normalized_return"] = first[seed] if it == 0 else (final[seed] if it == 2 else -5.0)
            rows.append(r)
    rows.append(dict(_row(0, init="random", seed=0), normalized_return=-0.4))
    rows.append(dict(_row(2, init="random", seed=0), normalized_return=0.3))
    return rows


def test_summarise_mean_and_standard_error():
    s = summarise(_summary_rows())
    assert sorted(s) == ["drawer/demo", "drawer/random"]
    d = s["drawer/demo"]
    assert (d["task"], d["init"], d["seeds"], d["final_iteration"], d["n_final"]) == ("drawer", "demo", 3, 2, 3)
    assert d["iteration0_mean"] == pytest.approx(0.3, abs=1e-12)
    assert d["iteration0_se"] == pytest.approx(math.sqrt(0.07 / 3), abs=1e-12)  # sample sd sqrt(0.14/2)
    assert d["final_mean"] == pytest.approx(0.7, abs=1e-12)
    assert d["final_se"] == pytest.approx(0.2 / math.sqrt(3), abs=1e-12)
    r = s["drawer/random"]
    assert (r["seeds"], r["n_final"], r["final_iteration"]) == (1, 1, 2)
    assert r["iteration0_mean"] == -0.4 and r["final_mean"] == 0.3
    assert r["iteration0_se"] == 0.0 and r["final_se"] == 0.0  # one seed: no spread


def test_summarise_with_explicit_final_iteration():
    rows = [r for r in _summary_rows() if not (r["seed"] == 2 and r["iteration"] == 2)]  # seed 2 unfinished
    d = summarise(rows)["drawer/demo"]
    assert d["n_final"] == 2 and d["seeds"] == 3
    assert d["final_mean"] == pytest.approx(0.6, abs=1e-12)
    assert d["final_se"] == pytest.approx(math.sqrt(0.02) / math.sqrt(2), abs=1e-12)
    d1 = summarise(rows, iteration_final=1)["drawer/demo"]
    assert d1["final_iteration"] == 1 and d1["n_final"] == 3
    assert d1["final_mean"] == pytest.approx(-5.0, abs=1e-12) and d1["final_se"] == pytest.approx(0.0, abs=1e-12)
    d9 = summarise(rows, iteration_final=9)["drawer/demo"]
    assert d9["n_final"] == 0 and math.isnan(d9["final_mean"]) and d9["final_se"] == 0.0


def test_summarise_does_not_depend_on_the_order_of_the_rows():
    # workers append rows in any order; sums over seeds in that order differ in the last bit
    rows = [
        dict(_row(i, seed=s), normalized_return=v * i / 2) for s, v in enumerate([0.9, 0.85, 0.95, 0.7]) for i in (0, 2)
    ]
    forward, backward = summarise(rows), summarise(rows[::-1])
    assert forward == backward and forward["drawer/demo"]["final_mean"] == np.mean([0.9, 0.85, 0.95, 0.7])


def test_summarise_round_trips_through_store(tmp_path):
    store = RunStore(tmp_path)
    store.init(_config())
    rows = _summary_rows()
    rows.insert(-1, dict(_row(1, init="random", seed=0), normalized_return=0.1))  # a store's runs have every row
    for r in rows:
        store.append(r)
    assert summarise(store.rows()) == summarise(rows)


def test_summarise_reports_the_final_object_success_rate_and_method():
    rows = _summary_rows()
    for r in rows:
        if r["init"] == "demo" and r["iteration"] == 2:
            r["object_final"] = {0: 0.1, 1: 0.2, 2: 0.6}[r["seed"]]
            r["success"] = r["seed"] != 2
    s = summarise(rows, methods={"demo": "demo → PI²-CMA"})
    d = s["drawer/demo"]
    assert d["final_object_mean"] == pytest.approx(0.3, abs=1e-12)
    assert d["final_success_rate"] == pytest.approx(2 / 3, abs=1e-12)
    assert d["method"] == "demo → PI²-CMA"
    assert s["drawer/random"]["method"] == "random"  # no label given: the init itself
    assert d["iteration0_object_mean"] == pytest.approx(0.0, abs=1e-12)
    assert d["iteration0_left_tee_rate"] is None and d["final_left_tee_rate"] is None


def test_summarise_reports_left_tee_rates_and_iteration0_object_of_a_free_object():
    rows = []
    for seed, (d0, d_end, left0) in enumerate([(0.2, 1.0, True), (0.3, 1.4, True), (0.0, 0.9, False)]):
        for it, (d, left) in enumerate([(d0, left0), (0.5, True), (d_end, True)]):
            rows.append({**_row(it, init="planner", seed=seed, task="tball"), "object_final": d, "left_tee": left})
    s = summarise(rows)["tball/planner"]
    assert s["iteration0_object_mean"] == pytest.approx(0.5 / 3, abs=1e-12)
    assert s["final_object_mean"] == pytest.approx(1.1, abs=1e-12)
    assert s["iteration0_left_tee_rate"] == pytest.approx(2 / 3, abs=1e-12)
    assert s["final_left_tee_rate"] == 1.0


def test_update_records_keep_scalars_drop_arrays_and_count_a_redone_update_once(tmp_path):
    store = RunStore(tmp_path)
    stats = {
        "kl": np.float64(0.024),
        "skipped": np.bool_(False),
        "n": np.int64(3),
        "gx": float("nan"),
        "weights": np.ones(10),
        "sigma": {"goal": 0.1, "tau": np.float32(0.5)},
        "reason": None,
    }
    store.append_update("planner", 0, 0, stats)
    store.append_update("planner", 0, 1, dict(stats, kl=0.03))
    store.append_update("planner", 0, 1, dict(stats, kl=0.03))  # redone on resume
    with open(store.updates_path("planner", 0), "a") as f:
        f.write('{"iteration": 2, "kl"')  # torn last line
    ups = store.updates("planner", 0)
    assert [u["iteration"] for u in ups] == [0, 1]
    assert ups[0] == {
        "iteration": 0,
        "kl": 0.024,
        "skipped": False,
        "n": 3,
        "gx": None,
        "sigma": {"goal": 0.1, "tau": 0.5},
        "reason": None,
    }
    assert ups[1]["kl"] == 0.03
    assert store.updates("random", 0) == []


def test_a_damaged_checkpoint_is_named_in_one_line(tmp_path):
    from planboot.errors import RunDirectoryError

    store = RunStore(tmp_path)
    store.save_checkpoint("planner", 0, 3, {"mean": np.arange(4.0)})
    path = store.checkpoint_path("planner", 0, 3)
    path.write_bytes(path.read_bytes()[:40])  # damaged after it was written
    with pytest.raises(RunDirectoryError) as err:
        store.load_checkpoint("planner", 0, 3)
    msg = str(err.value)
    assert "\n" not in msg and "is damaged" in msg and str(path) in msg
    assert store.restore_row("planner", 0, 3) is False  # nothing restored from it either


# ------------------------------------------------------------------ damaged rows


def _run_config(**experiment) -> dict:
    """A config.json as a run writes it: the task by name, the arms, their seeds, the iterations."""
    exp = {"task": {"name": "drawer"}, "inits": ["planner", "random"], "seeds": [0, 1], "iterations": 5}
    exp.update(experiment)
    return {"experiment": exp, "versions": {"planboot": "0.1.0"}, "checkpoints": "all"}


def _written_run(root: Path, iterations: int = 3) -> RunStore:
    """A run directory as the runner leaves it: per iteration, the checkpoint (carrying its row), then
    the row; the two runs' rows interleaved."""
    store = RunStore(root)
    store.init(_run_config())
    for i in range(iterations):
        for init in ("planner", "random"):
            row = _row(i, init=init)
            store.save_checkpoint(init, 0, i, {"mean": np.full(3, float(i))}, row=row)
            store.append(row)
    return store


def _replace_line(path: Path, number: int, text: str) -> bytes:
    lines = path.read_text().splitlines(keepends=True)
    lines[number - 1] = text
    path.write_text("".join(lines))
    return path.read_bytes()


@pytest.mark.parametrize(
    "line, why",
    [
        ("%%garbage%%\n", "1 fields, expected 10"),
        ("drawer,planner,0,1,20,-999.6666666666666\n", "6 fields, expected 10"),
        ("drawer,planner,0,1,20,-1.0x,0.5,0,0.1,\n", "return '-1.0x' is not a number"),
        ("drawer,planner,0,-1,20,-1.0,0.5,0,0.1,\n", "iteration '-1' is not a whole number >= 0"),
        ("drawer,planner,0,1,0,-1.0,0.5,0,0.1,\n", "episodes 0, expected >= 1"),
        ("drawer,planner,0,1,20,-1.0,0.5,2,0.1,\n", "success '2' is not 0 or 1"),
        ("drawer,planner,0,1,20,-1.0,0.5,0,0.1,x\n", "left_tee 'x' is not blank, 0 or 1"),
        ("door,planner,0,1,20,-1.0,0.5,0,0.1,\n", "task 'door', but the run directory holds 'drawer'"),
        ("drawer,ppo,0,1,20,-1.0,0.5,0,0.1,\n", "init 'ppo' is none of the run's planner, random"),
        ("drawer,planner,7,1,20,-1.0,0.5,0,0.1,\n", "seed 7 is not one of the planner arm's seeds"),
        ("drawer,planner,0,9,20,-1.0,0.5,0,0.1,\n", "iteration 9 beyond the run's 5"),
        (
            "drawer,planner,0,0,1,-1000.0,0.0,1,0.0,\n",
            "iteration 0 of drawer/planner/seed 0 after its iteration 0 on line 2",
        ),
        ('drawer,"planner,0\n', "not a CSV line"),
    ],
)
def test_a_malformed_middle_line_is_refused_naming_the_file_and_line(tmp_path, line, why):
    store = _written_run(tmp_path)
    damaged = _replace_line(store.results, 4, line)  # planner's iteration 1, between intact rows
    with pytest.raises(RunDirectoryError) as err:
        store.rows()
    msg = str(err.value)
    assert msg.startswith(f"{store.results}: line 4 is malformed ({why}")
    assert "\n" not in msg
    # its checkpoint carries the row: a resume restores it, and the line says so
    assert msg.endswith("; rerun the command that wrote this run directory: it restores the row from its checkpoint")
    assert store.results.read_bytes() == damaged  # a reader changes nothing


def test_a_missing_middle_row_is_refused_at_the_row_after_it(tmp_path):
    store = _written_run(tmp_path)
    lines = store.results.read_text().splitlines(keepends=True)
    store.results.write_text("".join(lines[:3] + lines[4:]))  # planner's iteration 1 gone
    with pytest.raises(RunDirectoryError) as err:
        store.rows()
    assert str(err.value) == (
        f"{store.results}: line 5 is malformed (iteration 2 of drawer/planner/seed 0 follows its iteration 0 on "
        "line 2: a row is missing); restore it from a backup or delete the run directory's rows of "
        "drawer/planner/seed 0"
    )


def test_resume_restores_malformed_lines_in_place_from_their_checkpoints(tmp_path):
    store = _written_run(tmp_path)
    original = store.results.read_bytes()
    _replace_line(store.results, 3, "%%garbage%%\n")  # random's iteration 0
    _replace_line(store.results, 6, "drawer,planner,0,2,30,-99x\n")  # planner's iteration 2
    with open(store.results, "a") as f:
        f.write(format_row(_row(3))[:-7])  # and a torn last line: cut off, as before
    assert RunStore(tmp_path).init(_run_config()) is True
    assert store.results.read_bytes() == original
    assert [(r["init"], r["iteration"]) for r in store.rows()] == [
        (i, k) for k in range(3) for i in ("planner", "random")
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoints", "config.json", "results.csv"]  # no temp file


def test_a_lost_row_is_matched_before_a_newer_checkpoint_than_the_last_row(tmp_path):
    # random is a row ahead; planner's iteration 2 was checkpointed but its row not yet appended (killed)
    store = RunStore(tmp_path)
    store.init(_run_config())
    for init, i in [("planner", 0), ("random", 0), ("planner", 1), ("random", 1), ("random", 2), ("planner", 2)]:
        store.save_checkpoint(init, 0, i, {"mean": np.zeros(1)}, row=_row(i, init=init))
        if (init, i) != ("planner", 2):
            store.append(_row(i, init=init))
    original = store.results.read_bytes()
    _replace_line(store.results, 5, "%%garbage%%\n")  # random's iteration 1 (planner's 2 would fit there too)
    assert store.init(_run_config()) is True
    assert store.results.read_bytes() == original
    assert store.restore_row("planner", 0, 2)  # what the run does when it resumes
    assert store.results.read_bytes() == original + format_row(_row(2, init="planner")).encode()


def test_resume_refuses_a_malformed_line_that_no_checkpoint_restores(tmp_path):
    store = _written_run(tmp_path)
    damaged = _replace_line(store.results, 4, "drawer,planner,0,1,20,oops\n")
    store.checkpoint_path("planner", 0, 1).unlink()
    with pytest.raises(RunDirectoryError) as err:
        RunStore(tmp_path).init(_run_config())
    assert str(err.value) == (
        f"{store.results}: line 4 is malformed (6 fields, expected 10); restore it from a backup or delete the "
        "run directory's rows of drawer/planner/seed 0"
    )
    assert store.results.read_bytes() == damaged
    with pytest.raises(RunDirectoryError, match="line 4 is malformed .*; restore it from a backup"):
        store.rows()  # the reader says the same: no checkpoint to restore it from


def test_with_only_the_newest_checkpoints_only_the_newest_rows_are_restored(tmp_path):
    store = RunStore(tmp_path)
    store.init({**_run_config(), "checkpoints": "last"})
    for i in range(3):
        row = _row(i, init="planner")
        store.save_checkpoint("planner", 0, i, {"mean": np.zeros(1)}, row=row)
        store.append(row)
    original = store.results.read_bytes()
    _replace_line(store.results, 4, "%%garbage%%\n")  # the newest row: its checkpoint is kept
    assert store.init({**_run_config(), "checkpoints": "last"}) is True
    assert store.results.read_bytes() == original
    damaged = _replace_line(store.results, 3, "%%garbage%%\n")  # an older row: its checkpoint is gone
    with pytest.raises(
        RunDirectoryError,
        match=r"line 3 is malformed \(1 fields, expected 10\); restore it from a "
        r"backup or delete the run directory's rows of the run it belonged to",
    ):
        store.init({**_run_config(), "checkpoints": "last"})
    assert store.results.read_bytes() == damaged


def test_a_damaged_row_is_restored_on_resume_or_refused_and_plot_refuses_it(tmp_path):
    """The command line: a rerun restores a garbage middle row byte for byte from its checkpoint;
    without the checkpoint it refuses (one line, status 2, results.csv untouched), as plot does."""
    import subprocess
    import sys

    out = tmp_path / "run"
    args = [
        "run",
        "drawer",
        "--init",
        "planner,random",
        "--seeds",
        "1",
        "--iterations",
        "2",
        "--rollouts",
        "2",
        "--workers",
        "1",
        "--checkpoints",
        "all",
        "--out",
        str(out),
    ]

    def cli(*a):
        return subprocess.run(
            [sys.executable, "-m", "planboot.cli", *a], capture_output=True, text=True, timeout=300, cwd=tmp_path
        )

    r = cli(*args)
    assert r.returncode == 0, r.stderr
    results = out / "results.csv"
    original = results.read_bytes()
    assert len(original.splitlines()) == 1 + 2 * 3
    line3 = results.read_text().splitlines()[2]  # a middle row
    init, seed, it = line3.split(",")[1], int(line3.split(",")[2]), int(line3.split(",")[3])
    _replace_line(results, 3, "%%garbage%%\n")
    p = cli("plot", str(out))
    assert p.returncode == 2 and p.stderr == (
        f"planboot: error: {results}: line 3 is malformed (1 fields, expected 10); rerun the command that wrote "
        "this run directory: it restores the row from its checkpoint\n"
    )
    r = cli(*args)
    assert r.returncode == 0, r.stderr
    assert results.read_bytes() == original  # restored in place, byte for byte
    damaged = _replace_line(results, 3, "%%garbage%%\n")
    RunStore(out).checkpoint_path(init, seed, it).unlink()
    r = cli(*args)
    line = (
        f"planboot: error: {results}: line 3 is malformed (1 fields, expected 10); restore it from a backup "
        "or delete the run directory's rows of the run it belonged to\n"
    )
    assert r.returncode == 2 and r.stderr == line and "Traceback" not in r.stderr
    assert results.read_bytes() == damaged
    curves = (out / "curves.png").read_bytes()
    p = cli("plot", str(out))
    assert p.returncode == 2 and p.stderr == line
    assert (out / "curves.png").read_bytes() == curves and results.read_bytes() == damaged

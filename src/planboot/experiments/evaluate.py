"""Each arm's final policy evaluated on scenes it never trained on: ``planboot evaluate RUN_DIR``.

A varied task's run (``tasks.variation``) learns one policy for every scene. This module evaluates
what each (init, seed) of a run directory ended with (the checkpoint of its last stored iteration,
restored exactly as ``planboot render`` does) in a list of evaluation contexts:

* drawn from the task's ranges with an evaluation seed (``--contexts N --seed S``:
  ``tasks.variation.evaluation_contexts``, keys that no training draw uses), or
* given explicitly (``--contexts FILE.json``: a list of objects with any of the ``[variation]``
  keys, ``tasks.variation.parse_context``), where a context outside the task's ranges is evaluated
  and flagged (``in_range`` false), not refused.

Each (init, seed) is one file ``evaluation/<key>/<init>_seed<seed>.json`` (written atomically as it
finishes, ``<key>`` a digest of the contexts), so an interrupted evaluation resumes where it
stopped and evaluates nothing twice (a file of an earlier iteration's policy, evaluated before the
run resumed, is evaluated again); ``evaluation.json`` (also atomic) holds the contexts, every
episode and the summary of the last evaluation, and :func:`format_evaluation` prints it.

The summary, per arm: the success rate (the fraction of the seeds' episodes that succeeded, and the
mean over seeds), the mean normalised return over seeds with a 95 % t interval, the object's final
value, the replan arm's planning seconds per episode, and each arm against ``planner`` by the rule
of every table (``stats.verdict``: Welch and Mann-Whitney on the per-seed success rates).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np

from planboot import suites
from planboot.errors import ConfigError, RunDirectoryError
from planboot.experiments.learners import make_learner
from planboot.experiments.rollouts import idle_return, normalized_return
from planboot.experiments.run_config import provenance
from planboot.experiments.stats import probability_of_improvement, significance_tests, verdict
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_json
from planboot.planning.demo import DemoSet
from planboot.tasks import variation
from planboot.tasks.spec import TaskSpec

REFERENCE = "planner"


def contexts_key(contexts: list[dict]) -> str:
    """A digest of the contexts (the evaluation's sub-directory): the same list, the same key."""
    return hashlib.sha256(json.dumps(contexts, sort_keys=True).encode()).hexdigest()[:12]


def read_contexts(path: str | Path, task: TaskSpec) -> list[dict]:
    """The contexts of a JSON file: a non-empty list of objects with any of the ``[variation]``
    keys (one-line :class:`~planboot.errors.ConfigError` for anything else)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
    except OSError as e:
        raise ConfigError("--contexts", str(p), f"a readable JSON file ({e.strerror})") from None
    except ValueError as e:
        raise ConfigError("--contexts", str(p), f"a JSON list of contexts (not JSON: {e})") from None
    if not isinstance(data, list) or not data:
        raise ConfigError("--contexts", str(p), "a non-empty JSON list of contexts (objects)")
    return [variation.parse_context(c, task, where=f"--contexts {p.name}[{i}]") for i, c in enumerate(data)]


def arm_episodes(run_dir: Path, task: TaskSpec, init: str, seed: int, contexts: list[dict]) -> list[dict]:
    """The final policy of (init, seed) in each context: one dict per episode."""
    from planboot.experiments.render import stored_episode  # the planner's modules: heavy

    st = stored_episode(run_dir, seed=seed, init=init)
    with suites.make_env(task) as env:
        learner = make_learner(task, env, init, st.settings)
        demos = DemoSet.load(st.demos_root) if st.demos_root is not None else None
        if init == "planner-fixed" and demos is not None:
            demos = demos.in_context(0)
        learner.init_policy(init, demos, seed)
        learner.load_state_dict(st.checkpoint)
        r_idle = idle_return(env)
        ev = learner.evaluate(contexts=contexts)
    planning = ev.planning_seconds or [None] * len(contexts)
    return [
        {
            "context": c,
            "in_range": variation.in_range(task.variation, c),
            "return": float(ev.returns[k]),
            "normalized_return": normalized_return(float(ev.returns[k]), r_idle),
            "success": bool(ev.success[k]),
            "object_final": float(ev.object_final[k]),
            "left_tee": ev.left_rest[k],
            "planning_seconds": planning[k],
            "iteration": st.iteration,
        }
        for k, c in enumerate(contexts)
    ]


def evaluate_run(run_dir: str | Path, contexts: list[dict], *, source: str, overrides=(), log=print) -> dict:
    """Evaluate every (init, seed) of ``run_dir`` that has a stored final policy on ``contexts``;
    write ``evaluation.json`` and return it. ``source`` says where the contexts came from (words).
    ``overrides`` (``--set variation.KEY=...``) only widen or narrow the ranges the contexts are
    flagged against."""
    run_dir = Path(run_dir)
    prov = provenance()  # the code that evaluates, as it is when the evaluation starts
    task = run_dir_task(run_dir, overrides)
    exp = json.loads((run_dir / "config.json").read_text())["experiment"]
    key = contexts_key(contexts)
    root = run_dir / "evaluation" / key
    arm_seeds = exp.get("arm_seeds") or {}
    arms = [(init, int(s)) for init in exp["inits"] for s in arm_seeds.get(init, exp["seeds"])]
    episodes: dict[str, dict[str, list[dict]]] = {}
    store = RunStore(run_dir)
    for init, seed in arms:
        path = root / f"{init}_seed{seed}.json"
        done = store.completed(task.name, init, seed)
        last = done[-1]["iteration"] if done else None
        stored = json.loads(path.read_text())["episodes"] if path.is_file() else None
        if stored and stored[0].get("iteration") == last:  # the arm's final policy, evaluated before
            # stored episodes, flagged against this evaluation's ranges (--set variation.* may differ)
            rows = [{**e, "in_range": variation.in_range(task.variation, e["context"])} for e in stored]
        else:
            log(f"evaluating {init} seed {seed} on {len(contexts)} scenes ...")
            try:
                rows = arm_episodes(run_dir, task, init, seed, contexts)
            except RunDirectoryError as e:  # an arm with no stored policy yet: skipped, said
                log(f"  {init} seed {seed}: skipped ({e})")
                continue
            atomic_write_json(path, {"init": init, "seed": seed, "contexts_key": key, "episodes": rows})
        episodes.setdefault(init, {})[str(seed)] = rows
    out = {
        "task": task.name,
        "contexts_source": source,
        "contexts": contexts,
        "contexts_key": key,
        "in_range": [variation.in_range(task.variation, c) for c in contexts],
        "episodes": episodes,
        "summary": summarise(episodes),
        "provenance": prov,
    }
    atomic_write_json(run_dir / "evaluation.json", out)
    return out


def final_evaluation(run_dir: str | Path, log=print, n: int | None = None) -> dict | None:
    """What ``planboot run`` does at the end of a varied task's run: every arm's final policy on the
    task's ``[variation] final_contexts`` scenes (or ``n``: ``planboot reproduce --contexts``), drawn
    with evaluation seed 0 (the first ``curve_contexts`` of them are the scenes of every row); None
    for a task of one scene."""
    exp = json.loads((Path(run_dir) / "config.json").read_text())["experiment"]
    task = run_task(exp)
    if not task.variation.varied:
        return None
    contexts = final_contexts(task, n)
    return evaluate_run(run_dir, contexts, source=f"the run's {len(contexts)} final scenes, evaluation seed 0", log=log)


def final_contexts(task: TaskSpec, n: int | None = None) -> list[dict]:
    """The scenes of :func:`final_evaluation`: ``n`` (default ``[variation] final_contexts``) drawn
    with evaluation seed 0."""
    return variation.evaluation_contexts(task.variation, task.variation.final_contexts if n is None else int(n), 0)


def run_dir_task(run_dir: str | Path, overrides=()) -> TaskSpec:
    """The task of run directory ``run_dir`` (its config.json), which must vary its scene."""
    cfg_path = Path(run_dir) / "config.json"
    try:
        exp = json.loads(cfg_path.read_text())["experiment"]
    except (OSError, ValueError, KeyError, TypeError):
        raise RunDirectoryError(
            f"dir: {str(run_dir)!r} has no readable config.json; expected a run directory planboot run wrote"
        ) from None
    task = run_task(exp, overrides)
    if not task.variation.varied:
        raise ConfigError("dir", str(run_dir), f"a run of a task with [variation] ({task.name} has one scene)")
    return task


def run_task(exp: dict, overrides=()) -> TaskSpec:
    """The run's task as config.json's experiment holds it, with ``--set variation.*`` overrides (only those)."""
    from planboot.tasks.spec import override_texts, task_from_dict

    texts = override_texts(overrides)
    for t in texts:
        if not t.split("=", 1)[0].strip().startswith("variation."):
            raise ConfigError(
                "--set", t, "variation.KEY=VALUE (evaluate changes only the ranges contexts are flagged against)"
            )
    return task_from_dict(exp["task"], texts)


def _t_interval(x: np.ndarray) -> list[float] | None:
    """The 95 % t interval of the mean of ``x`` (None for fewer than two values)."""
    if len(x) < 2:
        return None
    from scipy import stats as sps

    half = float(sps.t.ppf(0.975, len(x) - 1) * np.std(x, ddof=1) / np.sqrt(len(x)))
    m = float(np.mean(x))
    return [m - half, m + half]


def summarise(episodes: dict[str, dict[str, list[dict]]]) -> dict[str, dict]:
    """Per arm: seeds, episodes, success (overall and per seed), normalised return (mean over seeds,
    95 % t interval), the object's final value, planning seconds per episode, and against planner."""
    out: dict[str, dict] = {}
    per_seed_success: dict[str, np.ndarray] = {}
    for init, seeds in episodes.items():
        succ = np.array([np.mean([e["success"] for e in rows]) for rows in seeds.values()])
        ret = np.array([np.mean([e["normalized_return"] for e in rows]) for rows in seeds.values()])
        all_eps = [e for rows in seeds.values() for e in rows]
        plan = [e["planning_seconds"] for e in all_eps if e.get("planning_seconds") is not None]
        per_seed_success[init] = succ
        out[init] = {
            "seeds": len(seeds),
            "episodes": len(all_eps),
            "success": float(np.mean([e["success"] for e in all_eps])),
            "success_per_seed": {s: float(v) for s, v in zip(seeds, succ)},
            "normalized_return": float(np.mean(ret)),
            "normalized_return_ci": _t_interval(ret),
            "object_final": float(np.mean([e["object_final"] for e in all_eps])),
            "planning_seconds_per_episode": float(np.mean(plan)) if plan else None,
            "out_of_range_success": _rate([e for e in all_eps if not e["in_range"]]),
        }
    ref = per_seed_success.get(REFERENCE)
    for init, summary in out.items():
        if ref is None or init == REFERENCE:
            continue
        x, y = ref, per_seed_success[init]
        vs = {"a": REFERENCE, "b": init, "mean_a": float(np.mean(x)), "mean_b": float(np.mean(y))}
        with warnings.catch_warnings():  # seeds that all score alike: scipy's precision note, not a result
            warnings.simplefilter("ignore", RuntimeWarning)
            vs.update(significance_tests(x, y))
        poi = probability_of_improvement(x, y)
        vs["p_improvement"] = None if poi is None else poi[0]
        vs["p_improvement_ci"] = None if poi is None or poi[1] is None else [poi[1], poi[2]]
        summary["against_planner"] = {**vs, "verdict": verdict(vs)}
    return out


def _rate(eps: list[dict]) -> float | None:
    return float(np.mean([e["success"] for e in eps])) if eps else None


def format_evaluation(ev: dict, labels: dict[str, str] | None = None) -> str:
    """The printed table of an ``evaluation.json``."""
    labels = labels or {}
    n = len(ev["contexts"])
    out_of = n - sum(ev["in_range"])
    head = (
        f"{ev['task']}: final policies on {n} evaluation scenes ({ev['contexts_source']}"
        + (f"; {out_of} outside the task's ranges, flagged" if out_of else "")
        + ")"
    )
    w = max([len("method"), *(len(labels.get(i, i)) for i in ev["summary"])])
    rows = [
        f"{'method':{w}s} {'seeds':>5s} {'success':>8s} {'normalised return [95% CI]':>30s} {'object':>8s} "
        f"{'plan s/ep':>9s}  vs planner"
    ]
    for init, s in ev["summary"].items():
        ci = s["normalized_return_ci"]
        ret = f"{s['normalized_return']:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else " (one seed)")
        plan = "" if s["planning_seconds_per_episode"] is None else f"{s['planning_seconds_per_episode']:.2f}"
        vs = (s.get("against_planner") or {}).get("verdict", "")
        rows.append(
            f"{labels.get(init, init):{w}s} {s['seeds']:5d} {100 * s['success']:7.0f}% {ret:>30s} "
            f"{s['object_final']:8.3f} {plan:>9s}  {vs}"
        )
    return "\n".join([head, *rows])


__all__ = [
    "contexts_key",
    "evaluate_run",
    "final_contexts",
    "final_evaluation",
    "format_evaluation",
    "read_contexts",
    "summarise",
]

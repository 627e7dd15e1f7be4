"""Algorithm 1 of the paper, PPB (Planning for Policy Bootstrapping).

    D <- InitialMPDemos(C_R, f_R⁻¹, C_O, f_O, q_O*), N times    collect_demos (planning.demos)
    θ <- FitPolicy(D)                                          learner.init_policy
    for e in 0..E:
        T_1..T_n <- Rollout(π, θ)                              learner.update (exploration episodes)
        θ <- UpdatePolicy(T_1..T_n, θ)                         learner.update (PI²-CMA / DAPG / NPG)

The policy class and its search are a *learner* (``experiments.learners``): a DMP with PI²-CMA, or a
Gaussian MLP with DAPG (planner init) / NPG (random init). The loop below evaluates the current
policy with one noise-free episode before every update (iteration 0 is the initial policy), hands
the result and a checkpoint to the caller, and can resume after the last stored iteration.

Every random draw comes from a generator derived from (run seed, init, purpose, iteration), so a run
resumed from a checkpoint at iteration i continues exactly as an uninterrupted one would, whatever
the executor or worker count.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planboot import suites
from planboot.errors import ConfigError, PlanningError
from planboot.experiments.learners import make_learner
from planboot.experiments.rollouts import demo_transitions, idle_return, normalized_return, progress
from planboot.planning.demo import DemoSet
from planboot.planning.demos import initial_mp_demos
from planboot.registry import DEMO_SOURCE, FITTED, INITS
from planboot.sim.env import PlanbootEnv
from planboot.tasks import variation
from planboot.tasks.spec import TaskSpec

CONTEXT_STREAM = 0xC0  # the training contexts' generator key: [planning seed, CONTEXT_STREAM]


def training_contexts(task: TaskSpec) -> list[dict] | None:
    """The scenes Algorithm 2 plans on for a varied task (``[demos] contexts = M``): the task file's
    own first, then M - 1 drawn from the planning seed (each run seed has its own: ``task_for_seed``);
    None for a task of one scene (or ``contexts = 0``)."""
    m = task.demos.contexts
    if not task.variation.varied or m == 0:
        return None
    rng = np.random.default_rng([int(task.planning.seed), CONTEXT_STREAM])
    return [variation.nominal(task.variation, task), *variation.draw_many(task.variation, rng, m - 1)]


def plan_in_contexts(task: TaskSpec, contexts: list[dict] | None, log=print) -> tuple[list, list, list[float]]:
    """Algorithm 2 in each context (None: the task's own scene, once): the planned demos (each
    ``report["context"]`` and ``report["context_index"]`` say where), the failures, and the planning
    seconds of each context."""
    world = suites.of(task)
    if contexts is None:
        t0 = time.perf_counter()
        demos, failures = initial_mp_demos(task, log=log, world=world)
        return demos, failures, [time.perf_counter() - t0]
    demos, failures, seconds = [], [], []
    n = task.demos.n
    for m, ctx in enumerate(contexts):
        t0 = time.perf_counter()
        try:  # every scene's pre-grasp IK seeded by the first scene's: one arm configuration for all
            got, failed = initial_mp_demos(
                variation.task_at(task, ctx), log=log, world=world, reference_demo=demos[0] if demos else None
            )
        except PlanningError as e:  # no demo of this scene: the others may do
            got, failed = [], [{"demo": 0, "stage": e.stage, "error": str(e)}]
        seconds.append(time.perf_counter() - t0)
        for d in got:
            d.report.update(context=ctx, context_index=m, index=m * n + int(d.report["index"]))
            demos.append(d)
        failures += [{**f, "demo": m * n + int(f["demo"]), "context_index": m} for f in failed]
    if not demos:
        raise PlanningError(failures[0]["stage"], f"no scene could be planned: {failures[0]['error']}")
    return demos, failures, seconds


def collect_demos(task: TaskSpec, log=print) -> DemoSet:
    """Algorithm 1, lines 2-4, plus execution: plan ``task.demos.n`` demos (in each training scene of
    a varied task: :func:`training_contexts`), execute each in the simulator (in its scene), keep
    those that move the object at least ``min_progress`` of what their plan expected."""
    contexts = training_contexts(task)
    demos, failures, seconds = plan_in_contexts(task, contexts, log)
    planning_seconds = float(sum(seconds))
    kept, obs, acts, episode, executed = [], [], [], [], []
    dropped = [{"demo": f["demo"], "reason": f["error"]} for f in failures]
    with suites.make_env(task) as env:
        for demo in demos:
            tr = demo_transitions(env, demo, task.sim.tracking_gain)
            scene = variation.task_at(task, demo.report.get("context") or {})
            planned = progress(demo.report["object_reached"], scene)
            got = progress(float(tr.q_object[-1]), scene)
            row = {
                "demo": demo.report["index"],
                "planned_progress": planned,
                "executed_progress": got,
                "return": float(tr.rewards.sum()),
                "duration": demo.duration,
            }
            if contexts is not None:
                row["context_index"] = demo.report["context_index"]
            executed.append(row)
            if planned <= 0 or got < task.demos.min_progress * planned:
                reason = (
                    f"executed, it moved the object {100 * got:.0f}% of the way; its plan expected "
                    f"{100 * planned:.0f}% (min_progress {task.demos.min_progress})"
                )
                dropped.append({"demo": demo.report["index"], "reason": reason})
                log(f"  demo {demo.report['index']}: dropped ({reason})")
                continue
            other = other_configuration(demo, kept[0] if kept else None) if contexts is not None else None
            if other is not None:
                dropped.append({"demo": demo.report["index"], "reason": other})
                log(f"  demo {demo.report['index']}: dropped ({other})")
                continue
            obs.append(tr.obs)
            acts.append(tr.actions)
            episode.append(np.full(len(tr.obs), len(kept)))
            kept.append(demo)
    if not kept:
        raise PlanningError("robot_path", f"no demonstration survived execution: {dropped[0]['reason']}")
    report = {
        "planned": task.demos.n * (1 if contexts is None else len(contexts)),
        "kept": [d.report["index"] for d in kept],
        "dropped": dropped,
        "executed": executed,
        "planning_seconds": planning_seconds,
        "planning_seed": task.planning.seed,
        **({} if contexts is None else {"contexts": contexts, "context_planning_seconds": seconds}),
        "horizon": task.horizon,
        "longer_than_horizon": longer_than_horizon(demos, task.horizon),
    }
    return DemoSet(kept, np.concatenate(obs), np.concatenate(acts), np.concatenate(episode), report)


CONFIGURATION_SWITCH = 1.0  # rad: a pre-grasp this far from the first scene's (any joint) is another arm configuration


def other_configuration(demo, first) -> str | None:
    """Why a varied task's demo is not one of its skill's (None if it is): its pre-grasp configuration
    is more than ``CONFIGURATION_SWITCH`` from the first kept demo's on some joint, another solution
    of the arm's inverse kinematics (elbow or wrist flipped). A linear map over the scene (the
    contextual DMP) cannot blend two configurations, and behaviour cloning gets contradictory labels."""
    if first is None:
        return None
    a = np.asarray(demo.report["stages"]["robot_path"]["pregrasp_q"])
    b = np.asarray(first.report["stages"]["robot_path"]["pregrasp_q"])
    j = int(np.argmax(np.abs(a - b)))
    if abs(a[j] - b[j]) <= CONFIGURATION_SWITCH:
        return None
    return (
        f"planned in another arm configuration than the first scene's (pre-grasp joint {j} at {a[j]:.2f} rad, "
        f"{b[j]:.2f} in the first): one skill cannot blend two"
    )


def longer_than_horizon(demos, horizon: float) -> list[dict]:
    """The demos that do not fit in an episode: ``{"demo", "duration"}`` for each one longer than
    ``horizon`` (s). Executed in an episode (and cloned), such a demo is cut off at the horizon."""
    return [
        {"demo": int(d.report.get("index", k)), "duration": float(d.duration)}
        for k, d in enumerate(demos)
        if d.duration > horizon + 1e-9
    ]


def horizon_line(long: list[dict], horizon: float, label: str = "") -> str | None:
    """One line about demos longer than the horizon (None when every demo fits): both durations, what
    the episode keeps, and what to change."""
    if not long:
        return None
    worst = max(long, key=lambda e: e["duration"])
    which = ", ".join(f"{label}demo {e['demo']} {e['duration']:.2f} s" for e in long[:4]) + (
        f" and {len(long) - 4} more" if len(long) > 4 else ""
    )
    return (
        f"warning: planned demo{'s' if len(long) > 1 else ''} longer than the task's horizon ({horizon:.2f} s): "
        f"{which}; an episode executes only the first {100 * horizon / worst['duration']:.0f}% of the longest "
        f"(lengthen horizon in the task file, or raise planning.velocity_scale)"
    )


def recorded_demos(task: TaskSpec, demos: list, log=print) -> DemoSet:
    """A DemoSet of recorded demonstrations (``--init demo:FILE``): each executed in the simulator
    from its own first configuration, as the planner's are, and all kept (a recording is what it is;
    how far each moved the object is reported). On a varied task each is executed in its scene
    (``report["context"]``, a demo file's context columns; else the task file's), its progress is
    measured there, its ``executed`` row says its ``context_index``, and the report lists the
    ``contexts`` (by context index), as ``collect_demos``' does."""
    obs, acts, episode, executed = [], [], [], []
    varied = task.variation.varied
    scenes: dict[int, dict] = {}
    with suites.make_env(task) as env:
        for k, demo in enumerate(demos):
            tr = demo_transitions(env, demo, task.sim.tracking_gain)
            ctx = demo.report.get("context") or variation.nominal(task.variation, task)
            got = progress(float(tr.q_object[-1]), variation.task_at(task, ctx))
            row = {"demo": k, "executed_progress": got, "return": float(tr.rewards.sum()), "duration": demo.duration}
            if varied:
                row["context_index"] = int(demo.report.get("context_index", 0))
                scenes.setdefault(row["context_index"], ctx)
            executed.append(row)
            log(f"  recorded demo {k}: {demo.duration:.2f}s long; executed: object {100 * got:.0f}% of the way")
            obs.append(tr.obs)
            acts.append(tr.actions)
            episode.append(np.full(len(tr.obs), k))
    report = {
        "source": demos[0].report.get("source"),
        "planned": 0,
        "kept": list(range(len(demos))),
        "dropped": [],
        "executed": executed,
        **({"contexts": [scenes[i] for i in sorted(scenes)]} if varied else {}),
        "horizon": task.horizon,
        "longer_than_horizon": longer_than_horizon(demos, task.horizon),
    }
    return DemoSet(list(demos), np.concatenate(obs), np.concatenate(acts), np.concatenate(episode), report)


def bootstrap_episodes(demos: DemoSet | None) -> int:
    """Simulator episodes spent executing the demonstrations (kept or dropped): counted in the
    ``episodes`` column of the arms fitted to them, from iteration 0 on."""
    return 0 if demos is None else len(demos.report.get("executed", []))


def success_criterion(task: TaskSpec) -> str:
    """What the ``success`` column means for ``task``, in words (summary.json, the printed table)."""
    return suites.of(task).success_criterion(task)


@dataclass
class IterationResult:
    iteration: int
    episodes: int
    ret: float
    normalized_return: float
    success: bool
    object_final: float
    left_tee: bool | None = None  # a free object left its rest support (t-ball); None: articulated


def curve_contexts(task: TaskSpec) -> list[dict] | None:
    """The scenes every row of a varied task's run evaluates on (the first ``[variation]
    curve_contexts`` of the evaluation set, ``tasks.variation.evaluation_contexts``); None for a
    task of one scene."""
    v = task.variation
    return variation.evaluation_contexts(v, v.curve_contexts) if v.varied else None


def contexts_result(ev, iteration: int, episodes: int, r_idle: float) -> IterationResult:
    """A row of a varied task: the means over the evaluation scenes (the return, the normalised
    return, the object's final value), ``success`` the fraction that succeeded, ``left_tee`` whether
    any free object left its rest."""
    left = [x for x in ev.left_rest if x is not None]
    return IterationResult(
        iteration,
        episodes,
        float(np.mean(ev.returns)),
        float(np.mean([normalized_return(float(r), r_idle) for r in ev.returns])),
        float(np.mean([bool(s) for s in ev.success])),
        float(np.mean(ev.object_final)),
        bool(any(left)) if left else None,
    )


def run_ppb(
    task: TaskSpec,
    init: str,
    seed: int,
    iterations: int,
    demos: DemoSet | None,
    *,
    env: PlanbootEnv | None = None,
    resume: Callable[[], tuple[int, dict] | None] | None = None,
    on_iteration: Callable[[IterationResult, dict], None] | None = None,
    on_update: Callable[[int, dict], None] | None = None,
    settings: dict | None = None,
    on_learner: Callable[[object], None] | None = None,
) -> list[IterationResult]:
    """Algorithm 1 for one (init, seed): evaluate, then update, ``iterations`` times.

    ``on_iteration(result, checkpoint)`` is called after each evaluation with the learner's state
    (the state *before* the update that follows). ``resume()`` may return ``(iteration,
    checkpoint)`` of the last stored iteration: the run then redoes that iteration's update from the
    checkpoint and continues, without re-evaluating anything stored. ``settings``: an SB3 arm's
    hyperparameters (``experiments.sb3``; default its current defaults). ``on_learner(learner)``
    is called once its policy is initialised (``planboot.learn`` hands it back).
    """
    if init not in INITS:
        raise ConfigError("init", init, f"one of {', '.join(INITS)}")
    if init in DEMO_SOURCE and demos is None:
        raise ConfigError("demos", None, f"demonstrations for init {init!r}")
    own_env = env is None
    env = suites.make_env(task) if env is None else env
    try:
        learner = make_learner(task, env, init, settings)
        r_idle = idle_return(env)
        if init == "planner-fixed":  # the paper's method on the task file's own scene: its demos only
            demos = demos.in_context(0)
        learner.init_policy(init, demos, seed)
        if on_learner is not None:
            on_learner(learner)
        # a varied task's row evaluates on a fixed set of scenes, the same at every iteration
        curve = curve_contexts(task)
        n_eval = 1 if curve is None else len(curve)
        per_update = learner.rollouts_per_update + n_eval  # exploration + the evaluation
        # the bootstrap's own simulator work: every demo executed to record it (kept or dropped); an
        # SB3 baseline counts the planner arm's (its budget grid: experiments.sb3)
        counted = getattr(learner, "bootstrap_episodes", None)
        bootstrap = counted(demos) if counted is not None else (bootstrap_episodes(demos) if init in FITTED else 0)
        start = 0
        state = resume() if resume is not None else None
        if state is not None:
            last, ckpt = state
            learner.load_state_dict(ckpt)
            stats = learner.update(seed, init, last)
            if on_update is not None:
                on_update(last, stats)
            start = last + 1
        results: list[IterationResult] = []
        for it in range(start, iterations + 1):
            if curve is None:
                ev = learner.evaluate()
                ret, q_final = float(ev.returns[0]), float(ev.object_final[0])
                res = IterationResult(
                    it,
                    bootstrap + it * per_update + 1,
                    ret,
                    normalized_return(ret, r_idle),
                    ev.success[0],
                    q_final,
                    ev.left_rest[0],
                )
            else:
                res = contexts_result(
                    learner.evaluate(contexts=curve), it, bootstrap + it * per_update + n_eval, r_idle
                )
            results.append(res)
            if on_iteration is not None:
                on_iteration(res, learner.state_dict())
            if it == iterations:
                break
            stats = learner.update(seed, init, it)
            if on_update is not None:
                on_update(it, stats)
        return results
    finally:
        if own_env:
            env.close()

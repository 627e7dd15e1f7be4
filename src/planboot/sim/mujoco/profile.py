"""Where MuJoCo's time goes: ``MujocoEngine.breakdown`` (``planboot bench``'s ``mujoco_breakdown``)."""

from __future__ import annotations

import math
import time

from planboot.sim.mujoco.gl import import_mujoco

mujoco = import_mujoco()


def breakdown(engine, run, every: int = 7) -> dict:
    """Run ``run()`` (something that steps ``engine``: a rollout) and say where MuJoCo's time went.

    Per physics step, summed over the constraint islands: the solver's iterations and line-search
    evaluations, constraint rows, islands and contacts, and the contacts by geom pair. And the cost
    of each stage of ``mj_step`` (µs, ``us_per_step``): every ``every``-th state of the run is
    restored and each stage run on it again (``mj_forwardSkip`` skipping the position or the
    velocity stage, ``mj_collision``, ``mj_fwdConstraint``), once per restore, the least of five
    kept (a run preempted by the machine's other work is not the least). MuJoCo's own stage timers
    need a clock callback; a Python one costs as much as a small stage and, on a loaded machine,
    charges a preemption to whichever stage it falls in.
    """
    m, d = engine.model, engine.data
    counts = {"solver_iterations": 0, "line_search_evaluations": 0, "constraint_rows": 0, "islands": 0, "contacts": 0}
    pairs: dict[str, int] = {}
    states = []
    steps = 0
    step = engine.step
    max_iter = m.opt.iterations

    def counted(n: int = 1) -> None:
        nonlocal steps
        for _ in range(n):
            if steps % every == 0:
                states.append(
                    (d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(), d.qacc_warmstart.copy(), d.time)
                )
            step(1)
            steps += 1
            for island in range(max(int(d.nisland), 1)):
                k = min(int(d.solver_niter[island]), max_iter)
                counts["solver_iterations"] += k
                counts["line_search_evaluations"] += sum(int(d.solver[island * max_iter + j].neval) for j in range(k))
            counts["constraint_rows"] += int(d.nefc)
            counts["islands"] += int(d.nisland)
            counts["contacts"] += int(d.ncon)
            for c in d.contact[: d.ncon] if d.ncon else ():
                key = f"{m.geom(int(c.geom1)).name} ~ {m.geom(int(c.geom2)).name}"
                pairs[key] = pairs.get(key, 0) + 1

    engine.step = counted
    try:
        run()
    finally:
        engine.step = step
    skip = mujoco.mjtStage
    calls = {
        "step": lambda: mujoco.mj_step(m, d),
        "forward": lambda: mujoco.mj_forward(m, d),
        "skip_position": lambda: mujoco.mj_forwardSkip(m, d, skip.mjSTAGE_POS, 0),
        "skip_velocity": lambda: mujoco.mj_forwardSkip(m, d, skip.mjSTAGE_VEL, 0),
        "collision": lambda: mujoco.mj_collision(m, d),
        "solver": lambda: mujoco.mj_fwdConstraint(m, d),
        "nothing": lambda: None,
    }
    cost = dict.fromkeys(calls, 0.0)
    clock = time.perf_counter
    for qpos, qvel, act, ctrl, warm, when in states:
        for key, fn in calls.items():
            best = math.inf
            for _ in range(5):
                d.qpos[:], d.qvel[:], d.act[:], d.ctrl[:], d.qacc_warmstart[:], d.time = (
                    qpos,
                    qvel,
                    act,
                    ctrl,
                    warm,
                    when,
                )
                mujoco.mj_forward(m, d)
                t0 = clock()
                fn()
                best = min(best, clock() - t0)
            cost[key] += best
    engine.reset()  # the replays left the last state anywhere
    us = {key: 1e6 * (v - cost["nothing"]) / max(len(states), 1) for key, v in cost.items()}
    stages = {
        "position": us["forward"] - us["skip_position"],
        "of which collision": us["collision"],
        "velocity": us["skip_position"] - us["skip_velocity"],
        "actuation and acceleration": us["skip_velocity"] - us["solver"],
        "constraint solver": us["solver"],
        "integration": us["step"] - us["forward"],
    }
    n = max(steps, 1)
    return {
        "us_per_step": {"mj_step": us["step"], **stages},
        **{f"{key}_per_step": v / n for key, v in counts.items()},
        "contacts_per_step_by_pair": {k: v / n for k, v in sorted(pairs.items(), key=lambda kv: -kv[1])},
        "model": {"nv": int(m.nv), "nbody": int(m.nbody), "ngeom": int(m.ngeom), "explicit_pairs": int(m.npair)},
    }

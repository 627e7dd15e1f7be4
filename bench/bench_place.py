"""What moving the scene per episode costs (issue 34): ``engine.place(task) + engine.reset()`` against
building the engine of the moved task (``make_engine``, then ``close`` of the one it replaces).

    python bench/bench_place.py [--tasks drawer,microwave,tball] [--engines bullet,mujoco] [--repeats 10]

For each engine and task, the two are measured side by side in this process, in turn, on the same
sequence of moved scenes (offsets up to 0.05 m in x and y and 0.2 rad in yaw, drawn from seed 0).
It prints the median thread CPU time of each (ms) and their ratio, rebuild / place (PyBullet's
place rebuilds its world, for episodes that do not depend on earlier placements: about 1 there;
MuJoCo's moves the bodies). No number is
asserted and nothing is written: the table is printed. The ratio is the figure to read; the
absolute times follow the machine's load.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np

from planboot.sim.engine import make_engine
from planboot.tasks.spec import load_task


def moved(task, d, yaw):
    """``task`` with its object and fixtures moved by ``d`` and turned by ``yaw`` about the vertical
    through the object's base (as tests/sim/test_place.py moves them)."""
    o = task.object
    c, s = math.cos(yaw), math.sin(yaw)
    base = np.asarray(o.base_position, dtype=float)

    def pose(position, rpy):
        r = np.asarray(position, dtype=float) - base
        p = base + np.array([c * r[0] - s * r[1], s * r[0] + c * r[1], r[2]]) + np.asarray(d, dtype=float)
        return tuple(p.tolist()), (rpy[0], rpy[1], rpy[2] + yaw)

    op, orpy = pose(o.base_position, o.base_rpy)
    fixtures = tuple(
        dataclasses.replace(f, base_position=fp, base_rpy=frpy)
        for f in task.fixtures
        for fp, frpy in [pose(f.base_position, f.base_rpy)]
    )
    return dataclasses.replace(task, object=dataclasses.replace(o, base_position=op, base_rpy=orpy), fixtures=fixtures)


def measure(task, repeats: int) -> tuple[float, float]:
    """Median thread CPU seconds of place()+reset() and of a rebuild, on the same scenes in turn."""
    rng = np.random.default_rng(0)
    scenes = [
        moved(task, (rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), 0.0), rng.uniform(-0.2, 0.2))
        for _ in range(repeats)
    ]
    placed = make_engine(task)
    rebuilt = make_engine(task)
    t_place, t_build = [], []
    try:
        for scene in scenes:
            t0 = time.thread_time()
            placed.place(scene)
            placed.reset()
            t_place.append(time.thread_time() - t0)
            t0 = time.thread_time()
            rebuilt.close()
            rebuilt = make_engine(scene)
            t_build.append(time.thread_time() - t0)
    finally:
        placed.close()
        rebuilt.close()
    return statistics.median(t_place), statistics.median(t_build)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default="drawer,microwave,tball")
    ap.add_argument("--engines", default="bullet,mujoco")
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args(argv)
    print(f"| engine | task | place+reset (ms) | rebuild (ms) | rebuild / place |  ({args.repeats} scenes, median)")
    print("|---|---|---|---|---|")
    for engine in args.engines.split(","):
        if engine == "mujoco":
            import planboot.sim.mujoco  # noqa: F401  (mujoco with its headless GL back end)
        for name in args.tasks.split(","):
            task = load_task(name, [f"sim.engine={engine}"])
            tp, tb = measure(task, args.repeats)
            print(f"| {engine} | {name} | {tp * 1e3:.3f} | {tb * 1e3:.1f} | {tb / tp:.0f} |")


if __name__ == "__main__":
    main()

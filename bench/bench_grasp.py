"""What ``approach = "auto"``'s wider search costs (issue 33): EstimateGrasp with the 26 directions
over the sphere and the local refinement, against the six axes alone (and the base's horizontal), on
the plain solid-bar handles of ``tests/own_objects.py`` with the default ``grasp_point = "surface"``.

    python bench/bench_grasp.py [--arms kuka,panda,xarm6] [--kinds door,drawer] [--fast]

For each arm and object, the noise-free demo is planned twice, in this process, one after the other:
``six``, the candidates cut to today's (+z, the base's horizontal, ±x, ±y, -z) and no
refinement; ``sphere``, the whole search. It prints the seconds of the estimate_grasp stage (which
plans each candidate up to the follow) and of the whole demo, their ratio, the direction each chose
and how far its follow got. ``--fast`` plans as ``tests/experiments/test_bar_handles.py`` does
(``object_resolution = 0.02``, ``ik_restarts = 3``). No number is asserted: the table is printed.
Timings on a shared machine vary by tens of per cent; the ratio is the figure to read.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import own_objects as oo  # noqa: E402  (the test fixtures' objects)

from planboot.planning import demos  # noqa: E402
from planboot.tasks.spec import load_task  # noqa: E402

SIX = {"+z", "base", "+x", "-x", "+y", "-y", "-z"}  # today's candidates


def task_for(tmp: Path, arm: str, kind: str, fast: bool):
    return load_task(oo.bar_task_file(tmp, arm, kind, extra=oo.FAST_PLANNING if fast else ""))


def plan(task, six: bool) -> dict:
    full, angles = demos.approach_candidates, demos.REFINE_ANGLES
    if six:
        demos.approach_candidates = lambda model, base: [c for c in full(model, base) if c[0] in SIX]
        demos.REFINE_ANGLES = ()
    try:
        t0 = time.perf_counter()
        d = demos.initial_mp_demo(task)
        total = time.perf_counter() - t0
    finally:
        demos.approach_candidates, demos.REFINE_ANGLES = full, angles
    st = d.report["stages"]["estimate_grasp"]
    return {
        "estimate": st["seconds"],
        "total": total,
        "chosen": st["approach_label"],
        "reached": d.report["reached_fraction"],
        "candidates": len(st["candidates"]),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arms", default="kuka,panda,xarm6")
    ap.add_argument("--kinds", default="door,drawer")
    ap.add_argument("--fast", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for arm in args.arms.split(","):
            for kind in args.kinds.split(","):
                task = task_for(Path(tmp), arm, kind, args.fast)
                six, sphere = plan(task, True), plan(task, False)
                rows.append((f"{arm} {kind}", six, sphere))
                print(f"{arm} {kind}: done", file=sys.stderr)
    head = (
        f"{'object':<14} {'six: est s':>10} {'sphere: est s':>13} {'ratio':>6} {'demo ratio':>10}  "
        f"{'six chose':<12} {'sphere chose':<24} reach six / sphere  candidates"
    )
    print(head)
    for name, a, b in rows:
        print(
            f"{name:<14} {a['estimate']:>10.1f} {b['estimate']:>13.1f} {b['estimate'] / a['estimate']:>6.2f} "
            f"{b['total'] / a['total']:>10.2f}  {a['chosen']:<12} {b['chosen']:<24} "
            f"{100 * a['reached']:.0f}% / {100 * b['reached']:.0f}%  {a['candidates']} / {b['candidates']}"
        )


if __name__ == "__main__":
    main()

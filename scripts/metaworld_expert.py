"""Record Meta-World's scripted policy on a task's variant as a demo file: the ``expert`` arm.

    python scripts/metaworld_expert.py TASK OUT.npz [--set SECTION.KEY=VALUE ...]

The suite's own scripted policy (``metaworld.policies``) runs one episode of the task's horizon in
the wrapped env the learners use (``planboot.suites.metaworld.record_expert``: the same variant, the
same hand mapping), and its episode is written as a demo file (``planning.demo_file``). Run it as an
arm with ``planboot run TASK --init planner,random,demo:OUT.npz``: the recording goes through exactly
the fit and search of the planner's demonstration (``--init demo:FILE``). Beside OUT.npz,
OUT.json says the recording's success and return, and the ceiling: the scripted policy's own
success on the suite's env stepped bare (``expert_ceiling``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from planboot import suites
from planboot.io import atomic_write_json
from planboot.planning.demo_file import write_demo_file
from planboot.suites import metaworld
from planboot.tasks.spec import load_task


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("out", type=Path)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    a = ap.parse_args(argv)
    task = load_task(a.task, a.sets)
    demo = metaworld.record_expert(task)
    names, _, _ = suites.of(task).arm_joints(task)
    write_demo_file(a.out, [demo], names)
    info = {
        "task": task.name,
        "source": demo.report["source"],
        "recorded_success": demo.report["success"],
        "recorded_return": demo.report["return"],
        "ceiling": metaworld.expert_ceiling(task),
    }
    atomic_write_json(a.out.with_suffix(".json"), info)
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Write the suite's expert (Meta-World's scripted policy) as a demo file: the ``expert`` arm's demos.

    python scripts/metaworld_expert.py TASK OUT.npz [--set SECTION.KEY=VALUE ...]

``planboot run TASK --init expert`` records the suite's scripted policy itself
(``experiments.demo_prep.expert_demos``: one episode in the task's scene, or in each training scene
of a varied task, in the wrapped env the learners use). This writes the same recordings to a demo
file (``planning.demo_file``; a varied task's with each demo's scene in its context columns), for
use elsewhere or as ``--init demo:OUT.npz``, which fits and searches them exactly as the expert arm
does. Beside OUT.npz, OUT.json says each recording's success and the ceiling: the scripted
policy's own success on the suite's env stepped bare in that scene.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from planboot import suites
from planboot.experiments.demo_prep import expert_demos
from planboot.io import atomic_write_json
from planboot.planning.demo_file import write_demo_file
from planboot.tasks.spec import load_task


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("task")
    ap.add_argument("out", type=Path)
    ap.add_argument("--set", action="append", default=[], dest="sets")
    a = ap.parse_args(argv)
    task = load_task(a.task, a.sets)
    ds = expert_demos(task, log=lambda *_: None)
    names, _, _ = suites.of(task).arm_joints(task)
    write_demo_file(a.out, ds.demos, names, task=task)
    info = {"task": task.name, **ds.report["expert"], "executed": ds.report["executed"]}
    atomic_write_json(a.out.with_suffix(".json"), info)
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

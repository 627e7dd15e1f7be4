"""Publish "Learning within the limits" (docs/robot.md): runs with ``[safety] learning = true`` at
``[safety] margin = 1`` beside the unconstrained published runs of the same tasks.

    python scripts/publish_learning.py measure TASK=LEARNED_RUN,UNCONSTRAINED_RUN,BLOCK [...]
    python scripts/publish_learning.py write

``measure`` (each task given as its name, the learned run's directory, the unconstrained run's
directory and the published block; the checkout's state is recorded once, before anything is
written) copies the learned run's ``config.json``, ``results.csv`` and ``summary.json`` (small
text: no demonstrations, no checkpoints) to ``docs/learning/TASK/`` and writes there
``measured.json``, what the rows do not give:

* per seed of both runs, the final policy's episode as ``planboot export`` replays it
  (``experiments.render.stored_episode``, ``robot.export.replay``) and checks it at ``[safety]
  margin = 1`` (``robot.export.check_limits``): the largest velocity and acceleration over their
  limits, whether it passes with no ``--time-scale`` (else the refusal's line); the unconstrained
  run (``UNCONSTRAINED_RUN``, a directory with the checkpoints of the run published as
  ``docs/runs/BLOCK/``, whose rows it must hold) is replayed with ``--set safety.margin=1``;
* the learned run's rollouts over all updates (``updates/*.jsonl``): how many were stretched (a
  DMP's τ), rate-limited, stopped by the reflex and refused;
* the commit and CPU kind of the measurement.

``write`` regenerates, from the stored files alone, the table between docs/robot.md's
``<!-- learning-limits -->`` lines and the rows between docs/export.md's
``<!-- learning-limits-export -->`` lines; ``tests/experiments/test_published_learning.py``
regenerates both and fails on any difference.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "scripts"))
import publish_run  # noqa: E402  (a sibling script: its command, provenance and block helpers)

STORE = REPO / "docs" / "learning"
RUNS = REPO / "docs" / "runs"
ROBOT_DOC = REPO / "docs" / "robot.md"
EXPORT_DOC = REPO / "docs" / "export.md"
TASKS = ("drawer", "microwave", "tball")  # the table's order
STORED = ("config.json", "results.csv", "summary.json")
MARGIN = 1.0
INIT = "planner"


# ------------------------------------------------------------------------------------------ measure
def final_episode(run_dir: Path, seed: int, overrides=()) -> dict:
    """The final policy of (``INIT``, ``seed``) in ``run_dir`` replayed as ``planboot export`` does and
    checked at margin 1: peak velocity and acceleration over the limits, and the verdict."""
    from planboot.experiments.render import stored_episode
    from planboot.robot.export import check_limits, replay
    from planboot.robot.safety import SafetyLimits, SafetyViolation

    rep = replay(stored_episode(run_dir, seed=seed, init=INIT, overrides=overrides))
    task = rep.episode.task
    if task.safety.margin != MARGIN or task.safety.velocity_limits or task.safety.acceleration_limits:
        raise SystemExit(f"{run_dir}: [safety] is not margin {MARGIN:g} x the robot's limits as replayed")
    limits = SafetyLimits.from_task(task)
    traj = rep.trajectory()
    try:
        check_limits(traj, limits)
        verdict = "passes"
    except SafetyViolation as e:
        verdict = str(e)
    return {
        "peak_velocity": float(np.max(np.abs(traj.velocities) / limits.velocity)),
        "peak_acceleration": float(np.max(np.abs(traj.accelerations()) / limits.acceleration)),
        "export": verdict,
        "object_final": float(rep.q_object[-1]),
        "iteration": rep.episode.iteration,
    }


def update_counts(run_dir: Path) -> dict:
    """The learned run's rollouts over all updates and seeds, and how many the rules changed."""
    out = {"rollouts": 0, "updates": 0}
    keys = ("safety_scaled", "safety_refused", "safety_reflex", "safety_limited")
    for path in sorted((run_dir / "updates").glob(f"{INIT}_seed*.jsonl")):
        for line in path.read_text().splitlines():
            d = json.loads(line)
            out["updates"] += 1
            for k in keys:
                if k in d:
                    out[k] = out.get(k, 0) + int(d[k])
    cfg = json.loads((run_dir / "config.json").read_text())["experiment"]
    out["rollouts"] = out["updates"] * int(cfg["rollouts"])
    return out


def rows_of(results: Path, seeds) -> dict:
    """{seed: the row of its last iteration} of ``INIT`` in results.csv."""
    last: dict[int, dict] = {}
    for r in csv.DictReader(results.open()):
        s = int(r["seed"])
        if r["init"] == INIT and s in seeds and (s not in last or int(r["iteration"]) > int(last[s]["iteration"])):
            last[s] = r
    return last


def measure(task: str, learned: Path, unconstrained: Path, published: str, state: dict) -> Path:
    """Store ``task``'s learned run and what :func:`final_episode` and :func:`update_counts` give;
    ``state``: the checkout and CPU kind measuring (``{"git": ..., "cpu": ...}``)."""
    pub = RUNS / published
    seeds = json.loads((learned / "config.json").read_text())["experiment"]["seeds"]
    want, got = rows_of(pub / "results.csv", seeds), rows_of(unconstrained / "results.csv", seeds)
    if {s: r["return"] for s, r in want.items()} != {s: r["return"] for s, r in got.items()}:
        raise SystemExit(f"{unconstrained}: its final rows are not those of {pub} (another run's checkpoints)")
    dest = STORE / task
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in STORED:
        shutil.copy2(learned / name, dest / name)
    doc = {
        "task": task,
        "published": published,
        "margin": MARGIN,
        "learned": {str(s): final_episode(learned, s) for s in seeds},
        "unconstrained": {str(s): final_episode(unconstrained, s, [f"safety.margin={MARGIN:g}"]) for s in seeds},
        "counts": update_counts(learned),
        "measured": state,
    }
    (dest / "measured.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    return dest


# -------------------------------------------------------------------------------------------- write
def _mean_se(values) -> str:
    v = np.asarray(values, float)
    se = float(np.std(v, ddof=1) / math.sqrt(len(v))) if len(v) > 1 else 0.0
    return f"{v.mean():.3f} ± {se:.3f}"


def _range(values, fmt="{:.2f}") -> str:
    lo, hi = min(values), max(values)
    return fmt.format(lo) if fmt.format(lo) == fmt.format(hi) else f"{fmt.format(lo)}-{fmt.format(hi)}"


def _verdict(episodes) -> str:
    ok = sum(e["export"] == "passes" for e in episodes)
    n = len(episodes)
    if ok == n:
        return f"**passes**, {n} of {n}"
    scales = [float(m.group(1)) for e in episodes if (m := re.search(r"--time-scale (\d+\.\d\d) passes", e["export"]))]
    text = f"passes {ok} of {n}; refused {n - ok}"
    if not scales:
        return text + " (no `--time-scale` passes: a position beyond a joint's limits)"
    rest = n - ok - len(scales)
    unmoved = f"; {rest} that no `--time-scale` passes: a position beyond a joint's limits" if rest else ""
    return text + f" (`--time-scale` {_range(scales)}{' for ' + str(len(scales)) if rest else ''}{unmoved})"


def _count(counts: dict, key: str) -> str:
    return f"{counts[key]} of {counts['rollouts']}" if key in counts else "—"


def stored(task: str) -> tuple[dict, dict, list[dict], list[dict]]:
    """(measured.json, the learned run's config.json, its final rows, the published run's final rows)
    of ``task``, from the stored files."""
    root = STORE / task
    m = json.loads((root / "measured.json").read_text())
    cfg = json.loads((root / "config.json").read_text())
    seeds = cfg["experiment"]["seeds"]
    learned = list(rows_of(root / "results.csv", seeds).values())
    pub = list(rows_of(RUNS / m["published"] / "results.csv", seeds).values())
    return m, cfg, learned, pub


def table() -> str:
    head = (
        "| task | run | seeds | final normalised return | success | object at the end | rollouts stretched "
        "| rate-limited | stopped by the reflex | refused | peak velocity / limit | peak acceleration / limit "
        "| `planboot export` at margin 1, no `--time-scale` |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    notes = []
    for task in TASKS:
        if not (STORE / task / "measured.json").is_file():
            continue
        m, cfg, learned, pub = stored(task)
        c = m["counts"]
        for label, rows, eps, counted in (
            ("unconstrained (published)", pub, list(m["unconstrained"].values()), False),
            ("`learning = true`", learned, list(m["learned"].values()), True),
        ):
            ret = _mean_se([float(r["normalized_return"]) for r in rows])
            succ = f"{round(100 * np.mean([int(r['success']) for r in rows]))}%"
            obj = f"{np.mean([float(r['object_final']) for r in rows]):.3f}"
            cells = [_count(c, k) if counted else "—" for k in ("safety_scaled", "safety_limited", "safety_reflex")]
            cells.append(_count(c, "safety_refused") if counted else "—")
            lines.append(
                f"| {task} | {label} | {len(rows)} | {ret} | {succ} | {obj} | {' | '.join(cells)} "
                f"| {_range([e['peak_velocity'] for e in eps], '{:.3f}')} | {_range([e['peak_acceleration'] for e in eps])} "
                f"| {_verdict(eps)} |"
            )
        notes.append(provenance(task, m, cfg))
    return head + "\n".join(lines) + "\n\n" + "\n\n".join(notes) + "\n"


def provenance(task: str, m: dict, cfg: dict) -> str:
    """The lines under the table for ``task``: both runs' commands, commits and CPU kinds, and the measurement's."""
    stored_dir = STORE / task
    learned = publish_run.provenance_line(cfg, stored_dir, script="scripts/publish_learning.py")
    pub_cfg = json.loads((RUNS / m["published"] / "config.json").read_text())
    pub = publish_run.provenance_line(pub_cfg, RUNS / m["published"])
    git = m["measured"]["git"]
    commit = "no checkout" if git is None else f"`{git['commit'][:10]}`" + (" (dirty)" if git["dirty"] else "")
    from planboot.cpu_kind import kind_label

    return (
        f"{task}, `learning = true`: {learned} Unconstrained: {pub} Peaks and verdicts: each seed's final policy "
        f"replayed and checked as `planboot export` does, at `[safety] margin = {m['margin']:g}`, by "
        f"`scripts/publish_learning.py measure` at commit {commit} ({kind_label(m['measured']['cpu'])})."
    )


def export_rows() -> str:
    """docs/export.md's rows: the final policies learned with ``learning = true``, in that table's form."""
    out = [
        "| episode | engine | largest velocity / limit | largest acceleration / limit | verdict |",
        "|---|---|---|---|---|",
    ]
    for task in TASKS:
        if not (STORE / task / "measured.json").is_file():
            continue
        m, cfg, learned, _ = stored(task)
        eps = list(m["learned"].values())
        exp = cfg["experiment"]
        seeds = exp["seeds"]
        engine = exp["task"]["sim"]["engine"]
        out.append(
            f"| {task}, planner arm with `[safety] learning = true` after {exp['iterations']} updates, seeds "
            f"{seeds[0]}-{seeds[-1]} | {'PyBullet' if engine == 'bullet' else engine} "
            f"| {_range([e['peak_velocity'] for e in eps], '{:.3f}')} "
            f"| {_range([e['peak_acceleration'] for e in eps], '{:.3f}')} | {_verdict(eps)} |"
        )
    return (
        "\n".join(out)
        + "\n\nGenerated from `docs/learning/` by `scripts/publish_learning.py` (commands in [Running on your robot](robot.md#learning-within-the-limits)).\n"
    )


def write() -> None:
    for doc, name, body in (
        (ROBOT_DOC, "learning-limits", table()),
        (EXPORT_DOC, "learning-limits-export", export_rows()),
    ):
        doc.write_text(publish_run.replace_block(doc.read_text(), name, body))
        print(f"wrote {doc} ({name})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("measure", help="store learned runs and measure both runs' final policies")
    m.add_argument(
        "specs",
        nargs="+",
        metavar="TASK=LEARNED_RUN,UNCONSTRAINED_RUN,BLOCK",
        help="a task, its run with [safety] learning = true (checkpoints kept), the published run's "
        "directory with its checkpoints, and that run's block (docs/runs/BLOCK/)",
    )
    sub.add_parser("write", help="regenerate the documents' blocks from docs/learning/")
    args = ap.parse_args()
    if args.cmd == "write":
        write()
        return
    specs = []
    for text in args.specs:
        task, _, rest = text.partition("=")
        parts = rest.split(",")
        if task not in TASKS or len(parts) != 3:
            ap.error(f"measure: {text!r}: expected TASK=LEARNED_RUN,UNCONSTRAINED_RUN,BLOCK with TASK one of {TASKS}")
        specs.append((task, Path(parts[0]), Path(parts[1]), parts[2]))
    from planboot.cpu_kind import cpu_kind
    from planboot.experiments.run_config import git_state

    state = {"git": git_state(), "cpu": cpu_kind()}  # before anything is written
    for task, learned, unconstrained, published in specs:
        print(f"stored {measure(task, learned, unconstrained, published, state)}")


if __name__ == "__main__":
    main()

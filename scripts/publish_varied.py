"""Publish a varied task's run (``tasks.variation``): its held-out table and its success heat map.

    python scripts/publish_varied.py RUN_DIR DOC [--name NAME]

Copies what the table is computed from to ``docs/varied/NAME/`` (default NAME: the run's task):
``config.json`` and ``results.csv`` of the run, and ``evaluation.json`` (``planboot evaluate``'s,
each episode kept with only what the table and the figure read: the context, success, normalised
return, object's final value, whether it was in range, planning seconds). Between DOC's
``<!-- varied-NAME -->`` and ``<!-- /varied-NAME -->`` lines it writes one row per arm:

* the held-out success (the fraction of every seed's evaluation episodes that succeeded) and the
  mean normalised return over seeds with its 95 % t interval, the object's final value (the
  t-ball's: the ball's distance along its axis, m), the replan arm's planning seconds per episode;
* the episodes each seed needed to reach 80 % of its own final success on the rows' scenes
  (``results.csv``: the ``episodes`` of the first row at or above it, the demos' executions
  included; the median over the seeds), and the demos' planning seconds per seed;
* the arm against ``planner`` by ``experiments.stats.verdict`` (Welch and Mann-Whitney on the
  per-seed held-out success rates, or P(improvement)'s interval).

Under the table: how many scenes the planner arm planned (M, what a human would have to
demonstrate), and the lines of the commands, commits and CPU kinds of the run and of the
evaluation. It also draws ``docs/varied/NAME/heatmap.png``: each held-out scene's position
(x, y offsets), coloured by the fraction of seeds that succeeded there, for ``planner`` and
``planner-fixed``. ``tests/experiments/test_published_varied.py`` regenerates the block.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
STORE = REPO / "docs" / "varied"
sys.path.insert(0, str(Path(__file__).resolve().parent))
import publish_run  # noqa: E402 (the scripts are not a package: their helpers are imported from beside this file)

from planboot.experiments.evaluate import summarise  # noqa: E402
from planboot.experiments.stats import verdict  # noqa: E402
from planboot.experiments.store import RunStore  # noqa: E402
from planboot.registry import method_label  # noqa: E402

KEEP = ("context", "in_range", "success", "normalized_return", "object_final", "planning_seconds")
REFERENCE = "planner"
FRACTION = 0.8  # of an arm's final success: the samples column's threshold
HEATMAP_ARMS = ("planner", "planner-fixed")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path, help="a planboot run directory of a varied task, evaluated")
    ap.add_argument("doc", type=Path, help="the document holding the <!-- varied-NAME --> lines")
    ap.add_argument("--name", default=None, help="the stored directory's name (default: the task's)")
    args = ap.parse_args()
    name = args.name or json.loads((args.run_dir / "config.json").read_text())["experiment"]["task"]["name"]
    stored = store(args.run_dir, STORE / name)
    args.doc.write_text(publish_run.replace_block(args.doc.read_text(), f"varied-{name}", block(stored)))
    heatmap(stored)
    print(f"wrote {args.doc} (varied-{name}) and {stored / 'heatmap.png'} from {stored}")


def store(run_dir: Path, dest: Path) -> Path:
    """The run's config.json, results.csv and a slimmed evaluation.json in ``dest``."""
    ev_path = run_dir / "evaluation.json"
    if not ev_path.is_file():
        raise SystemExit(f"{run_dir}: no evaluation.json; run planboot evaluate {run_dir} first")
    ev = json.loads(ev_path.read_text())
    ev["episodes"] = {
        init: {seed: [{k: e.get(k) for k in KEEP} for e in rows] for seed, rows in seeds.items()}
        for init, seeds in ev["episodes"].items()
    }
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for n in ("config.json", "results.csv", "summary.json"):
        shutil.copy2(run_dir / n, dest / n)
    (dest / "evaluation.json").write_text(json.dumps(ev, indent=1) + "\n")
    return dest


def samples(rows: list[dict], init: str) -> tuple[float | None, int]:
    """(median episodes to FRACTION of each seed's final success, seeds with a final success > 0)."""
    by: dict[int, list[dict]] = {}
    for r in rows:
        if r["init"] == init:
            by.setdefault(r["seed"], []).append(r)
    got = []
    for seed_rows in by.values():
        seed_rows.sort(key=lambda r: r["iteration"])
        final = float(seed_rows[-1]["success"])
        if final <= 0:
            continue
        got.append(next(r["episodes"] for r in seed_rows if float(r["success"]) >= FRACTION * final - 1e-12))
    return (float(np.median(got)) if got else None), len(got)


def block(stored: Path) -> str:
    """The table (markdown) and the lines under it."""
    config = json.loads((stored / "config.json").read_text())
    ev = json.loads((stored / "evaluation.json").read_text())
    task = config["experiment"]["task"]
    rows = RunStore(stored).rows()
    summary = summarise(ev["episodes"])
    ref = json.loads((stored / "summary.json").read_text()).get(f"{task['name']}/{REFERENCE}", {})
    boot = ref.get("bootstrap") or {}
    # a suite's own success criterion (Meta-World's info["success"]) is named in the header, as planboot's is not
    whose = " (the suite's own)" if str(ref.get("success_criterion", "")).startswith("suite") else ""
    planning = boot.get("planning_seconds_mean")
    free = task["object"].get("kind") == "free"
    obj = "ball's distance (m)" if free else "object's final q_O"
    out = [
        f"| method | seeds | held-out success{whose} | normalised return [95% CI] | {obj} | episodes to 80% of final "
        "success (median) | planning s per episode | against planner |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for init, s in summary.items():
        ci = s["normalized_return_ci"]
        ret = f"{s['normalized_return']:.3f}" + (f" [{ci[0]:.3f}, {ci[1]:.3f}]" if ci else "")
        med, reached = samples(rows, init)
        if init == "replan":
            to80 = "– (no learning)"
        elif med is None:
            to80 = "– (no success)"
        else:
            to80 = f"{med:.0f}" + (f" ({reached} of {s['seeds']} seeds)" if reached < s["seeds"] else "")
            if init == REFERENCE and planning is not None:
                to80 += f" + {planning:.1f} s planning"
        plan = "" if s["planning_seconds_per_episode"] is None else f"{s['planning_seconds_per_episode']:.2f}"
        vs = s.get("against_planner") or {}
        out.append(
            f"| {method_label(task, init)} | {s['seeds']} | {100 * s['success']:.0f}% | {ret} | "
            f"{s['object_final']:.3f} | {to80} | {plan} | {verdict(vs) if vs else ''} |"
        )
    n = len(ev["contexts"])
    outside = n - sum(ev["in_range"])
    demos = task["demos"]
    lines = [
        "\n".join(out),
        "",
        f"Held-out scenes: {n} ({ev['contexts_source']}"
        + (f"; {outside} outside the task's ranges" if outside else "")
        + "), none a training scene. "
        f"The planner arm planned Algorithm 2 in M = {demos['contexts']} scenes per seed ({demos['n']} "
        f"demo{'s' if demos['n'] > 1 else ''} each; a human would have to demonstrate those {demos['contexts']} "
        "scenes); planner-fixed used the task file's scene's demo of the same set, replan planned each held-out "
        "scene itself"
        + (
            f"; expert fitted the suite's scripted policy recorded in {demos['contexts']} scenes (the planning seed's "
            "draw, one set for every seed)"
            if "expert" in config["experiment"]["inits"]
            else ""
        )
        + ". `episodes` counts the demos' executions, each update's rollouts and the "
        f"{task['variation']['curve_contexts']} scenes every row evaluates on.",
        "",
        publish_run.provenance_line(config, stored, script="scripts/publish_varied.py"),
        "",
        evaluation_line(ev, stored),
    ]
    return "\n".join(lines) + "\n"


def evaluation_line(ev: dict, stored: Path) -> str:
    commits, kinds = publish_run.commits_and_kinds([ev["provenance"]])
    n = len(ev["contexts"])
    seed = ev["contexts_source"].rsplit("seed ", 1)[-1] if "seed" in ev["contexts_source"] else None
    cmd = f"planboot evaluate RUN_DIR --contexts {n}" + (f" --seed {seed}" if seed else "")
    return f"Evaluation: `{cmd}`; commit {', '.join(commits)}; CPU kind: {' and '.join(kinds)}."


def heatmap(stored: Path) -> Path:
    """Success over the held-out scenes' (x, y) offsets for planner and planner-fixed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev = json.loads((stored / "evaluation.json").read_text())
    arms = [a for a in HEATMAP_ARMS if a in ev["episodes"]]
    ctx = ev["contexts"]
    xy = np.array([c.get("object_position", [0.0, 0.0, 0.0])[:2] for c in ctx])
    yaw = np.array([c.get("object_yaw", 0.0) for c in ctx])
    fig, axes = plt.subplots(1, len(arms), figsize=(4.6 * len(arms), 4.2), squeeze=False, layout="constrained")
    task = json.loads((stored / "config.json").read_text())["experiment"]["task"]
    for ax, init in zip(axes[0], arms):
        seeds = ev["episodes"][init]
        rate = np.mean([[e["success"] for e in rows] for rows in seeds.values()], axis=0)
        sc = ax.scatter(
            xy[:, 0], xy[:, 1], c=rate, cmap="RdYlGn", vmin=0, vmax=1, s=40 + 60 * np.abs(yaw), edgecolors="k"
        )
        ax.set_title(method_label(task, init).replace(" → ", " →\n", 1), fontsize=8)
        ax.set_xlabel("object x offset (m)")
        ax.set_ylabel("object y offset (m)")
    fig.colorbar(sc, ax=axes[0].tolist(), label=f"success (fraction of {len(seeds)} seeds)")
    fig.suptitle(f"{task['name']}: held-out scenes (marker size: |yaw|)", fontsize=9)
    path = stored / "heatmap.png"
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path


if __name__ == "__main__":
    main()

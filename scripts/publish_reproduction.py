"""Copy what a reproduction's numbers rest on into the repository (``docs/reproduction/``).

    python scripts/publish_reproduction.py RUN_DIR docs/reproduction --command "planboot reproduce ..." \
        --wall "2 h 41 min on 2 cores"

RUN_DIR is a ``planboot reproduce`` output directory. Copied: ``summary.md``, ``summary.json``,
``figure3.png``/``.pdf`` and every task's ``results.csv`` and ``config.json`` (small text: the rows
every number and figure is computed from, and what ran); written: ``COMMAND.md`` with the exact
command, the engine and the wall time. ``tests/experiments/test_published_reproduction.py``
recomputes the summary from the copied rows.

With ``--readme README.md`` the results table between that file's ``<!-- MARKER -->`` and
``<!-- /MARKER -->`` lines (``--marker``, default ``reproduction-table``) is replaced by the one
generated from the copied summary (``experiments.reproduce.results_table``; a test checks that
README.md holds it).

With ``--partial`` the task directories' resume state is copied too (``checkpoints/``: each
unfinished run's newest, see ``--checkpoints last``; finished runs need none), so that a later session can finish the runs on a fresh clone:
copy the directory back into ``runs/`` and rerun the command (demonstrations are re-planned, the
same ones: planning is seeded).

Two things of a destination published before are kept, since a run directory resumed in a fresh
checkout cannot rewrite them:

- the ``bootstrap`` block of an arm fitted to demonstrations (planning seconds, demo executions per
  seed) for the seeds the new summary lists as ``missing``: their demonstrations were planned in
  the run that published the block and are not published themselves. The kept seeds are listed
  under ``carried_over`` and the block's means are recomputed over all its seeds;
- ``COMMAND.md``'s text below its ``<!-- notes -->`` line: what the generated lines cannot say
  (why an arm was carried, what was resumed where and how long it took).

Which code computed which arms is generated (``computed_by``): from each task's ``config.json``, the
session that created the run and every resume (``provenance``, ``resumed``: the commit, its dirty
flag, the CPU kind, the versions) and the arms carried from an earlier publication
(``carried_arms``, written by ``scripts/carry_arms.py``).
"""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

from planboot.cpu_kind import kind_label
from planboot.experiments.report import bootstrap_means
from planboot.experiments.reproduce import SUITE_TASKS, TASKS, results_table, summary_markdown
from planboot.experiments.store import RunStore
from planboot.io import atomic_write_json

NOTES = "<!-- notes -->"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("dest", type=Path)
    ap.add_argument("--command", required=True, help="the exact command that produced RUN_DIR")
    ap.add_argument("--wall", default="", help="its wall time, in words")
    ap.add_argument("--partial", action="store_true", help="also the checkpoints, to resume from")
    ap.add_argument("--readme", type=Path, default=None, help="write the results table into this README")
    ap.add_argument("--marker", default="reproduction-table", help="the README's table markers' name")
    args = ap.parse_args()
    src, dest = args.run_dir, args.dest
    summary = json.loads((src / "summary.json").read_text())
    old = json.loads((dest / "summary.json").read_text()) if (dest / "summary.json").exists() else None
    notes = ""
    if (dest / "COMMAND.md").exists() and NOTES in (dest / "COMMAND.md").read_text():
        notes = (dest / "COMMAND.md").read_text().split(NOTES, 1)[1].strip("\n")
    carried = carry_bootstrap(summary, old) if old is not None else {}
    dest.mkdir(parents=True, exist_ok=True)
    for name in ("figure3.png", "figure3.pdf"):
        if (src / name).exists():
            _copy(src / name, dest / name)
    atomic_write_json(dest / "summary.json", summary)
    if not (src / "summary.md").exists() or (src / "summary.md").resolve() == (dest / "summary.md").resolve():
        # published in place: written from the summary, in the order reproduce runs the tasks
        # (summary.json's keys are sorted); summary.md shows no bootstrap block, so a carried one
        # does not change it
        ordered = {**summary, "tasks": {t: summary["tasks"][t] for t in sorted(summary["tasks"], key=_rank)}}
        (dest / "summary.md").write_text(summary_markdown(ordered))
    else:  # reproduce wrote it from this very summary
        shutil.copy2(src / "summary.md", dest / "summary.md")
    engines, configs = set(), {}
    for task in summary["tasks"]:
        (dest / task).mkdir(exist_ok=True)
        for name in ("results.csv", "config.json"):
            _copy(src / task / name, dest / task / name)
        configs[task] = json.loads((src / task / "config.json").read_text())
        engines.add(configs[task]["experiment"]["task"]["sim"]["engine"])
        if args.partial:
            copy_resume_state(src / task, dest / task, [r for r in summary.get("incomplete", []) if r["task"] == task])
    lines = [
        "# How this reproduction was made",
        "",
        "```bash",
        args.command,
        "```",
        "",
        f"- engine: {', '.join(sorted(engines))}",
        (
            f"- executor: {summary.get('executor')}, {summary.get('workers')} workers"
            if summary.get("executor")
            else "- summary: `--report`, from the rows the commands above stored (it runs nothing)"
        ),
    ]
    if args.wall:
        lines.append(f"- wall time: {args.wall}")
    lines += [
        "",
        "Every number in `summary.md`/`summary.json` is computed from the `results.csv` files here "
        "(a test recomputes them).",
        "",
        *computed_by(configs),
    ]
    if notes:
        lines += ["", NOTES, "", notes]
    (dest / "COMMAND.md").write_text("\n".join(lines) + "\n")
    if args.readme is not None:
        write_table(args.readme, summary, args.marker)
    for arm, seeds in carried.items():
        print(f"{arm}: bootstrap of seeds {', '.join(map(str, seeds))} carried over from {dest / 'summary.json'}")
    print(f"wrote {dest}")


def _rank(task: str) -> int:
    """Where ``task`` comes in the order reproduce runs the tasks (the suites' after the paper's)."""
    order = [t for names in (TASKS, *SUITE_TASKS.values()) for t in names]
    return order.index(task) if task in order else len(order)


def _copy(a: Path, b: Path) -> None:
    """Copy ``a`` to ``b``, unless they are one file (publishing a destination in place regenerates
    its COMMAND.md and README table from what it holds)."""
    if not (b.exists() and a.resolve() == b.resolve()):
        shutil.copy2(a, b)


# the versions COMMAND.md names, in this order (config.json's ``versions`` holds more)
VERSIONS = ("planboot", "mujoco", "pybullet", "torch", "stable_baselines3", "gymnasium_robotics", "numpy")


def computed_by(configs: dict[str, dict]) -> list[str]:
    """COMMAND.md's generated account of which code computed which arms: one bullet per group of
    arms that the same sessions computed, with the tasks it covers, from the tasks' ``config.json``
    (``configs``: task -> config). ``tests/experiments/test_published_reproduction.py`` checks that
    COMMAND.md holds exactly these lines."""
    groups: dict[tuple[str, str], list[str]] = {}
    started: dict[tuple[str, str], list[str]] = {}  # when each group's sessions began (per task directory)
    for task in sorted(configs, key=_rank):  # the same lines whatever order the caller read them in
        cfg = configs[task]
        carried = cfg.get("carried_arms") or {}
        own = [i for i in cfg.get("experiment", {}).get("inits", []) if i not in carried]
        first = cfg.get("provenance")
        runs = [{**first, "versions": cfg.get("versions")}] if first is not None else []
        runs += cfg.get("resumed", [])
        key = (", ".join(own), "; then resumed by ".join(_session(r) for r in runs) or "not recorded")
        groups.setdefault(key, []).append(task)
        started.setdefault(key, []).extend(str(r["started"]) for r in runs[:1] if r.get("started"))
        by_source: dict[str, list[str]] = {}
        for arm, c in carried.items():
            prov = c.get("provenance")
            # a config.json older than provenance records only the versions of the session that created
            # the directory, not of the one that added this arm: those are not named as this arm's
            how = (
                _session({**prov, "versions": c.get("versions")})
                if prov
                else "commit and versions not recorded (computed before runs recorded their provenance: see the notes)"
            )
            where = str(c["from"]).replace(task, "<task>")
            by_source.setdefault(f"carried from `{where}/` by `scripts/carry_arms.py`; {how}", []).append(arm)
        for text, arms in by_source.items():
            groups.setdefault((", ".join(arms), text), []).append(task)
    lines = ["## Which code computed which arms", "", "Generated from each task's `config.json`:", ""]
    for key, tasks in groups.items():
        when = sorted(started.get(key, []))
        began = (
            ""
            if not when
            else f"; first session started {when[0]}" + (f" to {when[-1]}" if when[-1] != when[0] else "")
        )
        lines.append(f"- {key[0]} ({', '.join(tasks)}): {key[1]}{began}")
    return lines


def _session(s: dict) -> str:
    git = s.get("git")
    commit = "no checkout" if git is None else f"commit `{git['commit'][:10]}`" + (" (dirty)" if git["dirty"] else "")
    return f"{commit}, CPU kind {kind_label(s['cpu'])}; {_versions(s.get('versions'))}"


def _versions(v: dict | None) -> str:
    v = v or {}
    return ", ".join(f"{k.replace('_', '-')} {v[k]}" for k in VERSIONS if k in v) or "versions not recorded"


def copy_resume_state(src: Path, dest: Path, unfinished: list[dict]) -> None:
    """Copy, from task directory ``src`` to ``dest``, the checkpoint of each ``unfinished`` run
    (the summary's ``incomplete`` entries) at its last stored row: what a resume goes on from.
    Finished runs are skipped on a resume, so theirs are not copied (an SAC run's is 30 MB)."""
    have, out = RunStore(src), RunStore(dest)
    last_of: dict[tuple[str, int], int] = {}
    for x in have.rows() if unfinished else ():  # read once, not once per run
        last_of[(x["init"], x["seed"])] = max(last_of.get((x["init"], x["seed"]), -1), x["iteration"])
    for r in unfinished:
        last = last_of.get((r["init"], r["seed"]))
        if last is None or not have.checkpoint_path(r["init"], r["seed"], last).exists():
            continue
        to = out.checkpoint_path(r["init"], r["seed"], last)
        to.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(have.checkpoint_path(r["init"], r["seed"], last), to)


def carry_bootstrap(summary: dict, old: dict) -> dict[str, list[int]]:
    """Fill, in ``summary`` (in place), each arm's ``bootstrap`` block with ``old``'s entries for
    the seeds it lists as ``missing`` (their demonstrations are not in the run directory). Returns
    the seeds carried over, per arm; they are also listed in the block's ``carried_over``."""
    carried = {}
    for name, task in summary["tasks"].items():
        for key, arm in task["arms"].items():
            new = arm.get("bootstrap")
            prev = ((old.get("tasks", {}).get(name) or {}).get("arms", {}).get(key) or {}).get("bootstrap")
            if not new or not new.get("missing") or not prev:
                continue
            have = {p["seed"]: p for p in prev["per_seed"]}
            seeds = [s for s in new["missing"] if s in have]
            if not seeds:
                continue
            new["per_seed"] = sorted(new["per_seed"] + [have[s] for s in seeds], key=lambda p: p["seed"])
            new["longer_than_horizon"] = new["longer_than_horizon"] + [
                e
                for e in prev.get("longer_than_horizon", [])
                if any(e["demo"].endswith(f" of seed {s}") for s in seeds)
            ]
            new["missing"] = [s for s in new["missing"] if s not in have]
            new["carried_over"] = seeds
            new.update(bootstrap_means(new["per_seed"]))
            carried[key] = seeds
    return carried


def write_table(readme: Path, summary: dict, marker: str = "reproduction-table") -> None:
    """Replace the lines between README's ``marker`` lines by ``results_table(summary)``."""
    text = readme.read_text()
    start, end = f"<!-- {marker} -->\n", f"<!-- /{marker} -->\n"
    if text.count(start) != 1 or text.count(end) != 1:
        raise SystemExit(f"{readme}: expected one {start.strip()} and one {end.strip()} line")
    head, rest = text.split(start)
    _, tail = rest.split(end)
    readme.write_text(head + start + results_table(summary) + end + tail)


if __name__ == "__main__":
    main()

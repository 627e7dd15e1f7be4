"""Measure ``planboot bench`` and ``planboot.exact``'s cost, and publish both into BENCHMARKS.md, generated.

    python scripts/publish_benchmarks.py measure OUT_DIR [--repeats N]
    python scripts/publish_benchmarks.py publish OUT_DIR [DOC] [--store DIR]

``measure`` runs ``planboot bench --json OUT_DIR/bench.json`` (a child process, with this process's
environment: the ``planboot`` it imports is the one measured), then the cost table of
``bench/blas_kernels.py`` (``cost``: ``planboot.exact`` against numpy's LAPACK/BLAS put back in its
place, interleaved, best of ``--repeats``),
and writes ``OUT_DIR/measure.json``: the commands, their wall times, the load average (1, 5 and 15
minutes, ``os.getloadavg``, as ``uptime`` prints it) at the start and at the end, the cost rows, and
``provenance`` and ``versions`` as a run's ``config.json`` records them (the git commit of the
checkout ``planboot`` is imported from, with its dirty flag, and the CPU kind).

``publish`` copies ``STORED`` to ``bench/results/`` (``--store`` for another directory) and writes
between DOC's (default ``BENCHMARKS.md``) marker lines (``<!-- NAME -->``, ``<!-- /NAME -->``) each
block of ``BLOCKS``, computed from the stored files alone, with the commands, the commit, the CPU
kind and the load under each; met or missed is computed from the measured figures and
``planboot.benchmarks.TARGETS``. ``tests/experiments/test_published_benchmarks.py`` regenerates every
block from the stored files and fails on any difference.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.util
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from publish_run import REPO, current_block, replace_block  # noqa: E402  (the marker-block helpers, shared)

from planboot import benchmarks  # noqa: E402
from planboot.cpu_kind import kind_label  # noqa: E402

STORE = REPO / "bench" / "results"
DOC = REPO / "BENCHMARKS.md"
STORED = ("bench.json", "measure.json")
BENCH_COMMAND = ["planboot", "bench", "--json", "bench.json"]


# -------------------------------------------------------------------------------------- measure


def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _blas_kernels():
    """This checkout's ``bench/blas_kernels.py`` (the harness; the code it times is the ``planboot`` imported)."""
    spec = importlib.util.spec_from_file_location("blas_kernels", REPO / "bench" / "blas_kernels.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def measure(out: Path, repeats: int) -> dict:
    from planboot.experiments.run_config import provenance, versions

    out.mkdir(parents=True, exist_ok=True)
    record = {"provenance": provenance(), "versions": versions(), "load_start": _load()}
    for dist in ("movement-primitives", "pyzmq"):  # the optional figures' packages (n/a without them)
        try:
            record["versions"][dist] = version(dist)
        except PackageNotFoundError:
            record["versions"][dist] = None
    cmd = [sys.executable, "-m", "planboot.cli", *BENCH_COMMAND[1:3], str(out / "bench.json")]
    t = time.perf_counter()
    subprocess.run(cmd, check=True)
    record["bench"] = {"command": shlex.join(BENCH_COMMAND), "wall_s": round(time.perf_counter() - t, 1)}
    record["measure_command"] = shlex.join(
        ["python", "scripts/publish_benchmarks.py", "measure", "OUT_DIR", "--repeats", str(repeats)]
    )
    record["load_after_bench"] = _load()
    t = time.perf_counter()
    rows = _blas_kernels().cost(repeats)
    record["exact_cost"] = {
        "command": f"python bench/blas_kernels.py --no-rows --repeats {repeats}",  # the table it prints under "cost"
        "repeats": repeats,
        "wall_s": round(time.perf_counter() - t, 1),
        "rows": [{"what": label, "exact_s": te, "numpy_s": tn} for label, te, tn in rows],
    }
    record["load_end"] = _load()
    record["finished"] = _now()
    (out / "measure.json").write_text(json.dumps(record, indent=1) + "\n")
    return record


# -------------------------------------------------------------------------------------- publish


def _read(stored: Path) -> tuple[dict, dict]:
    return tuple(json.loads((stored / name).read_text()) for name in STORED)


# each block's span of the measurement: (its command's record, the load before it, the load after it)
SPANS = {
    "bench": ("bench", "load_start", "load_after_bench"),
    "exact_cost": ("exact_cost", "load_after_bench", "load_end"),
}
LABELS = {"bench": "`{command}`", "exact_cost": "the cost table of `{command}`"}


def provenance_line(m: dict, which: str, cpus: int | None) -> str:
    """The line under a block: its command and wall time, the commit, the CPU kind, the load average
    before and after that command, and where it is generated from."""
    key, before, after = SPANS[which]
    git = m["provenance"]["git"]
    commit = "no checkout" if git is None else f"`{git['commit'][:10]}`" + (" (dirty)" if git["dirty"] else "")
    loads = " to ".join(" ".join(f"{x:.2f}" for x in m[k]) for k in (before, after))
    return (
        f"Command: {LABELS[which].format(command=m[key]['command'])}, run by "
        f"`scripts/publish_benchmarks.py measure` ({m[key]['wall_s']:.0f} s); commit {commit}; "
        f"CPU kind: {kind_label(m['provenance']['cpu'])}; load average (1, 5, 15 min) {loads} "
        f"on {cpus or 'an unrecorded number of'} cores; measured {m['provenance']['started'][:10]}; "
        "generated from `bench/results/` by `scripts/publish_benchmarks.py`."
    )


def _fmt(v, spec: str) -> str:
    return "n/a" if v is None else format(v, spec)


def _target(key: str, v, smaller: bool = False) -> tuple[str, str]:
    t = benchmarks.TARGETS[key]
    return (f"≤ {t}" if smaller else f"≥ {t}"), benchmarks.meets(v, t, smaller)


def figures_rows(r: dict) -> list[tuple[str, str, str, str]]:
    """(key, figure, target, met) for each figure of ``planboot bench``'s JSON, targets from
    ``benchmarks.TARGETS``: what ``planboot bench`` prints, in a Markdown table."""
    rows = [
        ("`engine_steps_per_s` (drawer, the states the env steps)", _fmt(r["engine_steps_per_s"], ".0f"), "", ""),
        ("`engine_idle_scene_steps_per_s` (nothing moving)", _fmt(r["engine_idle_scene_steps_per_s"], ".0f"), "", ""),
        (
            "`env_physics_steps_per_s` (DMP rollouts in the drawer env)",
            _fmt(r["env_physics_steps_per_s"], ".0f"),
            "",
            "",
        ),
        ("`env_ratio`", _fmt(r["env_ratio"], ".2f"), *_target("env_ratio", r["env_ratio"])),
        (
            "`rollout_speedup_2_workers` (one update's rollouts)",
            _fmt(r["rollout_speedup_2_workers"], ".2f"),
            *_target("rollout_speedup_2_workers", r["rollout_speedup_2_workers"]),
        ),
    ]
    for name, v in r["plan_seconds"].items():
        rows.append((f"`plan_seconds[{name}]`", _fmt(v, ".2f"), *_target("plan_seconds", v, smaller=True)))
    for name, v in r["learning_overhead_fraction"].items():
        if name == "microwave":  # an MLP task: the target is the DMP tasks'
            rows.append((f"`learning_overhead_fraction[{name}]` (MLP)", _fmt(v, ".3f"), "", ""))
        else:
            rows.append(
                (
                    f"`learning_overhead_fraction[{name}]` (DMP)",
                    _fmt(v, ".3f"),
                    *_target("learning_overhead_fraction", v, smaller=True),
                )
            )
    v = r["dmp_vs_movement_primitives"]
    rows.append(
        (
            "`dmp_vs_movement_primitives` (20 samples, 7 joints, 32 basis)",
            _fmt(v, ".1f"),
            *_target("dmp_vs_movement_primitives", v),
        )
    )
    for key, spec in (("mujoco_engine_steps_per_s", ".0f"), ("mujoco_vs_bullet_engine", ".2f")):
        for c, x in (r[key] or {}).items():
            rows.append((f"`{key}[{c}]` (drawer)", _fmt(x, spec), "", ""))
    for key in ("mujoco_vs_bullet_env", "mujoco_env_ratio"):
        for task, per in (r[key] or {}).items():
            for c, x in per.items():
                rows.append((f"`{key}[{task},{c}]`", _fmt(x, ".2f"), *_target(key, x)))
    rows.append(("`kitchen_env_ratio`", _fmt(r.get("kitchen_env_ratio"), ".2f"), "", ""))
    rows.append(("`metaworld_env_ratio`", _fmt(r.get("metaworld_env_ratio"), ".2f"), "", ""))
    for key in ("robot_local_vs_direct", "robot_tcp_vs_local"):
        rows.append((f"`{key}`", _fmt(r.get(key), ".3f"), "", ""))
    return rows


def table(head: tuple[str, ...], rows) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    return "\n".join(lines + ["| " + " | ".join(row) + " |" for row in rows])


def figures_block(stored: Path) -> str:
    r, m = _read(stored)
    body = table(("key", "figure", "target", ""), figures_rows(r))
    notes = [f"`{k}`: {v}" for k, v in sorted(r.items()) if k.endswith("_note")]
    extra = f"\n\nNot measured: {'; '.join(notes)}." if notes else ""
    return f"{body}{extra}\n\n{provenance_line(m, 'bench', r['machine']['cpus'])}\n"


def parts_block(stored: Path) -> str:
    """The times and rates the ratios are made of, from the same JSON."""
    r, m = _read(stored)
    rows = [
        (
            "one update's rollouts, 1 process / 2 workers, s",
            f"{r['rollout_serial_s']:.2f} / {r['rollout_2_workers_s']:.2f}",
        ),
    ]
    if r.get("dmp_planboot_s") is not None:
        rows.append(
            (
                "20 DMP samples: planboot / movement_primitives, s",
                f"{r['dmp_planboot_s']:.3f} / {r['dmp_movement_primitives_s']:.3f}",
            )
        )
    if r.get("kitchen_env_ratio") is not None:
        rows.append(
            (
                "kitchen env steps/s: planboot's / the suite's bare",
                f"{r['kitchen_env_steps_per_s']:.0f} / {r['kitchen_suite_steps_per_s']:.0f}",
            )
        )
    if r.get("metaworld_env_ratio") is not None:
        rows.append(
            (
                "Meta-World env steps/s: planboot's / the suite's bare",
                f"{r['metaworld_env_steps_per_s']:.0f} / {r['metaworld_suite_steps_per_s']:.0f}",
            )
        )
    for task, d in (r.get("mujoco_side_by_side") or {}).items():
        for c in ("mesh", "primitive"):
            rows.append(
                (
                    f"{task}, MuJoCo {c}: whole rollout over PyBullet's (`vs_bullet_rollout`), `rollout_ratio`",
                    f"{d[c]['vs_bullet_rollout']:.2f}, {d[c]['rollout_ratio']:.2f}",
                )
            )
        rows.append((f"{task}, PyBullet: `rollout_ratio`", f"{d['bullet']['rollout_ratio']:.2f}"))
    return f"{table(('what', 'measured'), rows)}\n\n{provenance_line(m, 'bench', r['machine']['cpus'])}\n"


STAGES = (  # (row, key of MujocoEngine.breakdown's us_per_step): µs per physics step
    ("`mj_step`", "mj_step"),
    ("position stage (kinematics, inertia, collision, making constraints)", "position"),
    ("of which collision", "of which collision"),
    ("velocity stage", "velocity"),
    ("actuation and acceleration", "actuation and acceleration"),
    ("constraint solver", "constraint solver"),
    ("integration", "integration"),
)
COUNTS = (  # (row, key of MujocoEngine.breakdown, format): per physics step
    ("solver iterations", "solver_iterations_per_step", ".2f"),
    ("line-search evaluations", "line_search_evaluations_per_step", ".1f"),
    ("constraint rows", "constraint_rows_per_step", ".1f"),
    ("contacts", "contacts_per_step", ".2f"),
)


def breakdown_block(stored: Path) -> str:
    """``mujoco_breakdown``: where MuJoCo's time goes in one drawer and one t-ball rollout, µs and
    counts per physics step, and each task's contacts per step by pair of geoms."""
    r, m = _read(stored)
    per = r.get("mujoco_breakdown")
    if not per:
        return f"Not measured (no MuJoCo).\n\n{provenance_line(m, 'bench', r['machine']['cpus'])}\n"
    tasks = list(per)
    rows = [(f"{label}, µs", *(f"{per[t]['us_per_step'][key]:.1f}" for t in tasks)) for label, key in STAGES]
    rows += [(label, *(format(per[t][key], spec) for t in tasks)) for label, key, spec in COUNTS]
    head = ("per physics step", *(f"{t} ({per[t]['collision']})" for t in tasks))
    pairs = [(t, pair, f"{n:.3f}") for t in tasks for pair, n in per[t]["contacts_per_step_by_pair"].items()]
    return (
        f"{table(head, rows)}\n\n{table(('task', 'contact pair', 'per physics step'), pairs)}\n\n"
        f"{provenance_line(m, 'bench', r['machine']['cpus'])}\n"
    )


def cost_block(stored: Path) -> str:
    """``planboot.exact`` against numpy's LAPACK/BLAS in its place: seconds per call and their ratio."""
    r, m = _read(stored)
    c = m["exact_cost"]
    rows = [
        (x["what"], f"{x['exact_s']:.5f}", f"{x['numpy_s']:.5f}", f"{x['exact_s'] / x['numpy_s']:.2f}")
        for x in c["rows"]
    ]
    head = ("what", "planboot.exact, s", "numpy LAPACK/BLAS, s", "exact / numpy")
    return f"{table(head, rows)}\n\nBest of {c['repeats']} per side, interleaved. {provenance_line(m, 'exact_cost', r['machine']['cpus'])}\n"


BLOCKS = {
    "bench-figures": figures_block,
    "bench-parts": parts_block,
    "bench-mujoco-breakdown": breakdown_block,
    "bench-exact-cost": cost_block,
}


def store(out: Path, dest: Path) -> Path:
    if out.resolve() == dest.resolve():
        return dest
    missing = [n for n in STORED if not (out / n).is_file()]
    if missing:
        raise SystemExit(f"{out}: not a finished measurement (no {', '.join(missing)})")
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    for name in STORED:
        shutil.copy2(out / name, dest / name)
    return dest


def problems(text: str, stored: Path) -> list[str]:
    """Where ``text``'s blocks differ from what ``stored`` generates ([] when none does)."""
    out = []
    for name, fn in BLOCKS.items():
        got, want = current_block(text, name), fn(stored)
        if got is None:
            out.append(f"no single <!-- {name} --> ... <!-- /{name} --> pair")
        elif got != want:
            wrong = [f"{a!r} published, {b!r} generated" for a, b in zip(got.splitlines(), want.splitlines()) if a != b]
            out.append(f"{name}: " + " / ".join(wrong[:3] or ["line count"]))
    return out


def publish(text: str, stored: Path) -> str:
    for name, fn in BLOCKS.items():
        text = replace_block(text, name, fn(stored))
    return text


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    me = sub.add_parser("measure", help="run planboot bench and the cost table into OUT_DIR")
    me.add_argument("out", type=Path)
    me.add_argument("--repeats", type=int, default=5, help="the cost table's repeats (blas_kernels.py's default 5)")
    pu = sub.add_parser("publish", help="store OUT_DIR's files and write DOC's blocks from them")
    pu.add_argument("out", type=Path)
    pu.add_argument("doc", type=Path, nargs="?", default=DOC)
    pu.add_argument("--store", type=Path, default=STORE)
    args = ap.parse_args()
    if args.cmd == "measure":
        measure(args.out, args.repeats)
        print(f"wrote {args.out}/bench.json and measure.json")
        return
    stored = store(args.out, args.store)
    args.doc.write_text(publish(args.doc.read_text(), stored))
    print(f"wrote {args.doc} ({', '.join(BLOCKS)}) from {stored}")


if __name__ == "__main__":
    main()

"""MuJoCo against PyBullet (issue 15): ``planboot bench``'s MuJoCo keys alone, MuJoCo's breakdown,
and each task's planner demo executed on both engines (README, "Two engines").

    python bench/mujoco_vs_bullet.py [--quick] [--json out.json]

The measurements are ``planboot.benchmarks``' (``mujoco_vs_bullet``, ``demo_outcomes``; what
each key means is in that module's docstring); this only prints them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from planboot import benchmarks


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 rollouts, 3 repeats")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = ap.parse_args(argv)
    from planboot.planning.ompl_planner import quiet_ompl

    quiet_ompl()
    r = benchmarks.mujoco_vs_bullet(args.quick)
    if r["mujoco_vs_bullet_env"] is None:
        raise SystemExit(r["mujoco_note"])
    print("\n".join(f"{a}  {b}  {c}  {d}".rstrip() for a, b, c, d in benchmarks.mujoco_rows(r)))
    for name, row in r["mujoco_side_by_side"].items():
        print(
            f"{name}, physics steps/s (engine / env / whole rollout): "
            + "; ".join(
                f"{label} {v['engine_steps_per_s']:.0f} / {v['env_physics_steps_per_s']:.0f} / "
                f"{v['rollout_physics_steps_per_s']:.0f}, final q_O {v['mean_final_q_object']:.3f}"
                for label, v in row.items()
                if isinstance(v, dict)
            )
        )
    for name, b in r["mujoco_breakdown"].items():
        print(
            f"breakdown {name} (µs per physics step): "
            + ", ".join(f"{k} {v:.2f}" for k, v in b["us_per_step"].items())
            + f"; per step: solver iterations {b['solver_iterations_per_step']:.2f}, line-search evaluations "
            f"{b['line_search_evaluations_per_step']:.1f}, rows {b['constraint_rows_per_step']:.1f}, contacts "
            f"{b['contacts_per_step']:.2f} ({', '.join(f'{k} {v:.2f}' for k, v in b['contacts_per_step_by_pair'].items())})"
        )
    r["demo_execution"] = benchmarks.demo_outcomes()
    for name, row in r["demo_execution"].items():
        print(
            f"demo {name}: "
            + ", ".join(f"{key} {v:+.4f}" if isinstance(v, float) else f"{key} {v}" for key, v in row.items())
        )
    if args.json:
        benchmarks.write_json(r, args.json)
    return r


if __name__ == "__main__":
    main()

"""planboot bench: the table it prints and its argument checks (speed itself is measured by the
benchmark job, never asserted by a test)."""

import subprocess
import sys

from planboot.benchmarks import format_table

FIGURES = {"engine_steps_per_s": 16699.4, "env_physics_steps_per_s": 13211.4, "env_ratio": 0.7911,
           "rollout_speedup_2_workers": 1.66, "plan_seconds": {"drawer": 0.44, "microwave": 1.17, "tball": 1.43},
           "learning_overhead_fraction": {"drawer": 0.173, "microwave": 0.578, "tball": 0.266},
           "dmp_vs_movement_primitives": None}


def test_table_compares_each_figure_with_its_target():
    lines = format_table(FIGURES).splitlines()
    row = {line.split()[0]: line.split()[1:] for line in lines}
    assert row["env_ratio"] == ["0.79", ">=", "0.7", "meets"]
    assert row["rollout_speedup_2_workers"] == ["1.66", ">=", "1.7", "misses"]
    assert row["plan_seconds[drawer]"][-1] == "meets" and row["plan_seconds[tball]"][-1] == "misses"
    assert row["learning_overhead_fraction[microwave]"] == ["0.578", "(MLP)"]
    assert row["dmp_vs_movement_primitives"] == ["n/a", ">=", "5", "n/a"]


def test_bench_json_must_be_a_json_file(tmp_path):
    r = subprocess.run([sys.executable, "-m", "planboot.cli", "bench", "--json", str(tmp_path / "b.txt")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--json" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "b.txt").exists()

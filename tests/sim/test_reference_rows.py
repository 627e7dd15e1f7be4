"""The engine seam changed no number: tiny runs give the rows the code gave before it existed.

The reference files (``tests/data/reference_rows/*.csv``) are the ``results.csv`` of
``planboot run TASK --init planner,random --seeds 1 --iterations 2 --rollouts 3 --executor serial``
written at the branch point of issue 15, when the env still built PyBullet's ``World`` itself.
Here the same experiment runs through ``make_engine`` (``[sim] engine = "bullet"``) and the rows
must be the same text, every digit of every float: on the DMP tasks (numpy), against the reference
rows of a machine of this kind (:func:`reference_dir`: numpy's BLAS kernels differ with the CPU). The microwave's MLP runs
on torch, whose MKL picks its kernels by the CPU (AVX-512 on this machine's AMD EPYC, not on the one
that wrote the reference; ``MKL_CBWR`` does not bring them together): its floats differ in the 12th
digit at iteration 0, which the random arm's updates amplify to 1e-6 by iteration 2. There the
rows are compared to those bounds (the integers and booleans exactly); on one machine they are
bit for bit (``test_ppb``, ``test_microwave``: resume, executors and worker counts).
"""

import csv
import io
from pathlib import Path

import pytest

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.tasks.spec import load_task

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "reference_rows"


def reference_dir() -> Path:
    """The reference rows of this machine's kind: numpy's BLAS (OpenBLAS, DYNAMIC_ARCH) picks its
    kernels by the CPU, and an AVX-512 kernel's sums differ from an AVX2 one's in the last bit,
    which the contact dynamics and the search amplify (iteration 2: 0.3-4 % on the drawer and the
    t-ball). The files at the top were written on an AVX-512 machine; ``avx2/`` by the same command
    at the same code on an AVX2-only machine (an AMD EPYC without AVX-512). Which kind this machine
    is, numpy's public dispatch report says: whether any of its loops runs on an AVX-512 target here
    (``X86_V4`` and up; older releases name them ``AVX512F``, ``AVX512_SKX`` and the like). Not one
    loop's: ``add`` has no AVX-512 target, and runs on ``X86_V3`` on either kind."""
    from numpy.lib.introspect import opt_func_info

    current = {v["current"] for f in opt_func_info().values() for v in f.values()}
    avx512 = any(c.startswith(("X86_V4", "AVX512")) for c in current)
    return REFERENCE if avx512 else REFERENCE / "avx2"


@pytest.mark.parametrize("name", ["drawer", "tball", "microwave"])
def test_rows_equal_the_branch_point_rows(name, tmp_path):
    task = load_task(name)
    assert task.sim.engine == "bullet"
    exp = make_experiment(task, ["planner", "random"], seeds=1, iterations=2, rollouts=3)
    run_experiment(exp, tmp_path, workers=1, executor="serial", log=lambda *a: None)
    got, ref = (tmp_path / "results.csv").read_text(), (reference_dir() / f"{name}.csv").read_text()
    if task.policy == "dmp":
        assert got == ref
        return
    rows, refs = [list(csv.DictReader(io.StringIO(t))) for t in (got, ref)]
    assert [(r["init"], r["seed"], r["iteration"], r["episodes"], r["success"]) for r in rows] == \
           [(r["init"], r["seed"], r["iteration"], r["episodes"], r["success"]) for r in refs]
    for r, q in zip(rows, refs):
        assert float(r["return"]) == pytest.approx(float(q["return"]), rel=1e-6)
        assert float(r["normalized_return"]) == pytest.approx(float(q["normalized_return"]), abs=1e-5)
        assert float(r["object_final"]) == pytest.approx(float(q["object_final"]), abs=1e-8)


def test_reference_dir_follows_the_cpu(monkeypatch):
    """The helper itself: an AVX-512 target in any of numpy's loops picks the top files, none picks
    ``avx2/`` (whatever ``add`` says); on Linux, its answer agrees with the CPU's own flags; and the
    two kinds hold the same tasks."""
    import numpy.lib.introspect as introspect

    def report(*targets):
        return {f"f{i}": {"float64": {"current": t, "available": [t]}} for i, t in enumerate(targets)}

    for targets, want in [(("X86_V3", "X86_V4"), REFERENCE), (("X86_V3", "AVX512_SKX"), REFERENCE),
                          (("X86_V3", "X86_V2"), REFERENCE / "avx2"), ((), REFERENCE / "avx2")]:
        monkeypatch.setattr(introspect, "opt_func_info", lambda *a, _r=report(*targets), **k: _r)
        assert reference_dir() == want, targets
    monkeypatch.undo()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        flags = {w for ln in cpuinfo.read_text().splitlines() if ln.startswith("flags") for w in ln.split()}
        assert reference_dir() == (REFERENCE if "avx512f" in flags else REFERENCE / "avx2")
    assert sorted(p.name for p in REFERENCE.glob("*.csv")) == sorted(p.name for p in (REFERENCE / "avx2").glob("*.csv"))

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
import os
import sys
from pathlib import Path

import pytest
from cpu_kind import numpy_avx512, openblas_core

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.tasks.spec import load_task

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "reference_rows"


# (numpy's loops on AVX-512, OpenBLAS's kernel set) -> the reference rows written on that kind
KINDS = {
    (True, "SkylakeX"): REFERENCE,
    (False, "Haswell"): REFERENCE / "avx2",
    (True, "Haswell"): REFERENCE / "avx512-openblas-haswell",
}


def reference_dir() -> Path:
    """The reference rows of this machine's kind. Two things pick the last bits of the DMP tasks'
    floats, which the contact dynamics and the search amplify (iteration 2: 0.3-4 % on the drawer
    and the t-ball): numpy's own loops, which dispatch on the CPU (:func:`numpy_avx512`), and numpy's
    BLAS (OpenBLAS, DYNAMIC_ARCH), whose kernel set is the CPU's best unless ``OPENBLAS_CORETYPE``
    names another (:func:`openblas_core`). The files at the top were written with both on AVX-512
    (SkylakeX); ``avx2/`` on an AVX2-only machine (Haswell); ``avx512-openblas-haswell/`` on an
    AVX-512 machine whose environment sets ``OPENBLAS_CORETYPE=Haswell``. Another kind has none:
    the test skips, naming it."""
    kind = (numpy_avx512(), openblas_core())
    if kind not in KINDS:
        pytest.skip(f"no reference rows for numpy AVX-512 = {kind[0]}, OpenBLAS {kind[1]}")
    return KINDS[kind]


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
    assert [(r["init"], r["seed"], r["iteration"], r["episodes"], r["success"]) for r in rows] == [
        (r["init"], r["seed"], r["iteration"], r["episodes"], r["success"]) for r in refs
    ]
    for r, q in zip(rows, refs):
        assert float(r["return"]) == pytest.approx(float(q["return"]), rel=1e-6)
        assert float(r["normalized_return"]) == pytest.approx(float(q["normalized_return"]), abs=1e-5)
        assert float(r["object_final"]) == pytest.approx(float(q["object_final"]), abs=1e-8)


def test_reference_dir_follows_the_cpu(monkeypatch):
    """The helper itself: an AVX-512 target in any of numpy's loops and OpenBLAS's kernel set pick
    the files (whatever ``add`` says); on Linux, numpy's answer agrees with the CPU's own flags; and
    every kind holds the same tasks."""
    import numpy.lib.introspect as introspect

    def report(*targets):
        return {f"f{i}": {"float64": {"current": t, "available": [t]}} for i, t in enumerate(targets)}

    here = sys.modules[__name__]
    for targets, core, want in [
        (("X86_V3", "X86_V4"), "SkylakeX", REFERENCE),
        (("X86_V3", "AVX512_SKX"), "SkylakeX", REFERENCE),
        (("X86_V3", "X86_V4"), "Haswell", REFERENCE / "avx512-openblas-haswell"),
        (("X86_V3", "X86_V2"), "Haswell", REFERENCE / "avx2"),
        ((), "Haswell", REFERENCE / "avx2"),
    ]:
        monkeypatch.setattr(introspect, "opt_func_info", lambda *a, _r=report(*targets), **k: _r)  # noqa: B008
        monkeypatch.setattr(here, "openblas_core", lambda _c=core: _c)
        assert reference_dir() == want, (targets, core)
    monkeypatch.undo()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        flags = {w for ln in cpuinfo.read_text().splitlines() if ln.startswith("flags") for w in ln.split()}
        assert numpy_avx512() == ("avx512f" in flags)
    core = os.environ.get("OPENBLAS_CORETYPE")
    if core and openblas_core() is not None:
        assert openblas_core().lower() == core.lower()
    names = {d: sorted(p.name for p in d.glob("*.csv")) for d in KINDS.values()}
    assert all(n == ["drawer.csv", "microwave.csv", "tball.csv"] for n in names.values()), names

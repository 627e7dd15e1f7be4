"""The engine seam changed no number: tiny runs give the rows the code gave before it existed.

The reference files (``tests/data/reference_rows/*.csv``) are the ``results.csv`` of
``planboot run TASK --init planner,random --seeds 1 --iterations 2 --rollouts 3 --executor serial``
(their history: ``tests/data/reference_rows/README.md``). Here the same experiment runs through
``make_engine`` (``[sim] engine = "bullet"``) and the rows must be the same text, every digit of every
float, on the DMP tasks, whatever the CPU: their path runs no BLAS/LAPACK kernel and none of numpy's
CPU-dispatched transcendental loops (``planboot.exact``), so one file holds for every kind, and
:func:`test_dmp_rows_do_not_follow_numpys_dispatch` runs the drawer again with numpy's loops held to
the targets of an AVX2-only CPU. The microwave's MLP runs on torch, whose MKL picks its kernels by
the CPU (``MKL_CBWR`` does not bring them together): its floats differ in the 12th digit at iteration
0, which the random arm's updates amplify to 1e-6 by iteration 2. There the rows are compared with
the reference of this machine's kind (:func:`reference_dir`) to those bounds (the integers and
booleans exactly); on one machine they are bit for bit (``test_ppb``, ``test_microwave``: resume,
executors and worker counts).
"""

import csv
import io
import os
import subprocess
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
    """The MLP task's reference rows of this machine's kind: torch's MKL picks its kernels by the
    CPU, and the demos' IK once ran on numpy's BLAS, whose kind is two things: numpy's own loops,
    which dispatch on the CPU (:func:`numpy_avx512`), and OpenBLAS (DYNAMIC_ARCH), whose kernel set
    is the CPU's best unless ``OPENBLAS_CORETYPE`` names another (:func:`openblas_core`). The file at
    the top was written with both on AVX-512 (SkylakeX); ``avx2/`` on an AVX2-only machine
    (Haswell); ``avx512-openblas-haswell/`` on an AVX-512 machine whose environment sets
    ``OPENBLAS_CORETYPE=Haswell``. Another kind has none: the test skips, naming it."""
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
    got = (tmp_path / "results.csv").read_text()
    if task.policy == "dmp":
        assert got == (REFERENCE / f"{name}.csv").read_text()
        return
    ref = (reference_dir() / f"{name}.csv").read_text()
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
    assert names.pop(REFERENCE) == ["drawer.csv", "microwave.csv", "tball.csv"]
    assert all(n == ["microwave.csv"] for n in names.values()), names


# numpy's AVX-512 targets, off: what numpy's loops run on an AVX2-only CPU
NO_AVX512 = "X86_V4 AVX512_ICL AVX512_SPR"


def test_dmp_rows_do_not_follow_numpys_dispatch(tmp_path):
    """Forces the other kernels numpy can run here: a child process whose numpy loops are held off
    their AVX-512 targets (``NPY_DISABLE_CPU_FEATURES``, numpy's dispatch on an AVX2-only CPU, whose
    ``exp``/``log``/``arccos`` round differently in the last bit) gives the drawer's rows, the same
    text. OpenBLAS's kernel set is not forced: a test may not set ``OPENBLAS_CORETYPE`` (older
    OpenBLAS builds compute wrong results under some), so ``bench/blas_kernels.py`` runs that check
    per command; the DMP path computes its sums and factorisations in ``planboot.exact``, whose
    agreement with LAPACK's is ``tests/test_exact.py``."""
    if not numpy_avx512():
        pytest.skip("numpy's loops run no AVX-512 target here: this machine is the AVX2 kind itself")
    out = tmp_path / "run"
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": NO_AVX512}
    code = (
        "import sys; from planboot.cpu_kind import numpy_avx512; from planboot.cli import main; "
        "assert not numpy_avx512(), 'numpy still runs AVX-512 targets'; sys.exit(main(sys.argv[1:]))"
    )
    args = ["run", "drawer", "--init", "planner,random", "--seeds", "1", "--iterations", "2"]
    args += ["--rollouts", "3", "--executor", "serial", "--out", str(out)]
    proc = subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "results.csv").read_text() == (REFERENCE / "drawer.csv").read_text()

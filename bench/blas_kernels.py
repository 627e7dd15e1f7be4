"""numpy's BLAS kernels and the DMP tasks' numbers (issue 32): which operations give other bits under
OpenBLAS's Haswell and SkylakeX kernel sets, whether the reference rows do, and what the BLAS-free
replacements (``planboot.exact``) cost.

    python bench/blas_kernels.py [--no-rows] [--numpy-x86-v3] [--repeats N]

numpy's bundled OpenBLAS (DYNAMIC_ARCH) runs the kernel set ``OPENBLAS_CORETYPE`` names, else the
CPU's best. A test may not set that variable; this script sets it in child processes only, one
child per kernel set (``OPENBLAS_L2_SIZE`` removed), each printing hashes of the same computations
on the same inputs: numpy/scipy operations, ``planboot.exact``'s, and the ``results.csv`` of
``planboot run TASK --init planner,random --seeds 1 --iterations 2 --rollouts 3 --executor serial``
for the drawer and the t-ball (``tests/sim/test_reference_rows.py``). ``--numpy-x86-v3`` adds two
children whose numpy loops are kept off their AVX-512 targets (``NPY_DISABLE_CPU_FEATURES``), which
is what numpy runs on an AVX2-only CPU: their ``exp``, ``log``, ``expm1`` (and ``arccos``, ``power``...)
differ from the AVX-512 targets' in the last bit; the DMP path uses ``planboot.exact.exp`` and
libm's scalar ``math.acos``/``atan2``/``sin`` instead, so the rows do not.

The cost is measured in this process, side by side and interleaved: the search's update (PI²-CMA
``ask`` + ``tell`` on the drawer's blocks), a DMP fit, a DMP rollout and an IK solve, each with
``planboot.exact`` and with numpy's LAPACK/BLAS put back in its place (the ``_numpy_back`` shims).
No number is asserted: the table is printed.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import hashlib
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

NO_AVX512 = "X86_V4 AVX512_ICL AVX512_SPR"


def _h(a) -> str:
    return hashlib.sha256(np.ascontiguousarray(np.asarray(a, dtype=float)).tobytes()).hexdigest()[:12]


def openblas_core() -> str | None:
    """The kernel set numpy's OpenBLAS runs (as ``tests/cpu_kind.py`` reads it)."""
    for so in glob.glob(os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs", "*openblas*")):
        lib = ctypes.CDLL(so)
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            f = getattr(lib, name, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                return f().decode()
    return None


def numpy_avx512() -> bool:
    from numpy.lib import introspect  # numpy >= 2.0 only; the report is this script's output

    current = {v["current"] for f in introspect.opt_func_info().values() for v in f.values()}
    return any(c.startswith(("X86_V4", "AVX512")) for c in current)


def op_hashes() -> dict[str, str]:
    """The same inputs through numpy's BLAS/LAPACK, scipy's, numpy's own loops and planboot.exact."""
    from scipy.interpolate import make_interp_spline  # scipy: its own OpenBLAS (gbsv)

    from planboot import exact
    from planboot.policies.dmp import _interp_spline

    rng = np.random.default_rng(0)
    out = {}
    for n in (6, 32):
        a = rng.standard_normal((n, n))
        spd = a @ a.T + np.eye(n)
        low_rank = a[:, :3] @ a[:, :3].T  # like the search's covariance: rank K = 3
        v = rng.standard_normal(n)
        out[f"numpy  v @ A        n={n}"] = _h(v @ a)
        out[f"numpy  A @ B        n={n}"] = _h(a @ a)
        out[f"numpy  linalg.norm  n={n}"] = _h(np.linalg.norm(v))
        out[f"numpy  linalg.solve n={n}"] = _h(np.linalg.solve(spd, v))
        out[f"numpy  linalg.eigh  n={n} rank 3"] = _h(np.linalg.eigh(low_rank)[1])
        out[f"numpy  slogdet      n={n}"] = _h(np.linalg.slogdet(spd)[1])
        out[f"numpy  einsum       n={n}"] = _h(np.einsum("ij,jk->ik", a, a))
        out[f"exact  matmul v @ A n={n}"] = _h(exact.matmul(v, a))
        out[f"exact  matmul A @ B n={n}"] = _h(exact.matmul(a, a))
        out[f"exact  norm         n={n}"] = _h(exact.norm(v))
        out[f"exact  solve_spd    n={n}"] = _h(exact.solve_spd(spd, v))
        out[f"exact  eigh         n={n} rank 3"] = _h(exact.eigh(low_rank)[1])
        out[f"numpy  cholesky     n={n}"] = _h(np.linalg.cholesky(spd))
        out[f"exact  cholesky     n={n}"] = _h(exact.cholesky(spd))
    x = np.linspace(-5.0, 5.0, 10001)
    for f in ("exp", "log", "expm1", "sin", "cos"):
        out[f"numpy  {f} (own loop)"] = _h(getattr(np, f)(np.abs(x) if f == "log" else x))
    out["exact  exp"] = _h(exact.exp(x))
    t = np.cumsum(rng.uniform(0.5, 1.5, 499)) / 240.0
    y = np.cumsum(rng.standard_normal((499, 7)), axis=0) / 100.0
    out["scipy  make_interp_spline k=5"] = _h(make_interp_spline(t, y, k=5).c)
    out["dmp    _interp_spline k=5"] = _h(_interp_spline(t, y, 5).c)
    return out


def row_hashes(tasks=("drawer", "tball")) -> dict[str, str]:
    from planboot.experiments.runner import make_experiment, run_experiment
    from planboot.planning.ompl_planner import quiet_ompl
    from planboot.tasks.spec import load_task

    quiet_ompl()
    out = {}
    for name in tasks:
        exp = make_experiment(load_task(name), ["planner", "random"], seeds=1, iterations=2, rollouts=3)
        with tempfile.TemporaryDirectory() as d:
            run_experiment(exp, Path(d), workers=1, executor="serial", log=lambda *a: None)
            text = (Path(d) / "results.csv").read_text()
        out[f"rows   {name}"] = hashlib.sha256(text.encode()).hexdigest()[:12]
        out[f"rows   {name} last"] = text.strip().splitlines()[-1]
    return out


def child(rows: bool) -> None:
    report = {"core": openblas_core(), "numpy_avx512": numpy_avx512(), "hashes": op_hashes()}
    if rows:
        report["hashes"].update(row_hashes())
    print(json.dumps(report))


def kinds(numpy_x86_v3: bool) -> list[tuple[str, dict[str, str]]]:
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")}
    out = []
    for v3 in (False, True) if numpy_x86_v3 else (False,):
        for core in ("Haswell", "SkylakeX"):
            env = dict(base, OPENBLAS_CORETYPE=core)
            if v3:
                env["NPY_DISABLE_CPU_FEATURES"] = NO_AVX512
            out.append((f"{core}{', numpy X86_V3' if v3 else ''}", env))
    return out


# ------------------------------------------------------------------------------------------- cost


class _numpy_back:
    """Stand-ins for planboot.exact that call numpy's LAPACK/BLAS again (the code before it)."""

    matmul = staticmethod(np.matmul)
    eigh = staticmethod(np.linalg.eigh)
    cholesky = staticmethod(np.linalg.cholesky)
    exp = staticmethod(np.exp)
    solve_spd = staticmethod(np.linalg.solve)
    norm = staticmethod(lambda x: float(np.linalg.norm(x)))


def _search_before():
    """The patches that put PI²-CMA's code before planboot.exact back: LAPACK's eigh of the whole
    block for the samples' factor and for the clamp (no Cholesky, no K x K eigenproblem)."""
    from planboot.search import pi2cma

    clamp = pi2cma.clamp_covariance

    def sqrt_psd(cov):
        lam, vec = np.linalg.eigh(0.5 * (cov + cov.T))
        return vec * np.sqrt(np.clip(lam, 0.0, None))

    def clamp_full(cov, d0, floor, ceiling, factor=None):
        return clamp(cov, d0, floor, ceiling)

    return [(pi2cma, "exact", _numpy_back), (pi2cma, "_sqrt_psd", sqrt_psd), (pi2cma, "clamp_covariance", clamp_full)]


def _interleaved(fns: dict[str, callable], repeats: int) -> dict[str, float]:
    """Best-of-``repeats`` seconds per call of each, alternating so load drifts hit both alike."""
    best = {k: np.inf for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.perf_counter()
            f()
            best[k] = min(best[k], time.perf_counter() - t0)
    return best


def cost(repeats: int) -> list[tuple[str, float, float]]:
    from scipy.interpolate import make_interp_spline  # scipy: the spline the fit used before

    from planboot.kinematics import ik
    from planboot.policies import dmp
    from planboot.search import pi2cma

    rng = np.random.default_rng(1)
    rows = []

    def swap(module, name, value):
        old = getattr(module, name)
        setattr(module, name, value)
        return old

    def side_by_side(label, run, patches):
        def with_numpy():
            olds = [swap(m, n, v) for m, n, v in patches]
            try:
                run()
            finally:
                for (m, n, _), old in zip(patches, olds, strict=True):
                    setattr(m, n, old)

        t = _interleaved({"exact": run, "numpy": with_numpy}, repeats)
        rows.append((label, t["exact"], t["numpy"]))

    # the search: the drawer's blocks (7 joints x 32 weights, 7 goals, tau), K = 3 and 10
    blocks = [pi2cma.Block(f"w{j}", slice(32 * j, 32 * j + 32), True) for j in range(7)]
    blocks += [pi2cma.Block("goal", slice(224, 231), False), pi2cma.Block("tau", slice(231, 232), False)]
    for k in (3, 10):

        def update(k=k):
            o = pi2cma.PI2CMA(np.zeros(232), np.eye(232) * 1e-4, blocks, pi2cma.PI2CMAConfig(n_rollouts=k))
            r = np.random.default_rng(0)
            for _ in range(3):
                x = o.ask(r)
                o.tell(x, r.random((k, 300)))

        side_by_side(f"PI2-CMA 3 x (ask + tell), K={k}", update, _search_before())

    # a DMP fit to a 499-sample demo of 7 joints (ridge solve + quintic spline derivatives)
    t = np.linspace(0.0, 2.075, 499)
    y = np.cumsum(rng.standard_normal((499, 7)), axis=0) / 100.0
    side_by_side(
        "DMP.fit (499 x 7 demo)",
        lambda: dmp.DMP.fit(t, y),
        [(dmp, "exact", _numpy_back), (dmp, "_interp_spline", lambda x, yy, k: make_interp_spline(x, yy, k=k, axis=0))],
    )

    # a DMP rollout: einsum and exact.exp (now) against BLAS's batched matmul and numpy's exp
    d = dmp.DMP.fit(t, y)
    for k in (1, 4):
        w = d.weights + 1e-3 * rng.standard_normal((k,) + d.weights.shape)
        roll = lambda w=w: d.rollout(1.0 / 240.0, 600, weights=w)  # noqa: E731

        class _np_matmul:  # numpy, whose einsum of the two rollout products is BLAS's matmul
            def __getattr__(self, name):
                return getattr(np, name)

            @staticmethod
            def einsum(spec, *ops, **kw):
                if spec == "kjb,kbd->kjd":
                    return np.matmul(*ops)
                if spec == "...db,...b->...d":
                    return (ops[0] @ ops[1][..., None])[..., 0]
                return np.einsum(spec, *ops, **kw)

        side_by_side(f"DMP.rollout, K={k}, 600 steps", roll, [(dmp, "np", _np_matmul()), (dmp, "exact", _numpy_back)])

    # the IK's damped least squares (6 x 7): one step's solve
    j = rng.standard_normal((6, 7))
    err = rng.standard_normal(6)

    def dls():
        for _ in range(100):
            ik.exact.matmul(j.T, ik.exact.solve_spd(ik.exact.matmul(j, j.T) + 1e-4 * np.eye(6), err))
            ik.exact.norm(err)

    side_by_side("IK step x 100 (J^T (J J^T + l2 I)^-1 e, norm)", dls, [(ik, "exact", _numpy_back)])

    # the reference command, whole (planning, demos, 2 iterations, 3 rollouts; drawer)
    def reference():
        row_hashes(("drawer",))

    side_by_side(
        "planboot run drawer (reference rows command)",
        reference,
        [
            *_search_before(),
            (ik, "exact", _numpy_back),
            (dmp, "exact", _numpy_back),
            (dmp, "_interp_spline", lambda x, yy, k: make_interp_spline(x, yy, k=k, axis=0)),
        ],
    )
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--no-rows", action="store_true", help="skip the reference-rows runs (fast)")
    ap.add_argument(
        "--numpy-x86-v3",
        action="store_true",
        help="also run each kernel set with numpy's loops off their AVX-512 targets",
    )
    ap.add_argument("--repeats", type=int, default=5, help="timing repeats (best of)")
    args = ap.parse_args(argv)
    if args.child:
        child(not args.no_rows)
        return
    reports = {}
    for label, env in kinds(args.numpy_x86_v3):
        cmd = [sys.executable, __file__, "--child"] + (["--no-rows"] if args.no_rows else [])
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
        reports[label] = json.loads(proc.stdout.strip().splitlines()[-1])
    labels = list(reports)
    print(
        "kinds: "
        + "; ".join(
            f"[{i}] {k}: OpenBLAS {r['core']}, numpy AVX-512 {r['numpy_avx512']}"
            for i, (k, r) in enumerate(reports.items())
        )
    )
    names = list(reports[labels[0]]["hashes"])
    width = max(len(n) for n in names)
    for n in names:
        values = [reports[k]["hashes"][n] for k in labels]
        if n.endswith(" last"):
            for i, v in enumerate(values):
                print(f"{'':{width}}  [{i}] {v}")
            continue
        groups = {v: i for i, v in reversed(list(enumerate(values)))}
        verdict = (
            "same" if len(groups) == 1 else "DIFFER: " + " ".join(f"[{i}]={groups[v]}" for i, v in enumerate(values))
        )
        print(f"{n:{width}}  {values[0]}  {verdict}")
    print(
        f"\ncost (best of {args.repeats}, s per call; exact = planboot.exact and einsum, numpy = the code before:"
        " LAPACK / BLAS):"
    )
    for label, te, tn in cost(args.repeats):
        print(f"  {label:48s} exact {te:9.5f}  numpy {tn:9.5f}  ratio {te / tn:6.2f}")


if __name__ == "__main__":
    main()

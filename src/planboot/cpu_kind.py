"""The CPU kind that picks the last bits of numpy's floats: numpy's own loops dispatch on the CPU,
and numpy's BLAS (OpenBLAS, DYNAMIC_ARCH) runs the kernel set the CPU or ``OPENBLAS_CORETYPE``
names. Same seed, same numbers holds on one kind: a run directory records its kind (config.json's
``provenance``), and the tests' reference rows (``tests/sim/test_reference_rows.py``) are kept per kind.
"""

from __future__ import annotations

import ctypes
import glob
import os

import numpy
from numpy.lib import introspect


def openblas_core() -> str | None:
    """The kernel set numpy's OpenBLAS runs here (``Haswell``, ``SkylakeX``, ...), as OpenBLAS itself
    names it, or None when numpy's BLAS is not a bundled OpenBLAS. It is not the CPU's: the
    ``OPENBLAS_CORETYPE`` variable, which some machines set, picks a kernel set below the CPU's best."""
    libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__), os.pardir, "numpy.libs", "*openblas*"))
    for so in sorted(libs):
        try:
            lib = ctypes.CDLL(so)
        except OSError:
            continue
        for name in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            f = getattr(lib, name, None)
            if f is not None:
                f.restype = ctypes.c_char_p
                return f().decode()
    return None


def numpy_avx512() -> bool:
    """Whether any of numpy's own loops runs on an AVX-512 target here (``X86_V4`` and up; older
    releases name them ``AVX512F``, ``AVX512_SKX`` and the like), from numpy's public dispatch report.
    Not one loop's: ``add`` has no AVX-512 target, and runs on ``X86_V3`` on either kind."""
    current = {v["current"] for f in introspect.opt_func_info().values() for v in f.values()}
    return any(c.startswith(("X86_V4", "AVX512")) for c in current)


def cpu_kind() -> dict:
    """This machine's kind, as a run directory records it: ``{"numpy_avx512": bool, "openblas": name
    or None}``."""
    return {"numpy_avx512": numpy_avx512(), "openblas": openblas_core()}


def kind_label(kind: dict) -> str:
    """A kind in words, e.g. ``numpy AVX-512, OpenBLAS Haswell`` (``numpy without AVX-512``: no AVX-512 loop;
    ``OpenBLAS none``: numpy's BLAS is not a bundled OpenBLAS)."""
    return f"numpy {'AVX-512' if kind['numpy_avx512'] else 'without AVX-512'}, OpenBLAS {kind['openblas'] or 'none'}"

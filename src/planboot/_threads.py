"""numpy's BLAS on one thread, as the learners keep torch (``torch.set_num_threads(1)``).

The learners' linear algebra is small: PI²-CMA eigendecomposes one 32 x 32 covariance per DMP weight
block twice an update (:func:`planboot.search.pi2cma._sqrt_psd`, ``clamp_covariance``), the NPG
baseline's numpy side adds vectors. On matrices that small a second OpenBLAS thread only costs
(waking it and handing it work), and on a machine whose cores are busy (two experiment workers, or
anything else) it costs far more: a 32 x 32 ``numpy.linalg.eigh`` measured 0.18 ms on one thread and
32 ms with OpenBLAS's default two threads on a loaded two-core machine, which was most of a t-ball
update's time outside the simulator. The results do not change, only the waiting goes: for problems
this small one thread and two give the same bits (``tests/test_threads.py`` checks ``eigh``,
``eigvalsh``, ``slogdet`` and products up to 64 x 64; 1500 random cases of the operations PI²-CMA
runs were all equal, and the stored reference rows and recorded updates of every task on both
engines are reproduced bit for bit).

Best effort: numpy's wheels bundle OpenBLAS with its ``set_num_threads`` exported under a prefixed
name, which :func:`one_blas_thread` looks up next to numpy; a numpy built on another BLAS (MKL,
Accelerate, a system OpenBLAS) is left as it is.
"""

from __future__ import annotations

import ctypes
import glob
import os

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")
_lib: ctypes.CDLL | None | bool = False  # False: not looked up yet; None: not found


def _numpy_openblas() -> ctypes.CDLL | None:
    """The OpenBLAS numpy loaded (its wheels keep it in ``numpy.libs`` or ``numpy/.dylibs``)."""
    global _lib
    if _lib is False:
        import numpy as np

        import numpy.linalg  # noqa: F401 (numpy's BLAS is loaded by the time this returns)

        here = os.path.dirname(np.__file__)
        _lib = None
        for pattern in (os.path.join(here, os.pardir, "numpy.libs", "*openblas*"),
                        os.path.join(here, ".dylibs", "*openblas*")):
            for path in sorted(glob.glob(pattern)):
                try:
                    lib = ctypes.CDLL(path)  # already loaded: the same library, not a second copy
                except OSError:
                    continue
                if any(hasattr(lib, name) for name in _SETTERS):
                    _lib = lib
                    return _lib
    return _lib


def blas_threads() -> int | None:
    """The number of threads numpy's bundled OpenBLAS uses (None if there is none to ask)."""
    lib = _numpy_openblas()
    for name in _GETTERS:
        fn = getattr(lib, name, None) if lib is not None else None
        if fn is not None:
            fn.restype = ctypes.c_int
            return int(fn())
    return None


def set_blas_threads(n: int) -> bool:
    """Run numpy's bundled OpenBLAS on ``n`` threads from now on in this process; False if there is none."""
    lib = _numpy_openblas()
    for name in _SETTERS:
        fn = getattr(lib, name, None) if lib is not None else None
        if fn is not None:
            fn.argtypes = [ctypes.c_int]
            fn.restype = None
            fn(int(n))
            return True
    return False


def one_blas_thread() -> bool:
    """:func:`set_blas_threads` (1): what the learners call before they search."""
    return set_blas_threads(1)

"""numpy's BLAS and torch on one thread while the learners work, and put back afterwards.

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

The learners' torch networks are small too: one intra-op thread is faster than several,
and it keeps every reduction in one order, so the numbers do not depend on how many cores the
machine (or worker) has.

The learners call :func:`one_torch_thread` and :func:`one_blas_thread` before they fit anything.
Inside :func:`restored_threads` (what :func:`planboot.learn` runs its learner in), each count is
recorded the first time it is set and put back when the block ends, so a script's or a notebook's
process keeps the threads it had. Outside one (planboot's own processes: the command line, the
experiment runner's workers, the benchmarks) the counts stay at one.

Best effort: numpy's wheels bundle OpenBLAS with its ``set_num_threads`` exported under a prefixed
name, which :func:`one_blas_thread` looks up next to numpy; a numpy built on another BLAS (MKL,
Accelerate, a system OpenBLAS) is left as it is.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import os
from collections.abc import Callable, Iterator

_SETTERS = (
    "scipy_openblas_set_num_threads64_",
    "scipy_openblas_set_num_threads",
    "openblas_set_num_threads64_",
    "openblas_set_num_threads",
)
_GETTERS = (
    "scipy_openblas_get_num_threads64_",
    "scipy_openblas_get_num_threads",
    "openblas_get_num_threads64_",
    "openblas_get_num_threads",
)
_lib: ctypes.CDLL | None | bool = False  # False: not looked up yet; None: not found
_SCOPES: list[dict[str, int]] = []  # the open restored_threads blocks: the counts each found, by library


def _numpy_openblas() -> ctypes.CDLL | None:
    """The OpenBLAS numpy loaded (its wheels keep it in ``numpy.libs`` or ``numpy/.dylibs``)."""
    global _lib
    if _lib is False:
        import numpy as np
        import numpy.linalg  # noqa: F401 (numpy's BLAS is loaded by the time this returns)

        here = os.path.dirname(np.__file__)
        _lib = None
        for pattern in (
            os.path.join(here, os.pardir, "numpy.libs", "*openblas*"),
            os.path.join(here, ".dylibs", "*openblas*"),
        ):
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


def _remember(library: str, count: Callable[[], int | None]) -> None:
    """Record ``library``'s thread count in the innermost open :func:`restored_threads`, unless it has one."""
    if _SCOPES and library not in _SCOPES[-1]:
        n = count()
        if n is not None:
            _SCOPES[-1][library] = n


def one_blas_thread() -> bool:
    """:func:`set_blas_threads` (1): what the learners call before they search."""
    _remember("blas", blas_threads)
    return set_blas_threads(1)


def one_torch_thread() -> None:
    """``torch.set_num_threads(1)``: what the learners of torch networks call before they fit."""
    import torch  # optional heavy dependency: only the torch learners call this

    _remember("torch", torch.get_num_threads)
    torch.set_num_threads(1)


@contextlib.contextmanager
def restored_threads() -> Iterator[None]:
    """Put back, when the block ends, the thread counts that :func:`one_torch_thread` and
    :func:`one_blas_thread` change inside it (each as it was before its first change there; a
    count nothing changed is left alone). Blocks nest; the counts are the process's, so two Python
    threads learning at once share them."""
    found: dict[str, int] = {}
    _SCOPES.append(found)
    try:
        yield
    finally:
        _SCOPES.pop()
        if "blas" in found:
            set_blas_threads(found["blas"])
        if "torch" in found:
            import torch  # imported already: it was found

            torch.set_num_threads(found["torch"])

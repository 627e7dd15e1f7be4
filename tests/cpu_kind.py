"""The CPU kind that picks the last bits of numpy's floats here (``planboot.cpu_kind``, which a run
directory's config.json also records). Reference rows (``tests/sim/test_reference_rows.py``) and the
pages' shown outputs (``tests/robot/test_robot_page.py``) are kept per kind."""

from __future__ import annotations

from planboot.cpu_kind import numpy_avx512, openblas_core

__all__ = ["numpy_avx512", "openblas_core"]

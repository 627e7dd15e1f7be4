"""Environment variables set for one block of work and put back after it: what planboot sets for a
library it drives (MuJoCo's GL back end, ``sim.mujoco.gl``; Ray's settings, ``experiments.executors``)
leaves the process's ``os.environ`` as it found it."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator


@contextlib.contextmanager
def restored_environ(names: Iterable[str]) -> Iterator[None]:
    """Inside the block, change ``os.environ`` freely; after it (also on an exception), each of
    ``names`` has its value from before again, or is unset where it was unset."""
    before = {name: os.environ.get(name) for name in names}
    try:
        yield
    finally:
        for name, value in before.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value

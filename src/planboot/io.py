"""File I/O at the bottom of the house: atomic writes, JSON and plain-array ``.npz`` files.

Every module that writes a file (the run directory's store, the planner's demos, demo files, the
composed-URDF cache, the benchmarks) writes it through these, so a crash leaves either the old file
or the new one, never half of one. Imports nothing of planboot, so anything may import it.

Files are written to a temporary name in the same directory, flushed, ``fsync``-ed and renamed
(atomic on POSIX). ``.npz`` archives hold plain arrays only: saved and loaded without pickles.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

__all__ = [
    "atomic_new_path",
    "atomic_path",
    "atomic_write_bytes",
    "atomic_write_json",
    "jsonable",
    "save_npz",
    "load_npz",
]


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (the parent directory is created if needed)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to ``path`` (same suffix) for a writer that wants a file name (a plot,
    a video); renamed to ``path`` when the block ends normally, removed otherwise."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@contextlib.contextmanager
def atomic_new_path(path: str | Path) -> Iterator[Path]:
    """A path that does not exist yet, with ``path``'s name, in a new hidden directory next to
    ``path``: for a writer that creates its output itself and refuses an existing one (a bag writer;
    one that makes a directory). Moved to ``path`` when the block ends normally (a file replaces an
    old one; a directory takes only a path that is missing or an empty directory); the hidden
    directory, and whatever the writer left in it, is removed however the block ends."""
    import shutil

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_dir = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        tmp = tmp_dir / path.name
        yield tmp
        if tmp.is_dir():
            fd = os.open(tmp, os.O_RDONLY)  # the directory's entries on disk before it is renamed
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        else:
            with open(tmp, "rb+") as f:
                os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        shutil.rmtree(tmp_dir, ignore_errors=True)


def atomic_write_json(path: str | Path, obj) -> None:
    """``obj`` as indented, key-sorted JSON (numpy arrays and scalars, paths allowed), atomically."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True, default=jsonable) + "\n").encode())


def jsonable(o):
    """``json.dumps``'s ``default``: numpy arrays and scalars as lists and numbers, paths as strings."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def save_npz(path: str | Path, arrays: dict[str, np.ndarray]) -> None:
    """The arrays as an uncompressed ``.npz`` of plain arrays (no pickles), atomically."""
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **{k: np.asarray(v) for k, v in arrays.items()})
    atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | Path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` (refusing pickled objects)."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}

"""Demonstration files: recorded joint trajectories (teleoperation, another planner, a planner demo).

A demo file holds one or more demonstrations of the task's arm, as CSV or NPZ.

CSV (``.csv``): a header row, then one row per sample. Columns:

``t``
    time stamp, s; strictly increasing within a demonstration (any start).
``q0`` ... ``q{n-1}``
    arm joint positions, rad, in the order of the arm chain (base to ``ee_link``), within the
    joint limits; n is the number of arm joints of the task's robot.
``qd0`` ... ``qd{n-1}`` (optional)
    joint velocities, rad/s; finite differences of q when absent.
``q_object`` (optional)
    the object's configuration q_O at each sample (recorded, e.g. by motion capture).
``demo`` (optional)
    integer id of the demonstration a row belongs to (rows of one demonstration contiguous);
    one demonstration when absent.

NPZ (``.npz``, no pickles): arrays ``t`` (m,), ``q`` (m, n), and optionally ``qd`` (m, n),
``q_object`` (m,), ``demo`` (m,) with the same meanings.

``planboot plan TASK --export FILE`` writes the planner's demonstrations in this format, and
``--init demo:FILE`` reads it back, so the format round-trips exactly (floats are written with
``repr``).

From a robot: ``planboot demo import BAG --out FILE`` (``planboot.robot.bags``) writes a ROS bag's
recording in this format, resampled to the control rate; ``--init demo:BAG`` imports a bag directly.
Both check the bag's positions with :func:`demos_from_arrays`, the checks of this format.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from planboot.errors import PlanbootError
from planboot.io import atomic_write_bytes, save_npz
from planboot.planning.demo import Demo
from planboot.planning.model import arm_joints


class DemoFileError(PlanbootError):
    """A demo file is missing, malformed or does not fit the task's robot."""


def write_demo_file(path: str | Path, demos, joint_names: list[str] | None = None) -> Path:
    """Write demos (``planning.demo.Demo``: t, q, qd, object_q) to ``path`` (.csv or .npz), atomically."""
    path = Path(path)
    if path.suffix not in (".csv", ".npz"):
        raise DemoFileError(f"--export: got {str(path)!r}; expected a file name ending in .csv or .npz")
    t = np.concatenate([d.t for d in demos])
    q = np.concatenate([d.q for d in demos])
    qd = np.concatenate([d.qd for d in demos])
    qo = np.concatenate([d.object_q for d in demos])
    ids = np.concatenate([np.full(len(d.t), k) for k, d in enumerate(demos)])
    if path.suffix == ".npz":
        save_npz(path, {"t": t, "q": q, "qd": qd, "q_object": qo, "demo": ids})
        return path
    n = q.shape[1]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["demo", "t", *[f"q{i}" for i in range(n)], *[f"qd{i}" for i in range(n)], "q_object"])
    for k in range(len(t)):
        w.writerow(
            [
                int(ids[k]),
                repr(float(t[k])),
                *(repr(float(v)) for v in q[k]),
                *(repr(float(v)) for v in qd[k]),
                repr(float(qo[k])),
            ]
        )
    atomic_write_bytes(path, out.getvalue().encode())
    return path


def _read(path: Path) -> dict[str, np.ndarray]:
    where = f"demo file {str(path)!r}"
    if not path.is_file():
        raise DemoFileError(f"{where}: not found")
    if path.suffix == ".npz":
        try:
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: np.asarray(z[k]) for k in z.files}
        except Exception as e:  # a corrupt archive: zipfile, pickle refusal, bad header ...
            msg = " ".join(str(e).split())  # one line (numpy's header-size error has three)
            raise DemoFileError(f"{where}: not a readable .npz archive ({type(e).__name__}: {msg})") from None
        unknown = sorted(set(arrays) - {"t", "q", "qd", "q_object", "demo"})
        if unknown:
            raise DemoFileError(
                f"{where}: unknown array {unknown[0]!r}; expected t, q and optionally qd, q_object, demo"
            )
        for k, v in arrays.items():
            if v.dtype.kind not in "fiu":
                raise DemoFileError(f"{where}: array {k!r} has dtype {v.dtype}; expected numbers")
        return {k: v.astype(float) for k, v in arrays.items()}
    if path.suffix != ".csv":
        raise DemoFileError(f"{where}: expected a .csv or .npz file")
    try:
        rows = list(csv.reader(io.StringIO(path.read_text())))
    except (UnicodeDecodeError, csv.Error) as e:
        raise DemoFileError(f"{where}: not a readable CSV file ({e})") from None
    if not rows:
        raise DemoFileError(f"{where}: empty; expected a header row and samples")
    header = [h.strip() for h in rows[0]]
    if len(set(header)) != len(header):
        raise DemoFileError(f"{where}: repeated column in header {header}")
    data = []
    for i, r in enumerate(rows[1:], start=2):
        if not r:
            continue
        if len(r) != len(header):
            raise DemoFileError(f"{where} line {i}: {len(r)} values; expected {len(header)} (one per column)")
        try:
            data.append([float(v) for v in r])
        except ValueError:
            bad = next(v for v in r if not _is_float(v))
            raise DemoFileError(f"{where} line {i}: got {bad!r}; expected numbers") from None
    if not data:
        raise DemoFileError(f"{where}: no samples; expected at least two rows after the header")
    m = np.array(data)
    cols = {h: m[:, j] for j, h in enumerate(header)}
    # ASCII digits only: str.isdigit() also accepts "²", which int() refuses
    qs = sorted((h for h in header if h.startswith("q") and _digits(h[1:])), key=lambda h: int(h[1:]))
    qds = sorted((h for h in header if h.startswith("qd") and _digits(h[2:])), key=lambda h: int(h[2:]))
    unknown = [h for h in header if h not in ("t", "demo", "q_object") and h not in qs and h not in qds]
    if unknown:
        raise DemoFileError(
            f"{where}: unknown column {unknown[0]!r}; expected t, q0..q(n-1) and optionally "
            "qd0..qd(n-1), q_object, demo"
        )
    out = {}
    if "t" in cols:
        out["t"] = cols["t"]
    if qs:
        if [int(h[1:]) for h in qs] != list(range(len(qs))):
            raise DemoFileError(f"{where}: joint columns {qs}; expected q0..q{len(qs) - 1} without gaps")
        out["q"] = np.stack([cols[h] for h in qs], axis=1)
    if qds:
        if [int(h[2:]) for h in qds] != list(range(len(qds))):
            raise DemoFileError(f"{where}: velocity columns {qds}; expected qd0..qd{len(qds) - 1} without gaps")
        out["qd"] = np.stack([cols[h] for h in qds], axis=1)
    for k in ("q_object", "demo"):
        if k in cols:
            out[k] = cols[k]
    return out


def _digits(s: str) -> bool:
    return s.isascii() and s.isdigit()


def _is_float(v: str) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


def read_demo_file(path: str | Path, task, *, joints=None):
    """The demonstrations in ``path`` for ``task``'s arm, validated (see the module docstring).

    Returns a list of ``planning.demo.Demo``. Raises :class:`DemoFileError` (one line naming the
    file, where and what is wrong, and what is accepted) for a wrong joint count, non-monotonic time,
    NaN or infinite values, positions outside the joint limits, or a malformed file.
    """
    path = Path(path)
    return demos_from_arrays(
        _read(path), task, f"demo file {str(path)!r}", {"source": str(path.resolve())}, joints=joints
    )


def demos_from_arrays(
    a: dict[str, np.ndarray], task, where: str, report: dict | None = None, row: str = "sample", *, joints=None
) -> list:
    """The demonstrations of the arrays ``a`` (``t``, ``q`` and optionally ``qd``, ``q_object``,
    ``demo``, as in a demo file) for ``task``'s arm, validated: the one check of every source of
    recorded demonstrations (demo files, ROS bags in ``planboot.robot.bags``).

    Each demonstration's time starts at 0; its velocities are ``qd``, else finite differences
    (``np.gradient``) of ``q``; its object configuration ``q_object``, else the task's start.

    Parameters
    ----------
    a:
        the arrays, one row per sample.
    task:
        the task whose arm chain (``planning.model.arm_joints``: names, limits) the columns are.
    where:
        what the arrays came from, the start of every error (e.g. ``"demo file 'd.csv'"``).
    report:
        added to each ``Demo.report`` beside ``index`` and ``recorded`` (e.g. ``{"source": ...}``).
    row:
        what a row is called in errors ("sample"; "message" for a bag's messages).
    joints:
        the arm's (names, lower, upper): default ``planning.model.arm_joints(task)``, a planboot
        task's URDF; a suite's task: its suite's (``planboot.suites.of(task).arm_joints(task)``).

    Returns
    -------
    list of ``planning.demo.Demo``, one per demo id. Raises :class:`DemoFileError` (one line: ``where``,
    the row, the joint and the value, and what is accepted).
    """
    for k in ("t", "q"):
        if k not in a:
            raise DemoFileError(
                f"{where}: no {'time column t' if k == 't' else 'joint columns q0..q(n-1)'}; expected t and q0..q(n-1)"
            )
    t, q = a["t"], a["q"]
    if t.ndim != 1 or q.ndim != 2 or len(q) != len(t):
        raise DemoFileError(f"{where}: t has shape {t.shape} and q {q.shape}; expected (m,) and (m, n)")
    if len(t) == 0:
        raise DemoFileError(f"{where}: no samples; expected at least two")
    for k in ("q_object", "demo"):
        if k in a and a[k].shape != t.shape:
            raise DemoFileError(f"{where}: {k} has shape {a[k].shape}; expected {t.shape}, one value per sample")
    names, lo, hi = arm_joints(task) if joints is None else joints
    n = len(names)
    if q.shape[1] != n:
        raise DemoFileError(
            f"{where}: {q.shape[1]} joint columns; expected {n}, the arm joints of "
            f"{task.robot.urdf or f'task {task.name!r}'} ({', '.join(names)})"
        )
    qd = a.get("qd")
    if qd is not None and qd.shape != q.shape:
        raise DemoFileError(f"{where}: {qd.shape[-1] if qd.ndim == 2 else qd.shape} velocity columns; expected {n}")
    for k, v in a.items():
        bad = np.argwhere(~np.isfinite(v))
        if len(bad):
            joint = f", joint {bad[0][1]} ({names[bad[0][1]]})" if v.ndim == 2 else ""
            raise DemoFileError(
                f"{where}: {k} of {row} {int(bad[0][0])}{joint} is {float(v[tuple(bad[0])])!r}; expected finite numbers"
            )
    ids = a.get("demo", np.zeros(len(t)))
    if np.any(ids != np.round(ids)):
        raise DemoFileError(f"{where}: demo ids must be whole numbers")
    out_of = np.argwhere((q < lo - 1e-6) | (q > hi + 1e-6))
    if len(out_of):
        s, j = (int(v) for v in out_of[0])
        raise DemoFileError(
            f"{where}: {row} {s}, joint {j} ({names[j]}) = {float(q[s, j])!r} is outside its limits [{lo[j]}, {hi[j]}]"
        )
    demos = []
    starts = np.flatnonzero(np.r_[True, ids[1:] != ids[:-1]])
    ends = np.r_[starts[1:], len(t)]
    if len(set(ids[starts].tolist())) != len(starts):
        raise DemoFileError(f"{where}: the rows of a demonstration must be contiguous (demo id repeats later)")
    for s, e in zip(starts, ends, strict=True):
        tk = t[s:e]
        if len(tk) < 2:
            raise DemoFileError(f"{where}: demo {int(ids[s])} has {len(tk)} {row}; expected at least 2")
        with np.errstate(over="ignore"):  # t = [-1e308, 1e308]: an infinite step, refused below
            steps = np.diff(tk)
        if np.any(steps <= 0):
            i = int(np.flatnonzero(steps <= 0)[0])
            raise DemoFileError(
                f"{where}: time is not increasing at {row} {s + i + 1} (t = {tk[i + 1]!r} after "
                f"{tk[i]!r}); expected strictly increasing time stamps"
            )
        qk = q[s:e]
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            qdk = qd[s:e] if qd is not None else np.gradient(qk, tk, axis=0)
            t0 = tk - tk[0]  # times of extreme scale overflow, or round to equal values, here
            sane = np.all(np.isfinite(t0)) and np.all(np.diff(t0) > 0) and np.all(np.isfinite(qdk))
        if not sane:
            raise DemoFileError(
                f"{where}: demo {int(ids[s])}: time stamps {float(tk[0])!r} .. {float(tk[-1])!r} "
                f"(smallest step {float(steps.min())!r} s) give non-finite or non-increasing times "
                "from 0 or non-finite velocities; expected time stamps of an ordinary scale (s)"
            )
        qo = a["q_object"][s:e] if "q_object" in a else np.full(len(tk), task.object.start)
        demos.append(Demo(t0, qk, qdk, qo, np.array([]), {**(report or {}), "index": int(ids[s]), "recorded": True}))
    return demos

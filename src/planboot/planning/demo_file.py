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
context columns (optional; a varied task only, one with a ``[variation]`` table)
    the scene each demonstration was recorded in, one column per varied value of the task, named
    as ``tasks.variation.feature_names`` names them: ``object_position.x`` (``.y``, ``.z``, m),
    ``object_yaw`` (rad), ``object_start`` (q_O), ``robot_home.0`` ... (rad), each the offset from
    the task file's scene (``object_start``: the value itself). All of the task's varied values or
    none; each constant within a demonstration and inside the task's ranges. Read into the
    demonstration's context (``tasks.variation.context_of``: the values the task does not vary stay
    the task file's), where it is executed and what the contextual learners regress on. Without
    them every demonstration of a varied task is of the task file's own scene.

NPZ (``.npz``, no pickles): arrays ``t`` (m,), ``q`` (m, n), and optionally ``qd`` (m, n),
``q_object`` (m,), ``demo`` (m,) and the context arrays (m,) named as the context columns, with
the same meanings.

``planboot plan TASK --export FILE`` writes the planner's demonstrations in this format (a varied
task's with their scenes' context columns), and ``--init demo:FILE`` reads it back, so the format
round-trips exactly (floats are written with ``repr``).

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
from planboot.tasks import variation

BASE_COLUMNS = ("t", "q", "qd", "q_object", "demo")  # the NPZ arrays beside the context ones


class DemoFileError(PlanbootError):
    """A demo file is missing, malformed or does not fit the task's robot."""


def write_demo_file(
    path: str | Path, demos, joint_names: list[str] | None = None, *, task=None, contexts: list | None = None
) -> Path:
    """Write demos (``planning.demo.Demo``: t, q, qd, object_q) to ``path`` (.csv or .npz), atomically.

    With ``task`` a varied task (``task.variation.varied``), also its context columns (see the module
    docstring): each demo's scene, ``contexts[k]`` if given, else the demo's ``report["context"]``,
    else the task file's own scene (a demo planned there)."""
    path = Path(path)
    if path.suffix not in (".csv", ".npz"):
        raise DemoFileError(f"--export: got {str(path)!r}; expected a file name ending in .csv or .npz")
    if contexts is not None and len(contexts) != len(demos):
        raise ValueError(f"write_demo_file: {len(contexts)} contexts for {len(demos)} demos; expected one per demo")
    t = np.concatenate([d.t for d in demos])
    q = np.concatenate([d.q for d in demos])
    qd = np.concatenate([d.qd for d in demos])
    qo = np.concatenate([d.object_q for d in demos])
    ids = np.concatenate([np.full(len(d.t), k) for k, d in enumerate(demos)])
    ctx_cols: dict[str, np.ndarray] = {}
    if task is not None and task.variation.varied:
        v = task.variation
        feats = []
        for k, d in enumerate(demos):
            ctx = contexts[k] if contexts is not None else d.report.get("context")
            feats.append(variation.features(v, variation.nominal(v, task) if ctx is None else ctx))
        per_row = np.concatenate([np.repeat(f[None, :], len(d.t), axis=0) for f, d in zip(feats, demos)])
        ctx_cols = {name: per_row[:, j] for j, name in enumerate(variation.feature_names(v))}
    if path.suffix == ".npz":
        save_npz(path, {"t": t, "q": q, "qd": qd, "q_object": qo, "demo": ids, **ctx_cols})
        return path
    n = q.shape[1]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["demo", "t", *[f"q{i}" for i in range(n)], *[f"qd{i}" for i in range(n)], "q_object", *ctx_cols])
    for k in range(len(t)):
        w.writerow(
            [
                int(ids[k]),
                repr(float(t[k])),
                *(repr(float(v)) for v in q[k]),
                *(repr(float(v)) for v in qd[k]),
                repr(float(qo[k])),
                *(repr(float(c[k])) for c in ctx_cols.values()),
            ]
        )
    atomic_write_bytes(path, out.getvalue().encode())
    return path


def is_context_column(name: str) -> bool:
    """Whether ``name`` is named as a context column (``object_yaw``, ``object_position.x``,
    ``robot_home.3``: a ``[variation]`` key, then optionally ``.`` and an axis or index), whether or
    not the task varies it."""
    return name.split(".", 1)[0] in variation.KEYS


def _expected(context_names) -> str:
    """What a demo file's columns may be, in words (the context columns of the task, if any)."""
    ctx = f", and the context columns {', '.join(context_names)}" if context_names else ""
    return f"t, q0..q(n-1) and optionally qd0..qd(n-1), q_object, demo{ctx}"


def _read(path: Path, context_names=()) -> dict[str, np.ndarray]:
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
        unknown = sorted(k for k in set(arrays) - set(BASE_COLUMNS) if not is_context_column(k))
        if unknown:
            ctx = f", and the context arrays {', '.join(context_names)}" if context_names else ""
            raise DemoFileError(
                f"{where}: unknown array {unknown[0]!r}; expected t, q and optionally qd, q_object, demo{ctx}"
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
    unknown = [
        h
        for h in header
        if h not in ("t", "demo", "q_object") and h not in qs and h not in qds and not is_context_column(h)
    ]
    if unknown:
        raise DemoFileError(f"{where}: unknown column {unknown[0]!r}; expected {_expected(context_names)}")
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
    for k in header:
        if k in ("q_object", "demo") or is_context_column(k):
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

    Returns a list of ``planning.demo.Demo`` (a varied task's each with its scene: ``report["context"]``
    and ``report["context_index"]``, see :func:`demos_from_arrays`). Raises :class:`DemoFileError`
    (one line naming the file, where and what is wrong, and what is accepted) for a wrong joint
    count, non-monotonic time, NaN or infinite values, positions outside the joint limits, context
    columns that are not the task's or out of its ranges, or a malformed file.
    """
    path = Path(path)
    names = variation.feature_names(task.variation) if task.variation.varied else ()
    return demos_from_arrays(
        _read(path, names), task, f"demo file {str(path)!r}", {"source": str(path.resolve())}, joints=joints
    )


def demos_from_arrays(
    a: dict[str, np.ndarray], task, where: str, report: dict | None = None, row: str = "sample", *, joints=None
) -> list:
    """The demonstrations of the arrays ``a`` (``t``, ``q`` and optionally ``qd``, ``q_object``,
    ``demo`` and context columns, as in a demo file) for ``task``'s arm, validated: the one check of
    every source of recorded demonstrations (demo files, ROS bags in ``planboot.robot.bags``).

    Each demonstration's time starts at 0; its velocities are ``qd``, else finite differences
    (``np.gradient``) of ``q``; its object configuration ``q_object``, else the task's start. On a
    varied task each has ``report["context"]``, the scene of its context columns
    (``tasks.variation.context_of``; without them the task file's own scene), and
    ``report["context_index"]``, the index of that scene among the file's distinct scenes in the order
    they first appear (a demonstration per scene: its index in the file).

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
    for k in a:
        if (k in ("q_object", "demo") or is_context_column(k)) and a[k].shape != t.shape:
            raise DemoFileError(f"{where}: {k} has shape {a[k].shape}; expected {t.shape}, one value per sample")
    context_names = _context_columns(a, task, where)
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
    scenes: dict[tuple[float, ...], int] = {}  # a scene's features -> its context_index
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
        scene = {}
        if context_names is not None:
            ctx = _context(a, task, where, row, context_names, int(ids[s]), s, e)
            key = tuple(variation.features(task.variation, ctx).tolist())
            scene = {"context": ctx, "context_index": scenes.setdefault(key, len(scenes))}
        demos.append(
            Demo(t0, qk, qdk, qo, np.array([]), {**(report or {}), "index": int(ids[s]), "recorded": True, **scene})
        )
    return demos


def _context_columns(a: dict[str, np.ndarray], task, where: str) -> list[str] | None:
    """The context columns of ``a`` for ``task``: the task's feature names (``tasks.variation``) if
    ``a`` has them all, ``[]`` if none (a varied task's demos of the task file's scene), None for a
    task of one scene (which takes none). One-line :class:`DemoFileError` for a column the task
    does not vary, or some of its columns without the others."""
    given = [k for k in a if is_context_column(k)]
    v = task.variation
    if not v.varied:
        if given:
            raise DemoFileError(
                f"{where}: context column {given[0]!r}, but task {task.name!r} is one scene (no [variation] "
                "range wider than a point); expected no context columns"
            )
        return None
    names = variation.feature_names(v)
    for k in given:
        if k not in names:
            raise DemoFileError(
                f"{where}: context column {k!r} is not a value task {task.name!r} varies; accepted context "
                f"columns: {', '.join(names)}"
            )
    if not given:
        return []
    missing = [k for k in names if k not in a]
    if missing:
        raise DemoFileError(
            f"{where}: no context column {missing[0]!r}; expected all of {', '.join(names)} "
            f"(the values task {task.name!r} varies) or none"
        )
    return names


def _context(a, task, where: str, row: str, names: list[str], demo: int, s: int, e: int) -> dict:
    """The context of the demonstration of rows ``s:e`` (``tasks.variation.context_of`` of its
    context columns; no columns: the task file's scene), checked: one value per column in the
    demonstration, in the task's ranges (``tasks.variation.in_range``)."""
    v = task.variation
    if not names:
        return variation.nominal(v, task)
    for k in names:
        col = a[k][s:e]
        change = np.flatnonzero(col != col[0])
        if len(change):
            i = int(change[0])
            raise DemoFileError(
                f"{where}: demo {demo}: {k} changes within the demonstration ({float(col[0])!r} at {row} {s}, "
                f"{float(col[i])!r} at {row} {s + i}); expected one value per demonstration (its scene)"
            )
    feats = [float(a[k][s]) for k in names]
    ctx = variation.context_of(v, task, feats)
    if not variation.in_range(v, ctx):  # name the column: each value alone, the others mid-range
        slots = variation.feature_slots(v)
        mid = [0.5 * (lo + hi) for _, _, lo, hi in slots]
        for j, (k, x, (_, _, lo, hi)) in enumerate(zip(names, feats, slots)):
            if not variation.in_range(v, variation.context_of(v, task, [*mid[:j], x, *mid[j + 1 :]])):
                raise DemoFileError(
                    f"{where}: demo {demo}: {k} = {x!r} is outside the task's range [{lo!r}, {hi!r}] "
                    f"([variation] of task {task.name!r}); expected a value in it"
                )
        raise DemoFileError(f"{where}: demo {demo}: its scene {ctx} is outside the task's [variation] ranges")
    return ctx

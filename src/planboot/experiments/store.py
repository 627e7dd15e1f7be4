"""The run directory: everything a run produces, written so that nothing is lost.

Layout::

    DIR/
      config.json          resolved configuration, versions, seeds and inits (self-describing)
      results.csv          one row per (task, init, seed, iteration), appended as the run goes
      demos/demo_0.npz     the planner's demonstration(s) (arrays) ...
      demos/demo_0.json    ... and their per-stage reports
      checkpoints/<init>_seed<k>/iter_<i>.npz   search state after evaluating iteration i (every
                           iteration's, or only the newest: config.json's ``"checkpoints"``, see
                           :data:`CHECKPOINTS`)
      curves.png           normalised return vs iteration, mean ± s.e. per init
      summary.json         the summary table (``experiments.stats.summarise``)

Rows are appended with one ``write`` under an exclusive ``flock`` and then ``fsync``-ed, so parallel
workers never interleave and a crash loses at most the row being written.

Every reader goes through :meth:`RunStore.rows`, which refuses a damaged file in one line naming it
and the line (:class:`DamagedResults`) rather than skipping what it cannot read (a curve without that
iteration, a summary over fewer seeds). Only a torn *last* line, a crash mid-append, is left out, and
cut off on resume (:meth:`RunStore.repair`). On resume a malformed line is restored in place from its
checkpoint, which carries its row (:meth:`RunStore.save_checkpoint`), if it has one; else the run is
refused. See :func:`check_rows` for what makes a line malformed. Checkpoints and other
files are written to a temporary name and renamed (atomic on POSIX). Checkpoints are ``.npz``
archives of plain arrays (no pickles: loaded with ``allow_pickle=False``).
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import json
import math
import os
import zipfile
from pathlib import Path

import numpy as np

from planboot.errors import RunDirectoryError
from planboot.io import atomic_write_bytes, atomic_write_json, load_npz, save_npz
from planboot.io import jsonable as _jsonable
from planboot.tasks.spec import upgrade_task_dict

COLUMNS = [
    "task",
    "init",
    "seed",
    "iteration",
    "episodes",
    "return",
    "normalized_return",
    "success",
    "object_final",
    "left_tee",
]


# config.json's "checkpoints": which to keep of each (init, seed). "all": every iteration's (any stored
# policy can be rendered or exported); "last": only the newest (what resume needs: a 20-seed
# reproduction keeps a few MB instead of hundreds). It changes what stays on disk, never a number.
CHECKPOINTS = ("all", "last")

_ROW_KEY = "_results_row"  # a checkpoint's copy of its results.csv row
_DAMAGED = (OSError, ValueError, EOFError, zipfile.BadZipFile)  # what np.load raises on a damaged .npz


def format_row(row: dict) -> str:
    out = io.StringIO()
    csv.writer(out, lineterminator="\n").writerow([_fmt(row[c]) for c in COLUMNS])
    return out.getvalue()


def _fmt(v) -> str:
    if v is None:
        return ""
    if isinstance(v, (bool, np.bool_)):
        return "1" if v else "0"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


class DamagedResults(RunDirectoryError):
    """results.csv has a malformed line: names the file, the line and what to do about it."""


def parse_row(line: str, expected: dict | None = None) -> dict:
    """One results.csv line as a row; ``ValueError`` saying what is wrong with it.

    A row has every column of :data:`COLUMNS`; ``seed``, ``iteration`` and ``episodes`` are whole
    numbers (``episodes`` >= 1), ``return``, ``normalized_return`` and ``object_final`` numbers (a
    diverged simulation writes ``nan`` or ``inf``: kept), ``success`` 0 or 1 (a varied task's: the
    fraction of its evaluation scenes, in [0, 1]) and ``left_tee`` blank,
    0 or 1. With ``expected`` (:meth:`RunStore._expected`: config.json's task, its inits and their
    seeds, the iterations) the row must be of that task, one of those arms and seeds, and an
    iteration in 0..iterations.
    """
    try:
        vals = next(csv.reader([line], strict=True))
    except (csv.Error, StopIteration) as e:
        raise ValueError(f"not a CSV line: {e}") from None
    if len(vals) != len(COLUMNS):
        raise ValueError(f"{len(vals)} fields, expected {len(COLUMNS)}")
    r = dict(zip(COLUMNS, vals))
    for k in ("task", "init"):
        if not r[k]:
            raise ValueError(f"{k} is blank")
    for k in ("seed", "iteration", "episodes"):
        if not (r[k].isascii() and r[k].isdigit()):  # digits only: no sign, no blank, no 1e3
            raise ValueError(f"{k} {_short(r[k])} is not a whole number >= 0")
        r[k] = int(r[k])
    if r["episodes"] < 1:
        raise ValueError("episodes 0, expected >= 1")
    for k in ("return", "normalized_return", "object_final"):
        try:
            r[k] = float(r[k])
        except ValueError:
            raise ValueError(f"{k} {_short(r[k])} is not a number") from None
    if r["success"] in ("0", "1"):
        r["success"] = r["success"] == "1"
    else:  # a varied task's row: the fraction of its evaluation scenes that succeeded
        try:
            frac = float(r["success"])
        except ValueError:
            frac = math.nan
        if not 0.0 <= frac <= 1.0:
            raise ValueError(f"success {_short(r['success'])} is not 0 or 1 (or a fraction in [0, 1])")
        r["success"] = frac
    if r["left_tee"] not in ("", "0", "1"):
        raise ValueError(f"left_tee {_short(r['left_tee'])} is not blank, 0 or 1")
    r["left_tee"] = None if r["left_tee"] == "" else r["left_tee"] == "1"
    if expected is not None:
        if r["task"] != expected["task"]:
            raise ValueError(f"task {_short(r['task'])}, but the run directory holds {expected['task']!r}")
        if r["init"] not in expected["seeds"]:
            raise ValueError(f"init {_short(r['init'])} is none of the run's {', '.join(expected['seeds'])}")
        if r["seed"] not in expected["seeds"][r["init"]]:
            raise ValueError(f"seed {r['seed']} is not one of the {r['init']} arm's seeds")
        if r["iteration"] > expected["iterations"]:
            raise ValueError(f"iteration {r['iteration']} beyond the run's {expected['iterations']}")
    return r


def check_rows(lines: list[str], expected: dict | None = None) -> tuple[list[tuple[int, dict]], list[tuple[int, str]]]:
    """The rows of results.csv's complete ``lines`` (with their index), and the malformed lines
    (index, why), in file order.

    Malformed: the first line other than the header; a line :func:`parse_row` refuses; a row its
    run (task, init, seed) already has, or older than the run's row before it (a run appends its
    iterations in order); a run whose rows skip an iteration (iteration 0 included), named at the
    row after the gap -- unless a malformed line lies in the gap (the row it held, presumably).
    """
    header = ",".join(COLUMNS) + "\n"
    bad: list[tuple[int, str]] = []
    rows: list[tuple[int, dict]] = []
    if lines and lines[0] != header:
        bad.append((0, f"the header is {_short(lines[0].rstrip())}, expected {header.strip()!r}"))
    last: dict[tuple[str, str, int], tuple[int, int]] = {}  # run -> (iteration, line index) of its newest row
    for i, line in enumerate(lines[1:], 1):
        try:
            r = parse_row(line, expected)
        except ValueError as e:
            bad.append((i, str(e)))
            continue
        run = (r["task"], r["init"], r["seed"])
        prev = last.get(run)
        if prev is not None and r["iteration"] <= prev[0]:
            bad.append(
                (
                    i,
                    f"iteration {r['iteration']} of {_run_name(run)} after its iteration {prev[0]} on "
                    f"line {prev[1] + 1}",
                )
            )
            continue
        if r["iteration"] != (prev[0] + 1 if prev else 0):
            since = prev[1] if prev else 0
            if not any(since < b < i for b, _ in bad):
                bad.append(
                    (
                        i,
                        f"iteration {r['iteration']} of {_run_name(run)} follows "
                        + (f"its iteration {prev[0]} on line {prev[1] + 1}" if prev else "no row of its run")
                        + ": a row is missing",
                    )
                )
        last[run] = (r["iteration"], i)
        rows.append((i, r))
    bad.sort()
    return rows, bad


def _lines(data: bytes) -> list[str]:
    """results.csv's lines, each with its "\\n" (the last without one if torn): split at "\\n"
    only, as rows are written, so that line numbers are the file's whatever bytes a damage left."""
    parts = data.decode(errors="replace").split("\n")
    return [p + "\n" for p in parts[:-1]] + ([parts[-1]] if parts[-1] else [])


def _run_name(run: tuple[str, str, int]) -> str:
    return f"{run[0]}/{run[1]}/seed {run[2]}"


def _run_of(line: str) -> str | None:
    """Which run a malformed line held, if its task, init and seed still read as such."""
    vals = line.split(",")
    if len(vals) >= 3 and vals[0] and vals[1] and vals[2].isascii() and vals[2].isdigit():
        return _run_name((vals[0], vals[1], int(vals[2])))
    return None


def _short(v: str) -> str:
    return repr(v if len(v) <= 40 else v[:37] + "...")


class RunStore:
    """Read and write one run directory (see module docstring)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.results = self.root / "results.csv"
        self._keep: str | None = None

    @property
    def keep(self) -> str:
        """Which checkpoints this run directory keeps (config.json's ``"checkpoints"``; "all" when
        it says none: directories written before the choice existed)."""
        if self._keep is None:
            try:
                self._keep = json.loads((self.root / "config.json").read_text()).get("checkpoints", "all")
            except (OSError, ValueError, AttributeError):
                self._keep = "all"
        return self._keep

    # -------------------------------------------------------------- one run at a time
    @contextlib.contextmanager
    def lock(self):
        """Hold the run directory for one process: a second ``planboot run`` on the same directory
        would compute every row twice and interleave them. Released when the process ends, however
        it ends (an flock, not a stale lock file)."""
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / ".lock"
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                other = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
                raise RunDirectoryError(
                    f"--out: {str(self.root)!r} is in use by another planboot run (pid {other}); "
                    "expected a directory no running process is using"
                ) from None
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            yield
        finally:
            os.close(fd)

    @contextlib.contextmanager
    def job_lock(self, init: str, seed: int):
        """Hold one (init, seed) run: a worker of an earlier, killed invocation that is still finishing
        the same run would otherwise append its rows twice. Blocks until the other holder is gone."""
        path = self.root / "locks" / f"{init}_seed{seed}.lock"
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)

    # -------------------------------------------------------------- config
    def mismatch(self, config: dict) -> str | None:
        """Read-only: None if the stored experiment is ``config``'s, or one ``config`` only adds arms
        to (what :meth:`init` would resume); else where they first differ."""
        try:
            old = json.loads((self.root / "config.json").read_text())
        except (OSError, ValueError):
            return "no readable config.json"
        if not isinstance(old, dict):
            return "no readable config.json"
        old, new = upgraded_config(old).get("experiment"), _normalise(config.get("experiment"))
        if old == new or adds_arms(old, new):
            return None
        return _first_difference(old, new)

    def init(self, config: dict) -> bool:
        """Create the directory for ``config``, or check it matches an existing one.

        Returns True if the directory already held this configuration (a resume).
        """
        cfg_path = self.root / "config.json"
        if cfg_path.exists():
            try:
                old = json.loads(cfg_path.read_text())
            except (OSError, ValueError):
                raise RunDirectoryError(
                    f"--out: {str(cfg_path)!r} is not a readable run configuration; "
                    "expected a new directory or an intact run directory"
                ) from None
            new = _normalise(config.get("experiment"))
            if isinstance(old, dict) and upgraded_config(old) != old:  # written by an older planboot: today's layout
                old = upgraded_config(old)
                if old.get("experiment") == new:
                    atomic_write_json(cfg_path, old)
            added = adds_arms(old.get("experiment") if isinstance(old, dict) else None, new)
            if added:  # the same experiment with more arms: theirs are added, the stored rows kept
                old = {**old, "experiment": new}
                atomic_write_json(cfg_path, old)
            if not isinstance(old, dict) or old.get("experiment") != new:
                where = _first_difference(old.get("experiment") if isinstance(old, dict) else old, new)
                raise RunDirectoryError(
                    f"--out: {str(self.root)!r} holds a run with a different configuration ({where}); "
                    "expected a new --out directory, or the command that created it (which resumes it)"
                )
            # what to keep and where to log are not the experiment: the newest command's choice holds
            for key, default in (("checkpoints", "all"), ("trackers", [])):
                want = config.get(key)
                if want is not None and old.get(key, default) != want:
                    old = {**old, key: want}
                    atomic_write_json(cfg_path, old)
            # who computes the rows this session adds: appended, never compared (a directory written
            # before config.json recorded provenance resumes as any other)
            if config.get("provenance") is not None:
                session = {"versions": config.get("versions"), **config["provenance"]}
                old = {**old, "resumed": [*old.get("resumed", []), session]}
                atomic_write_json(cfg_path, old)
            self._keep = None
            self.repair()
            return True
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write_json(cfg_path, config)
        if not self.results.exists():
            atomic_write_bytes(self.results, (",".join(COLUMNS) + "\n").encode())
        return False

    def repair(self) -> int:
        """Make ``results.csv`` whole before a resume; returns the bytes of a torn last line removed.

        A torn last line (a crash mid-write) is cut off: its row is recomputed on resume, since runs
        restart after their last complete row. A malformed line anywhere else (:func:`check_rows`) is
        replaced by the row its checkpoint carries, the file rewritten atomically; one that no
        checkpoint restores raises :class:`DamagedResults` (the file is left as it was).
        """
        if not self.results.exists():
            atomic_write_bytes(self.results, (",".join(COLUMNS) + "\n").encode())
            return 0
        fd = os.open(self.results, os.O_RDWR)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            size = os.fstat(fd).st_size
            data = os.pread(fd, size, 0)
            keep = data.rfind(b"\n") + 1
            if keep < size:
                os.ftruncate(fd, keep)
                os.fsync(fd)
            lines = _lines(data[:keep])
            _, bad = check_rows(lines, self._expected())
            if bad:
                self._restore_lines(lines, bad)
            return size - keep
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
            os.close(fd)

    def _restore_lines(self, lines: list[str], bad: list[tuple[int, str]]) -> None:
        """Put each malformed line's row back from its checkpoint (see :meth:`repair`)."""
        rows, _ = check_rows(lines, self._expected())
        fix = self._restorable(lines, rows, [i for i, _ in bad])
        unresolved = [(i, why) for i, why in bad if i not in fix]
        if unresolved:
            raise self._damaged(lines, *unresolved[0])
        new = list(lines)
        for i, row in fix.items():
            new[i] = row
        rows, still = check_rows(new, self._expected())
        if still:  # the checkpoints' rows do not make it whole (a gap, an order no row explains)
            raise self._damaged(new, *still[0])
        atomic_write_bytes(self.results, "".join(new).encode())

    def _restorable(self, lines: list[str], rows: list[tuple[int, dict]], bad: list[int]) -> dict[int, str]:
        """Which malformed lines (indices into ``lines``) a checkpoint's row restores, and with what:
        a row is a candidate for a line if no intact line holds it and the line lies between the
        rows of its run before and after it (a run's rows are appended in iteration order). Lines
        with exactly one candidate are matched, repeatedly; an ambiguous one is not restored."""
        runs: dict[tuple[str, int], dict[int, int]] = {}  # (init, seed) -> iteration -> line index
        for i, r in rows:
            runs.setdefault((r["init"], r["seed"]), {})[r["iteration"]] = i
        missing = []  # (line index bounds lo < i < hi, row text) of rows that checkpoints hold
        for d in sorted((self.root / "checkpoints").glob("*_seed*")):
            init, _, seed = d.name.rpartition("_seed")
            if not seed.isdigit():
                continue
            have = runs.get((init, int(seed)), {})
            for f in sorted(d.glob("iter_*.npz")):
                try:
                    it = int(f.stem[len("iter_") :])
                except ValueError:
                    continue
                if it in have:
                    continue
                try:
                    arrays = load_npz(f)
                except _DAMAGED:
                    continue
                if _ROW_KEY not in arrays:
                    continue
                row = str(arrays[_ROW_KEY])
                lo = max((i for k, i in have.items() if k < it), default=0)
                hi = min((i for k, i in have.items() if k > it), default=len(lines))
                missing.append((lo, hi, row))
        cands = {b: [m for m in range(len(missing)) if missing[m][0] < b < missing[m][1]] for b in bad}
        fix: dict[int, str] = {}
        taken: set[int] = set()
        # first the rows with a row of their run after them (certainly lost), then a run's next row (its
        # checkpoint may simply be newer than its last appended row: restore_row appends that one)
        for inner in (True, False):
            progress = True
            while progress:
                progress = False
                for b in bad:
                    left = [m for m in cands[b] if m not in taken and (not inner or missing[m][1] < len(lines))]
                    if b not in fix and len(left) == 1:
                        fix[b] = missing[left[0]][2]
                        taken.add(left[0])
                        progress = True
        return fix

    def _expected(self) -> dict | None:
        """What config.json says the rows may hold (see :func:`check_rows`), or None without one."""
        try:
            exp = json.loads((self.root / "config.json").read_text())["experiment"]
            task = exp["task"]["name"] if isinstance(exp["task"], dict) else exp["task"]
            inits = list(exp["inits"])
            seeds = {i: set(exp.get("arm_seeds", {}).get(i, exp["seeds"])) for i in inits}
            return {"task": str(task), "seeds": seeds, "iterations": int(exp["iterations"])}
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None

    def _damaged(self, lines: list[str], index: int, why: str, resumable: bool = False) -> DamagedResults:
        run = _run_of(lines[index])
        if resumable:
            what = "rerun the command that wrote this run directory: it restores the row from its checkpoint"
        else:
            what = "restore it from a backup or delete the run directory's rows of " + (run or "the run it belonged to")
        return DamagedResults(f"{self.results}: line {index + 1} is malformed ({why}); {what}")

    def config(self) -> dict:
        return json.loads((self.root / "config.json").read_text())

    # -------------------------------------------------------------- results
    def append(self, row: dict) -> None:
        append_line(self.results, format_row(row).encode())

    def rows(self) -> list[dict]:
        """All complete rows (a torn last line, e.g. after a power cut, is left out). A malformed
        line anywhere (:func:`check_rows`) raises :class:`DamagedResults` naming the file and the
        line; nothing is modified (a resume restores the line: :meth:`repair`)."""
        if not self.results.exists():
            return []
        lines = _lines(self.results.read_bytes())
        if lines and not lines[-1].endswith("\n"):
            lines.pop()  # torn: being written, or cut off on resume
        rows, bad = check_rows(lines, self._expected())
        if bad:
            i, why = bad[0]
            resumable = i in self._restorable(lines, rows, [b for b, _ in bad])
            raise self._damaged(lines, i, why, resumable=resumable)
        return [r for _, r in rows]

    def completed(self, task: str, init: str, seed: int) -> list[dict]:
        return sorted(
            (r for r in self.rows() if r["task"] == task and r["init"] == init and r["seed"] == seed),
            key=lambda r: r["iteration"],
        )

    # -------------------------------------------------------------- search statistics
    def updates_path(self, init: str, seed: int) -> Path:
        return self.root / "updates" / f"{init}_seed{seed}.jsonl"

    def append_update(self, init: str, seed: int, iteration: int, stats: dict) -> None:
        """Append what the search reported for its update after iteration ``iteration`` (one JSON
        line: the scalar statistics, e.g. KL, step size, demo weight, cost mean, effective samples)."""
        rec = {"iteration": int(iteration), **_scalars(stats)}
        line = (json.dumps(rec, sort_keys=True, allow_nan=False) + "\n").encode()
        path = self.updates_path(init, seed)
        path.parent.mkdir(parents=True, exist_ok=True)
        append_line(path, line)

    def updates(self, init: str, seed: int) -> list[dict]:
        """The update records of one (init, seed) by iteration; a torn last line is ignored, and an
        update redone on resume (bit-identical) is counted once."""
        path = self.updates_path(init, seed)
        if not path.exists():
            return []
        by: dict[int, dict] = {}
        for line in path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            by[int(rec["iteration"])] = rec
        return [by[i] for i in sorted(by)]

    # -------------------------------------------------------------- checkpoints
    def checkpoint_path(self, init: str, seed: int, iteration: int) -> Path:
        return self.root / "checkpoints" / f"{init}_seed{seed}" / f"iter_{iteration:04d}.npz"

    def restarts(self, init: str, seed: int, last: int | None) -> bool:
        """Whether resuming (init, seed), whose stored rows reach iteration ``last`` (None: no rows),
        recomputes the run from its start: its rows are stored without the checkpoint of their last
        iteration (a run directory copied without ``checkpoints/``, e.g. from published results).
        The runner then checks each stored row as it comes out again; the reproduction's estimate
        counts the run whole."""
        return last is not None and not self.checkpoint_path(init, seed, last).exists()

    def newest_checkpoint(self, init: str, seed: int, since: float | None = None) -> int | None:
        """The iteration of (init, seed)'s newest checkpoint on disk, or None; with ``since`` (a
        ``time.time()``), only of those written since then."""
        its = [
            int(f.stem[len("iter_") :])
            for f in self.checkpoint_path(init, seed, 0).parent.glob("iter_*.npz")
            if since is None or _mtime(f) >= since
        ]
        return max(its, default=None)

    def save_checkpoint(self, init: str, seed: int, iteration: int, arrays: dict, row: dict | None = None) -> None:
        """Write an iteration's checkpoint; ``row`` (its results.csv row) goes in it too, so that a
        row lost or torn after its checkpoint was written is restored from it (:meth:`restore_row`)."""
        if row is not None:
            arrays = {**arrays, _ROW_KEY: np.array(format_row(row))}
        path = self.checkpoint_path(init, seed, iteration)
        save_npz(path, arrays)
        if self.keep == "last":  # the new one is on disk (renamed into place): the older ones may go
            for old in path.parent.glob("iter_*.npz"):
                if old.name < path.name:
                    old.unlink(missing_ok=True)

    def load_checkpoint(self, init: str, seed: int, iteration: int) -> dict | None:
        path = self.checkpoint_path(init, seed, iteration)
        if not path.exists():
            return None
        try:
            arrays = load_npz(path)
        except _DAMAGED as e:  # written atomically: damaged later
            msg = " ".join(str(e).split())
            raise RunDirectoryError(
                f"checkpoint {str(path)!r} is damaged ({type(e).__name__}: {msg}); expected "
                "the file planboot wrote (restore it, or start a new --out directory)"
            ) from None
        arrays.pop(_ROW_KEY, None)
        return arrays

    def restore_row(self, init: str, seed: int, iteration: int) -> bool:
        """Append iteration ``iteration``'s row from its checkpoint if the checkpoint exists and holds
        one (the process died between writing the checkpoint and the row, or mid-row: a power cut).
        Returns whether a row was restored."""
        path = self.checkpoint_path(init, seed, iteration)
        if not path.exists():
            return False
        try:
            arrays = load_npz(path)
        except _DAMAGED:  # the run's resume then names the damaged file
            return False
        if _ROW_KEY not in arrays:
            return False
        append_line(self.results, str(arrays[_ROW_KEY]).encode())
        return True


def append_line(path: Path, line: bytes) -> None:
    """Append one whole line under an exclusive flock (workers append to the same file) and fsync.

    A torn last line (a writer killed mid-write, e.g. a worker process that died) is cut off first,
    so that this line is not glued to it: the torn row is recomputed when its run resumes.
    """
    fd = os.open(path, os.O_RDWR | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        size = os.fstat(fd).st_size
        if size and os.pread(fd, 1, size - 1) != b"\n":
            tail = os.pread(fd, min(size, 1 << 16), max(0, size - (1 << 16)))
            cut = tail.rfind(b"\n")
            if cut >= 0:
                os.ftruncate(fd, size - len(tail) + cut + 1)
            else:  # no line end in 64 KiB: not a torn row; end it rather than lose it
                line = b"\n" + line
        os.write(fd, line)
        os.fsync(fd)
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


# the experiment keys that say which arms ran: a configuration that differs from a stored one only by
# arms added to these (every stored arm unchanged) extends the run directory (RunStore.init)
ARM_KEYS = ("inits", "arm_seeds", "sb3")


def adds_arms(old, new) -> list[str]:
    """The arms ``new`` (an experiment's ``to_dict()``, normalised) adds to the stored ``old``, if it
    is otherwise the same experiment with every stored arm as it was (its seeds, its settings);
    else ``[]``."""
    if not isinstance(old, dict) or not isinstance(new, dict):
        return []
    strip = lambda d: {k: v for k, v in d.items() if k not in ARM_KEYS}  # noqa: E731
    if strip(old) != strip(new):
        return []
    old_inits, new_inits = list(old.get("inits", [])), list(new.get("inits", []))
    if not old_inits or any(i not in new_inits for i in old_inits):
        return []
    for key in ("arm_seeds", "sb3"):
        o, n = old.get(key) or {}, new.get(key) or {}
        if any(n.get(i) != v for i, v in o.items()):
            return []
        if any(i in old_inits and i not in o for i in n):  # a stored arm's settings may not change
            return []
    return [i for i in new_inits if i not in old_inits]


def upgraded_config(config: dict) -> dict:
    """A stored config.json with its task in today's layout (``tasks.spec.upgrade_task_dict``), as
    JSON: the defaults it fills in hold tuples, which must compare equal to a request's lists."""
    exp = config.get("experiment")
    if not isinstance(exp, dict) or not isinstance(exp.get("task"), dict):
        return config
    return {**config, "experiment": {**exp, "task": _normalise(upgrade_task_dict(exp["task"]))}}


def _first_difference(old, new, path: str = "") -> str:
    """Where two JSON values first differ, as ``key.path: stored -> requested``."""
    if isinstance(old, dict) and isinstance(new, dict):
        for k in sorted(set(old) | set(new), key=str):
            if old.get(k) != new.get(k):
                return _first_difference(old.get(k), new.get(k), f"{path}.{k}" if path else str(k))
    short = lambda v: s if len(s := json.dumps(v)) <= 40 else s[:37] + "..."  # noqa: E731
    return f"{path or 'configuration'}: stored {short(old)}, requested {short(new)}"


def _normalise(obj):
    """JSON round trip, so that a config compares equal to its stored copy."""
    return json.loads(json.dumps(obj, sort_keys=True, default=_jsonable))


def _scalar(v):
    """A JSON scalar for ``v`` (non-finite floats become None), or ``_SKIP``."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else None
    if v is None or isinstance(v, str):
        return v
    return _SKIP


_SKIP = object()


def _scalars(stats: dict) -> dict:
    """The scalar entries of a statistics dict, and dicts of scalars one level down."""
    out = {}
    for k, v in stats.items():
        if isinstance(v, dict):
            sub = {str(kk): _scalar(vv) for kk, vv in v.items()}
            if all(x is not _SKIP for x in sub.values()):
                out[str(k)] = sub
            continue
        x = _scalar(v)
        if x is not _SKIP:
            out[str(k)] = x
    return out


def _mtime(path: Path) -> float:
    """``path``'s modification time; -inf once it is gone (a checkpoint replaced meanwhile)."""
    try:
        return path.stat().st_mtime
    except FileNotFoundError:
        return -math.inf

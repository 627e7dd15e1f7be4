"""Scenes that vary every episode: the ``[variation]`` table, the contexts drawn from it, and the task
each context makes.

A task with a ``[variation]`` table is a *skill*, not one scene: every episode draws a **context**,
the offsets of the scene from the task file's, uniformly from the table's ranges::

    [variation]
    object_position = [[-0.06, 0.02], [-0.10, 0.10], [0.0, 0.0]]   # m, per world axis: [low, high]
    object_yaw = [-0.35, 0.35]                                     # rad about the vertical
    robot_home = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05]        # rad, per joint: home ± this
    object_start = [0.0, 0.05]                                     # q_O at the start: [low, high]

Every key is optional; a task without the table (or with an empty one) is one frozen scene, as the
paper's. A context is plain data, a dict of the drawn values by key (JSON as written, and what
``planboot evaluate --contexts FILE.json`` reads)::

    {"object_position": [0.01, -0.07, 0.0], "object_yaw": 0.21}

* :func:`draw` draws one from a ``numpy.random.Generator`` (the caller derives it from the run seed:
  same seed, same contexts); :func:`nominal` is the task file's own scene (all offsets 0).
* :func:`features` is the context as the policies observe it: the drawn values of the ranges that
  are not a single point, in a fixed order (:func:`feature_names`), appended to the observation of
  the MLP and SB3 policies and regressed on by the contextual DMP; :func:`context_of` is its
  inverse (a demo file's context columns, ``planning.demo_file``).
* :func:`task_at` is the task in that context: the object's base (and every fixture, which moves
  with the object as one rigid scene) moved and turned, the robot's home and the object's start
  offset. The planner plans on it (Algorithm 2 per context); the engine moves to it without
  rebuilding the world (``Engine.place``).

The object turns by ``object_yaw`` about the vertical through its base position; fixtures turn
about the same axis, so a tee stays under its ball. Units: metres, radians, q_O in its joint's units.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planboot.errors import TaskError

# a task is a tasks.spec.TaskSpec (not imported: spec imports this module for its [variation] table)
TaskSpec = Any

KEYS = ("object_position", "object_yaw", "robot_home", "object_start")
AXES = ("x", "y", "z")


@dataclass(frozen=True)
class VariationSpec:
    """``[variation]``: the ranges a scene's context is drawn from, uniformly, per episode.

    ``object_position``: three ``[low, high]`` offsets of the object's base from its task-file
    position, one per world axis (m); ``object_yaw``: ``[low, high]`` about the vertical (rad);
    ``robot_home``: per arm joint, the half-width of a uniform offset of the start configuration
    (rad); ``object_start``: ``[low, high]`` of q_O at the start. Empty: not varied."""

    object_position: tuple[tuple[float, ...], ...] = ()
    object_yaw: tuple[float, ...] = ()
    robot_home: tuple[float, ...] = ()
    object_start: tuple[float, ...] = ()
    # a fresh scene of the suite's own randomisation per episode (a suite that draws scenes: its
    # ``complete`` writes that randomisation's ranges into the keys above, e.g. Meta-World's object position)
    suite: bool = False
    # evaluation (planboot run): the contexts of each iteration's row (the first of the final set),
    # and of the final policies' evaluation (evaluation.json), drawn with EVALUATION_SEED
    curve_contexts: int = field(default=5, metadata={"positive": True, "at_most": 10_000})
    final_contexts: int = field(default=20, metadata={"positive": True, "at_most": 100_000})

    @property
    def varied(self) -> bool:
        """Whether any range is wider than a point (else the task is one scene)."""
        return bool(feature_slots(self))

    def check(self, prefix: str, task: TaskSpec) -> None:
        """Reversed ranges, wrong lengths, and ranges that put the object inside the robot: one line each."""
        if self.object_position:
            if len(self.object_position) != 3:
                raise TaskError(
                    f"{prefix}.object_position: got {len(self.object_position)} ranges; expected 3 "
                    "([low, high] per world axis x, y, z, in m)"
                )
            for axis, r in zip(AXES, self.object_position):
                _check_range(f"{prefix}.object_position.{axis}", r)
        for key in ("object_yaw", "object_start"):
            r = getattr(self, key)
            if r:
                _check_range(f"{prefix}.{key}", r)
        if self.object_yaw and max(abs(v) for v in self.object_yaw) > math.pi:
            raise TaskError(f"{prefix}.object_yaw: got {list(self.object_yaw)!r}; expected a range within [-pi, pi]")
        n = len(task.robot.home)
        if self.robot_home:
            if len(self.robot_home) != n:
                raise TaskError(
                    f"{prefix}.robot_home: got {len(self.robot_home)} values; expected {n} (one half-width per "
                    "arm joint, rad)"
                )
            if min(self.robot_home) < 0:
                raise TaskError(f"{prefix}.robot_home: got {list(self.robot_home)!r}; expected half-widths >= 0")
        self.check_clear_of_robot(prefix, task)

    def check_clear_of_robot(self, prefix: str, task: TaskSpec) -> None:
        """The object's base, moved anywhere in the ranges, stays out of the robot's base: its
        horizontal distance from the robot's base is at least ``ROBOT_CLEARANCE`` at every corner."""
        if not self.object_position:
            return
        base = np.asarray(task.robot.base_position, dtype=float)
        obj = np.asarray(task.object.base_position, dtype=float)
        (xl, xh), (yl, yh) = self.object_position[0], self.object_position[1]
        for dx in (xl, xh):
            for dy in (yl, yh):
                d = math.hypot(obj[0] + dx - base[0], obj[1] + dy - base[1])
                if d < ROBOT_CLEARANCE:
                    raise TaskError(
                        f"{prefix}.object_position: the corner ({dx:+g}, {dy:+g}) m puts the object's base "
                        f"{d:.3f} m from the robot's base; expected ranges that keep it at least "
                        f"{ROBOT_CLEARANCE} m away (outside the robot)"
                    )


ROBOT_CLEARANCE = 0.25  # m: the object's base at least this far (horizontally) from the robot's base


def _check_range(key: str, r: tuple[float, ...]) -> None:
    if len(r) != 2:
        raise TaskError(f"{key}: got {list(r)!r}; expected [low, high]")
    if r[0] > r[1]:
        raise TaskError(f"{key}: got {list(r)!r}; expected low <= high (the range is reversed)")


def feature_slots(v: VariationSpec) -> list[tuple[str, int | None, float, float]]:
    """(key, index or None, low, high) of every varied value (a range wider than a point), in the
    features' order: object_position x, y, z, object_yaw, object_start, robot_home per joint (the
    home's range is ``[-w, w]``)."""
    out = []
    for i, r in enumerate(v.object_position):
        if r[1] > r[0]:
            out.append(("object_position", i, float(r[0]), float(r[1])))
    for key in ("object_yaw", "object_start"):
        r = getattr(v, key)
        if r and r[1] > r[0]:
            out.append((key, None, float(r[0]), float(r[1])))
    for j, w in enumerate(v.robot_home):
        if w > 0:
            out.append(("robot_home", j, -float(w), float(w)))
    return out


def feature_names(v: VariationSpec) -> list[str]:
    """The names of :func:`features`' entries (``object_position.x``, ``object_yaw``, ``robot_home.3``)."""
    return [
        key if i is None else f"{key}.{AXES[i] if key == 'object_position' else i}" for key, i, _, _ in feature_slots(v)
    ]


def nominal(v: VariationSpec, task: TaskSpec) -> dict[str, Any]:
    """The task file's own scene as a context: every offset 0 (object_start: the task's start)."""
    ctx: dict[str, Any] = {}
    if v.object_position:
        ctx["object_position"] = [0.0, 0.0, 0.0]
    if v.object_yaw:
        ctx["object_yaw"] = 0.0
    if v.robot_home:
        ctx["robot_home"] = [0.0] * len(v.robot_home)
    if v.object_start:
        ctx["object_start"] = float(task.object.start)
    return ctx


def draw(v: VariationSpec, rng: np.random.Generator) -> dict[str, Any]:
    """One context, uniform in every range, from ``rng`` (always the same number of draws per key, so
    the same generator gives the same contexts whatever the ranges' widths)."""
    ctx: dict[str, Any] = {}
    if v.object_position:
        ctx["object_position"] = [float(rng.uniform(lo, hi)) for lo, hi in v.object_position]
    if v.object_yaw:
        ctx["object_yaw"] = float(rng.uniform(*v.object_yaw))
    if v.robot_home:
        ctx["robot_home"] = [float(rng.uniform(-w, w)) for w in v.robot_home]
    if v.object_start:
        ctx["object_start"] = float(rng.uniform(*v.object_start))
    return ctx


def draw_many(v: VariationSpec, rng: np.random.Generator, n: int) -> list[dict[str, Any]]:
    return [draw(v, rng) for _ in range(n)]


EVALUATION_KEY = 0xE7A1  # evaluation contexts: generator key [EVALUATION_KEY, 0, seed], which no training draw uses


def evaluation_contexts(v: VariationSpec, n: int, seed: int = 0) -> list[dict[str, Any]]:
    """``n`` contexts drawn for evaluation with ``seed`` (``planboot evaluate --seed``; the run's own
    evaluation uses seed 0): training draws its contexts from other keys (the planning seed's, the
    run seed's), so none of these is a training scene but by chance. The first ``k`` of ``n`` are
    the same for any ``n >= k`` (an iteration's row evaluates on the first ``curve_contexts``)."""
    return draw_many(v, np.random.default_rng([EVALUATION_KEY, 0, int(seed)]), n)


def features(v: VariationSpec, ctx: Mapping[str, Any]) -> np.ndarray:
    """(n_features,) the context's varied values in :func:`feature_slots`' order (a key the context
    leaves out reads as its nominal value)."""
    out = []
    for key, i, _, _ in feature_slots(v):
        value = ctx.get(key)
        if value is None:
            out.append(0.0)
        else:
            out.append(float(value if i is None else value[i]))
    return np.asarray(out, dtype=float)


def context_of(v: VariationSpec, task: TaskSpec, feats) -> dict[str, Any]:
    """The context whose :func:`features` are ``feats`` (n_features values in :func:`feature_slots`'
    order), the inverse of :func:`features`: the task file's scene (:func:`nominal`) with each
    varied value set (``object_position[i]``, ``object_yaw``, ``object_start``, ``robot_home[j]``);
    what a demo file's context columns (``planning.demo_file``) are read into."""
    slots = feature_slots(v)
    feats = [float(x) for x in np.asarray(feats, dtype=float).reshape(-1)]
    if len(feats) != len(slots):
        raise ValueError(
            f"context_of: got {len(feats)} features; expected {len(slots)} ({', '.join(feature_names(v))})"
        )
    ctx = nominal(v, task)
    for (key, i, _, _), x in zip(slots, feats):
        if i is None:
            ctx[key] = x
        else:
            ctx[key][i] = x
    return ctx


def in_range(v: VariationSpec, ctx: Mapping[str, Any], tol: float = 1e-12) -> bool:
    """Whether every value of ``ctx`` lies in the task's ranges (a key the task does not vary: only
    its nominal value is in range)."""
    for key in KEYS:
        if key not in ctx:
            continue
        value = ctx[key]
        if key == "object_position":
            ranges = v.object_position or ((0.0, 0.0),) * 3
            if any(not lo - tol <= x <= hi + tol for x, (lo, hi) in zip(value, ranges)):
                return False
        elif key == "robot_home":
            widths = v.robot_home or (0.0,) * len(value)
            if any(abs(x) > w + tol for x, w in zip(value, widths)):
                return False
        else:
            lo, hi = getattr(v, key) or (0.0, 0.0)
            if not lo - tol <= float(value) <= hi + tol:
                return False
    return True


def parse_context(ctx: Any, task: TaskSpec, where: str = "context") -> dict[str, Any]:
    """A context from JSON (``planboot evaluate --contexts FILE.json``), checked: an object whose keys
    are ``[variation]`` keys, with a list of 3 numbers for object_position, one per arm joint for
    robot_home, a number for object_yaw and object_start. One-line :class:`TaskError` otherwise."""
    if not isinstance(ctx, Mapping):
        raise TaskError(f"{where}: got {ctx!r}; expected an object with any of the keys {', '.join(KEYS)}")
    out: dict[str, Any] = {}
    for key, value in ctx.items():
        if key not in KEYS:
            raise TaskError(f"{where}.{key}: unknown key; accepted keys are {', '.join(KEYS)}")
        n = 3 if key == "object_position" else len(task.robot.home) if key == "robot_home" else None
        if n is None:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise TaskError(f"{where}.{key}: got {value!r}; expected a finite number")
            out[key] = float(value)
        else:
            if (
                not isinstance(value, list)
                or len(value) != n
                or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in value)
            ):
                raise TaskError(f"{where}.{key}: got {value!r}; expected a list of {n} finite numbers")
            out[key] = [float(x) for x in value]
    return out


def _yaw_about(yaw: float, pivot: np.ndarray, position, rpy) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """A body's (position, rpy) turned by ``yaw`` about the vertical through ``pivot``."""
    from scipy.spatial.transform import Rotation

    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(position, dtype=float) - pivot
    moved = pivot + np.array([c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]])
    if yaw == 0.0:
        return tuple(float(x) for x in moved), tuple(float(x) for x in rpy)
    r = Rotation.from_euler("z", yaw) * Rotation.from_euler("xyz", rpy)
    return tuple(float(x) for x in moved), tuple(float(x) for x in r.as_euler("xyz"))


def task_at(task: TaskSpec, ctx: Mapping[str, Any]) -> TaskSpec:
    """``task`` in context ``ctx``: the object (and every fixture) moved by ``object_position`` and
    turned by ``object_yaw`` about the vertical through the object's base; the robot's home offset by
    ``robot_home``; q_O starting at ``object_start``. The nominal context gives ``task`` itself
    (equal, field for field)."""
    offset = np.asarray(ctx.get("object_position", (0.0, 0.0, 0.0)), dtype=float)
    yaw = float(ctx.get("object_yaw", 0.0))
    o = task.object
    pivot = np.asarray(o.base_position, dtype=float)
    changes: dict[str, Any] = {}
    if offset.any() or yaw != 0.0:
        pos, rpy = _yaw_about(yaw, pivot, o.base_position, o.base_rpy)
        pos = tuple(float(x) for x in np.asarray(pos) + offset)
        obj = dataclasses.replace(o, base_position=pos, base_rpy=rpy)
        fixtures = []
        for f in task.fixtures:
            fpos, frpy = _yaw_about(yaw, pivot, f.base_position, f.base_rpy)
            fixtures.append(
                dataclasses.replace(f, base_position=tuple(float(x) for x in np.asarray(fpos) + offset), base_rpy=frpy)
            )
        changes["object"] = obj
        changes["fixtures"] = tuple(fixtures)
    if "object_start" in ctx and float(ctx["object_start"]) != task.object.start:
        changes["object"] = dataclasses.replace(changes.get("object", o), start=float(ctx["object_start"]))
    home = ctx.get("robot_home")
    if home is not None and any(h != 0.0 for h in home):
        r = task.robot
        changes["robot"] = dataclasses.replace(r, home=tuple(float(q + h) for q, h in zip(r.home, home)))
    if not changes:
        return task
    return dataclasses.replace(task, **changes)


def scene_only(task: TaskSpec) -> TaskSpec:
    """``task`` as one frozen scene (its ``[variation]`` emptied): the paper's task of the nominal scene."""
    return dataclasses.replace(task, variation=VariationSpec())


__all__ = [
    "KEYS",
    "VariationSpec",
    "context_of",
    "draw",
    "draw_many",
    "evaluation_contexts",
    "feature_names",
    "feature_slots",
    "features",
    "in_range",
    "nominal",
    "parse_context",
    "scene_only",
    "task_at",
]

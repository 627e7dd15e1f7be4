"""Why stage 4 (``robot_path``) could not reach or follow the grasp, in the task file's words.

Each function turns what the IK found (:mod:`planboot.planning.ik_follower`) into one line that names
the problem and the change most likely to help (:func:`fix_hint`), and a short form that
``approach = "auto"`` lists for each direction it rejects. :func:`failure` makes the
:class:`~planboot.errors.PlanningError` that carries both, the short form and whether the point is out of
reach as its :class:`~planboot.errors.Diagnosis`.
"""

from __future__ import annotations

import numpy as np

from planboot.errors import Diagnosis, PlanningError
from planboot.planning.ik_follower import FollowResult, PregraspSearch

__all__ = [
    "fix_hint",
    "roll_hint",
    "closest_words",
    "where",
    "contacts",
    "unreachable_or_blocked",
    "follow_words",
    "failure",
    "nearness",
    "none_reaches",
]


def roll_hint(task) -> str:
    """The roll's part of a hint: ``', or set object.grasp_roll = "free"'`` while the roll is fixed."""
    return ', or set object.grasp_roll = "free"' if task.object.grasp_roll == "fixed" else ""


def closest_words(position_error: float, rotation_error: float, far: bool) -> tuple[str, bool]:
    """The closest failed IK attempt in words, ``" (closest: 3.2 cm and 7.1° off)"``, and whether
    only its angle is off (within 1 cm, more than 1° off, and the point within reach)."""
    words = f" (closest: {100 * position_error:.1f} cm and {np.degrees(rotation_error):.1f}° off)"
    return words, position_error < 0.01 and rotation_error > np.deg2rad(1.0) and not far


def fix_hint(task, *, far: bool, angle_only: bool = False) -> str:
    """The change most likely to help, in the task file's words (a free object has no
    ``object.approach``: it is approached along its axis)."""
    roll = roll_hint(task)
    approach = (
        ""
        if task.object.free
        else 'object.approach (or "auto")'
        if task.object.approach != "auto"
        else "object.approach (to a direction other than auto's)"
    )
    if far:
        return "move the object (or robot.base_position) nearer the robot"
    if angle_only and approach:
        return f"the point is within reach but not along this approach: change {approach}{roll}"
    if angle_only:
        return f"the point is within reach but not with the tool along object.axis{roll}"
    return f"move the object, or change {approach + ' or ' if approach else ''}robot.tool_offset{roll}"


def where(scene, task, point) -> tuple[str, bool]:
    """'1.12 m from the robot's base, 0.99 m from its shoulder 'j2' (the arm reaches 0.95 m from
    there)', and whether the point is beyond (or at the very edge of) that reach (the planner's
    model measures it: ``PlannerModel.arm_reach``)."""
    base = float(np.linalg.norm(np.asarray(point) - np.asarray(task.robot.base_position, dtype=float)))
    r = scene.arm_reach()
    dist = float(np.linalg.norm(np.asarray(point) - r.shoulder))
    return (
        f"{base:.2f} m from the robot's base and {dist:.2f} m from its shoulder {r.joint!r}, which reaches "
        f"{r.reach:.2f} m at most"
    ), dist > 0.97 * r.reach


def contacts(scene, validity, qs, limit: int = 3) -> str:
    """The contacts of colliding configurations ``qs``, aggregated: each touching pair, how close
    (the worst over ``qs``) and in how many of them."""
    pairs: dict[tuple, list] = {}
    for q in qs:
        seen = {}
        for a, b, c, d in validity.collisions(q):
            seen[(a, b, c)] = min(d, seen.get((a, b, c), np.inf))
        for key, d in seen.items():
            pairs.setdefault(key, []).append(d)
    ranked = sorted(pairs.items(), key=lambda kv: (-len(kv[1]), min(kv[1])))
    words = [
        scene.contact_words((*key, min(ds))) + (f" (in {len(ds)} of {len(qs)})" if len(qs) > 1 else "")
        for key, ds in ranked[:limit]
    ]
    more = f" and {len(ranked) - limit} more" if len(ranked) > limit else ""
    return "; ".join(words) + more if words else "no contact"


def unreachable_or_blocked(scene, task, search: PregraspSearch, position, validity) -> tuple[str, str, bool]:
    """Why no pre-grasp configuration was found: one line that names the likely fix, a short form
    (``approach = "auto"`` lists it for each direction it rejects), and whether it is out of reach."""
    at = np.round(np.asarray(position), 3).tolist()
    place, far = where(scene, task, position)
    if search.solutions == 0:
        c = search.closest
        close, angle_only = closest_words(c.position_error, c.rotation_error, far) if c is not None else ("", False)
        return (
            f"unreachable: no IK solution within the joint limits for the pre-grasp (tool point at {at}){close}, "
            f"{place}: " + fix_hint(task, far=far, angle_only=angle_only),
            f"unreachable{close}",
            far,
        )
    return (
        f"blocked: {search.solutions} IK solution{'s' if search.solutions > 1 else ''} reach the pre-grasp (tool "
        f"point at {at}) but every one collides: {contacts(scene, validity, search.blocked)}: "
        + fix_hint(task, far=False),
        f"blocked ({contacts(scene, validity, search.blocked, limit=1)})",
        False,
    )


def follow_words(scene, task, fol: FollowResult, targets, what: str, total: str = "") -> tuple[str, str]:
    """Why a follow stopped early (``fol.stop_detail``): one line that names the likely fix, and a
    short form."""
    d = fol.stop_detail or {}
    head = f"{what} ended at {100 * fol.reached_fraction:.0f}%{total} ({fol.stop_reason})"
    short = f"{what} ended at {100 * fol.reached_fraction:.0f}% ({fol.stop_reason})"
    i = d.get("pose", fol.n_reached)
    place, far = where(scene, task, targets[min(i, len(targets) - 1)])
    if fol.stop_reason == "ik_failed":
        close, angle_only = (
            closest_words(d["position_error"], d["rotation_error"], far) if "position_error" in d else ("", False)
        )
        return (
            f"{head}: no IK solution within the joint limits for the next pose{close}, its tool point {place}: "
            + fix_hint(task, far=far, angle_only=angle_only),
            short,
        )
    if fol.stop_reason == "joint_jump":
        name = scene.robot.joint_names[d["joint"]] if "joint" in d else "a joint"
        roll = roll_hint(task)
        change = "move the object" if task.object.free else 'change object.approach (or "auto") or move the object'
        if task.object.approach == "auto":
            change = "move the object, or write another object.approach than auto's"
        return (
            f"{head}: the next pose needs {name!r} to turn {d.get('jump', float('nan')):.2f} rad at once (a joint "
            f"limit or a singularity is in the way): {change}{roll}",
            short,
        )
    if fol.stop_reason == "collision":
        hits = sorted(d.get("collisions", []), key=lambda h: h[3])[:3]
        words = "; ".join(scene.contact_words(h) for h in hits) or "a contact"
        return f"{head}: at the next pose {words}: " + fix_hint(task, far=False), short
    return head, short


def failure(message: str, short: str, far: bool = False, near: float = 0.0) -> PlanningError:
    """The stage's error: ``message`` for the user, ``short`` (what ``approach = "auto"`` says of a
    direction it rejects), ``far`` (the point is beyond the arm's reach) and ``near`` (how near it
    came, ``errors.Diagnosis``) as its diagnosis."""
    return PlanningError("robot_path", message, Diagnosis(short, far, near))


def nearness(search: PregraspSearch) -> float:
    """``Diagnosis.near`` of a pre-grasp search that found no candidate: 0 when solutions exist but
    collide, otherwise minus the closest attempt's error (1 per cm plus 1 per 10°)."""
    c = search.closest
    if search.solutions or c is None:
        return 0.0 if search.solutions else -np.inf
    return -(c.position_error / 0.01 + np.degrees(c.rotation_error) / 10.0)


def none_reaches(task, records: list[dict], group: bool = False) -> str:
    """``approach = "auto"``'s message when no direction reaches the grasp: each direction's short
    reason (``records``: ``approach``, ``short``, ``far``; with ``group``, the directions that
    failed for the same reason together), and the hint without the approach (auto has tried them)."""
    grouped: dict = {}  # with group: the directions that failed for the same reason, in one entry
    for k, r in enumerate(records):
        grouped.setdefault(r["short"] if group else k, (r["short"], []))[1].append(r["approach"])
    why = "; ".join(f"{', '.join(labels)}: {short}" for short, labels in grouped.values())
    hint = fix_hint(task, far=any(r["far"] for r in records)).replace(
        "object.approach (to a direction other than auto's) or ", ""
    )
    return f'approach = "auto": none of the {len(records)} directions reaches the grasp: {why}: {hint}'

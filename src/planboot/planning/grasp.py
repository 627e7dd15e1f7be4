"""Stage 2 of Algorithm 2: ``EstimateGrasp(C_O, f_O)``.

The grasp is chosen semantically: the kinematic model's grasp frame -- the task's grasp link (a
handle), or for a free object the contact point on its surface (the ball's -y side) -- is the grasp
point. The tool moves into it along the *approach* direction, and its z axis is aligned with that
direction at the grasp:

* by default the grasp link's +z;
* ``object.approach = [x, y, z]``: that direction in the grasp link's frame;
* ``object.approach = "auto"``: ``planning.demos.choose_approach`` tries the 26 directions of
  :func:`sphere_directions` (with a grasp link's origin as the grasp point: its ±x, ±y and ±z only)
  and the horizontal direction from the robot's base to the grasp point, and keeps the one whose
  pre-grasp is reachable and collision-free and whose follow gets furthest along the grasp path,
  refining the best locally (:func:`around`). This is the
  paper's "choosing a part semantically" without a hand-made frame: the part (the grasp point) is
  given, the direction is found.

The result ``g`` is a *local* pose, fixed to the moving link, so the grasp path follows it through
the object's motion.

Where the grasp point is (``object.grasp_point``):

* ``"surface"`` (default, wherever the grasp link has collision geometry): the grasp point comes from
  the part itself, per approach direction (:func:`surface_grasp`, on the planner's model's PyBullet
  collision queries, ``planning.part``):

  - a tool that *pushes* (a bare flange, a hook, or a hand whose fingers are held shut) touches the
    face of the part that the object's motion pushes against. That face is where the line of the
    grasp link origin's motion at the object's start (the object path's direction there, in the
    grasp link's frame) enters the part from behind: the face whose outward normal ``n`` looks
    back along the motion. The tool point's target is the point where that line meets the face,
    moved out along ``n`` by the backoff (the planning margin plus 5 mm) plus the tool head's
    half-width towards the face times the sine of the angle between the approach and ``-n`` (so the
    rim of a tool coming in slantwise, or sideways along the face, clears the face by the backoff
    too). A head that is not round (the Panda's hand) turns its narrowest side to the face and
    holds that roll. An approach that would come through the part, from behind that face, is not
    tried;
  - a hand whose fingers are open (``planning.part.ToolShape.straddles``) straddles the part: the
    tool point's target is the middle of the part on the line through the grasp link's origin
    along the approach, and the fingers close across the narrowest width of the part
    perpendicular to the approach (searched every 15° of roll), which must fit the opening with
    the margin on each side; the roll is then held (a 6-D IK task).

* ``"origin"``: the grasp link's origin, whatever the approach (the built-in tasks: their hand-made
  frames, a link with no geometry, already put the origin where the tool should be). A grasp link
  with no collision geometry always uses its origin.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from planboot.errors import Diagnosis, PlanningError
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.part import LinkGeometry, ToolShape, side

Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Grasp:
    """A grasp ``g``: pose of the tool in the frame of the joint's moving link, plus the approach.

    Attributes
    ----------
    T_local:
        (4, 4) the tool frame at contact, in the joint's child-link frame: its origin is the grasp
        point and its +z the approach direction (the tool moves along +z into the grasp).
    approach:
        The unit approach direction in the *grasp link's* frame (the task file's ``object.approach``;
        +z by default), for reports.
    approach_distance:
        Stand-off of the pre-grasp pose along ``-approach``, metres.
    contact:
        The tool touches the object at the grasp (a point on its surface to push or strike from),
        rather than reaching in around a handle without touching it: the move in from the pre-grasp
        may then touch the object's moving links.
    label:
        How the approach was chosen: ``"+z"`` (the grasp link's own), another of the sphere's
        directions (``"-x"``, ``"+x-z"``, ``"+x+y+z"``, ...), ``"base"`` (horizontal from the robot's
        base), or the given (or refined) direction.
    fixed_roll:
        The roll about the approach is held whatever ``object.grasp_roll`` says (fingers straddling
        the part must close across it).
    """

    T_local: np.ndarray
    approach: np.ndarray
    approach_distance: float
    contact: bool = False
    label: str = "+z"
    fixed_roll: bool = False


def align_z(direction) -> np.ndarray:
    """(3, 3): the smallest rotation that takes +z to the unit vector ``direction`` (the identity
    for +z itself, a half turn about x for -z)."""
    a = np.asarray(direction, dtype=float)
    a = a / np.linalg.norm(a)
    c = float(np.dot(Z, a))
    if c > 1.0 - 1e-12:
        return np.eye(3)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(Z, a)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)  # Rodrigues' formula for the rotation taking Z to a


def estimate_grasp(
    model: ObjectModel, approach_distance: float, approach=None, label: str | None = None, surface=None
) -> Grasp:
    """The grasp, approached along ``approach`` (a direction in the grasp frame; default its +z).

    Without ``surface`` (``object.grasp_point = "origin"``, or a grasp link without geometry): the
    model's grasp frame (a handle, or a contact point on a free body) is the grasp, and the tool
    frame is the grasp frame turned by the smallest rotation that takes its +z to ``approach``.
    With ``surface`` (:func:`grasp_surface`): the point on the part's surface of
    :func:`surface_grasp`, in the grasp link's frame (so noise on the grasp point moves it too).

    Raises PlanningError(stage="estimate_grasp") when the surface grasp has no point along this
    approach (the fingers do not fit across the part; the approach comes through the part)."""
    a = Z.copy() if approach is None or len(approach) == 0 else np.asarray(approach, dtype=float)
    a = a / np.linalg.norm(a) + 0.0  # + 0.0: no -0.0 in reports
    T = model.T_joint_grasp.copy()
    fixed_roll = False
    if surface is not None:
        point, R, fixed_roll = surface_grasp(surface, a)
        local = np.eye(4)
        local[:3, :3], local[:3, 3] = R, point
        T = T @ local
    elif not np.array_equal(a, Z):
        T[:3, :3] = T[:3, :3] @ align_z(a)
    if label is None:
        label = "+z" if np.array_equal(a, Z) else _vector_label(a)
    return Grasp(
        T_local=T,
        approach=a,
        approach_distance=float(approach_distance),
        contact=model.surface_grasp,
        label=label,
        fixed_roll=fixed_roll,
    )


BACKOFF = 0.005  # m beyond the planning margin: the strict check flags anything within the margin
ROLL_STEP = 15.0  # degrees between the rolls a straddle's width is measured at
BEHIND = 0.05  # cos: an approach with (approach . n) above this comes through the part to the pushed face


@dataclass(frozen=True)
class Surface:
    """What a surface grasp point is computed from (:func:`grasp_surface`): the part's geometry, the
    tool, the backoff from the surface (m), the unit direction of the grasp link origin's motion at
    the object's start (in the grasp link's frame; None if it does not move) and, for a tool that
    pushes, the face the motion pushes against: (point, outward normal) in the grasp link's frame."""

    part: LinkGeometry
    tool: ToolShape
    backoff: float
    motion: np.ndarray | None
    face: tuple[np.ndarray, np.ndarray] | None


def motion_direction(model: ObjectModel) -> np.ndarray | None:
    """The unit direction the grasp link's origin moves in at the object's start, towards the goal,
    in the grasp link's frame (a derivative of f_O by a central difference); None when the origin
    lies on a revolute joint's axis."""
    h = 1e-4 * (1.0 if model.goal > model.start else -1.0)
    T0, T1 = model.grasp_transforms(np.array([model.start, model.start + h]))
    v = T0[:3, :3].T @ (T1[:3, 3] - T0[:3, 3])
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else None


def grasp_surface(scene, task, model: ObjectModel) -> Surface | None:
    """The surface of ``object.grasp_point = "surface"`` on the planner's model ``scene`` (its
    ``grasp_part`` and ``tool_shape``), or None for the grasp link's origin (``"origin"``, a free
    object, or a grasp link without collision geometry).

    Raises PlanningError(stage="estimate_grasp") for a tool that pushes when no face of the part is
    pushed by the object's motion (the grasp link's origin does not move, or the line of its motion
    misses the part)."""
    if task.object.free or task.object.grasp_point == "origin":
        return None
    part = scene.grasp_part()
    if part is None:
        return None
    tool = scene.tool_shape()
    v = motion_direction(model)
    face = None
    if not tool.straddles:
        if v is None:
            raise PlanningError(
                "estimate_grasp",
                f"no face of the part is pushed by its motion: {task.object.grasp_link!r}'s origin lies on the "
                f"axis of {task.object.joint!r}, so it does not move: move the grasp link's origin onto the part "
                'where the tool should push, or set object.grasp_point = "origin" with a hand-made frame',
            )
        face = part.through(np.zeros(3), v)
        if face is None:
            raise PlanningError(
                "estimate_grasp",
                f"no face of the part is pushed by its motion: the line of {task.object.grasp_link!r}'s motion "
                f"through its origin (along {np.round(v, 3).tolist()} in its frame) misses the part's geometry: put "
                'the link\'s origin inside the part, or set object.grasp_point = "origin" with a hand-made frame',
            )
    return Surface(part, tool, task.planning.collision_margin + BACKOFF, v, face)


def surface_grasp(surface: Surface, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """The tool point's target, the tool's orientation (in the grasp link's frame) and whether the
    roll is held, for the unit approach ``a`` (see the module docstring for the rule).

    Raises PlanningError(stage="estimate_grasp") when ``a`` comes through the part to the pushed
    face, or when the fingers do not fit across the part."""
    if surface.face is not None:  # a tool that pushes: the face the motion pushes against
        point, n = surface.face
        c = float(np.dot(a, n))
        if c > BEHIND:
            short = "comes through the part (from behind the face its motion pushes)"
            raise PlanningError(
                "estimate_grasp", f"approach {np.round(a, 3).tolist()} {short}", Diagnosis(short, near=-np.inf)
            )
        m = n - c * a  # the face's normal across the approach: its length is the sine of the slant
        sine = float(np.linalg.norm(m))
        tool = surface.tool
        if sine < 1e-9 or tool.round:
            return point + n * (surface.backoff + tool.radius * sine), align_z(a), False
        k = int(np.argmin(tool.half_widths))  # turn the head's narrowest side to the face, and hold it
        u = side(k)
        B_tool = np.column_stack([u, np.cross(Z, u), Z])
        B_part = np.column_stack([-m / sine, np.cross(a, -m / sine), a])
        return point + n * (surface.backoff + tool.half_widths[k] * sine), B_part @ B_tool.T, True
    # fingers: straddle the part across its narrowest width perpendicular to the approach
    part, tool = surface.part, surface.tool
    enter, leave = part.through(np.zeros(3), a), part.through(np.zeros(3), -a)
    centre = 0.5 * (enter[0] + leave[0]) if enter is not None and leave is not None else np.zeros(3)
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    best = None
    for k in range(int(round(180.0 / ROLL_STEP))):
        th = np.deg2rad(k * ROLL_STEP)
        u = np.cos(th) * e1 + np.sin(th) * e2
        w = part.width(centre, u)
        if w is not None and (best is None or w < best[0] - 1e-6):
            best = (w, u)
    width = 0.0 if best is None else best[0]
    need = width + 2.0 * surface.backoff
    if need > tool.opening:
        short = (
            f"the fingers do not fit across the part (opening {100 * tool.opening:.1f} cm, part {100 * width:.1f} cm)"
        )
        raise PlanningError(
            "estimate_grasp",
            f"{short}: across its narrowest width perpendicular to the approach {np.round(a, 3).tolist()}, with "
            f"{100 * surface.backoff:.1f} cm clear on each side",
            Diagnosis(short, near=-np.inf),
        )
    u = best[1] if best is not None else e1
    f = tool.finger_axis - np.dot(tool.finger_axis, Z) * Z  # the fingers' line, across the tool's z
    f /= np.linalg.norm(f)
    B_tool = np.column_stack([f, np.cross(Z, f), Z])
    B_part = np.column_stack([u, np.cross(a, u), a])
    return centre, B_part @ B_tool.T, True


def _vector_label(a: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in a) + "]"


def sphere_directions() -> list[tuple[str, np.ndarray]]:
    """The 26 directions ``approach = "auto"`` samples over the sphere: from the centre of a cube to
    its 6 faces, 12 edges and 8 corners (every (i, j, k) in {-1, 0, 1}³ but 0, normalised; 35° to
    55° apart), labelled by their signed axes (``"-x"``, ``"+x-z"``, ``"+x+y+z"``), faces first."""
    out = []
    for n in (1, 2, 3):
        for v in itertools.product((1, -1, 0), repeat=3):
            if sum(abs(c) for c in v) != n:
                continue
            label = "".join(f"{'+' if c > 0 else '-'}{axis}" for c, axis in zip(v, "xyz", strict=True) if c)
            out.append((label, np.asarray(v, dtype=float) / np.sqrt(n)))
    return out


def approach_candidates(model: ObjectModel, robot_base) -> list[tuple[str, np.ndarray]]:
    """The directions ``approach = "auto"`` tries, in the grasp link's frame, in the order that breaks
    the last ties: the grasp link's +z (its own), the horizontal direction from the robot's base to
    the grasp point at the object's start (dropped when within 10° of another), then +x, -x, +y,
    -y, -z, and the other 20 of :func:`sphere_directions`."""
    T = model.grasp_transforms(np.array([model.start]))[0]
    out = [("+z", Z.copy())]
    d = T[:3, 3] - np.asarray(robot_base, dtype=float)
    d[2] = 0.0
    rest = [(label, a) for label, a in sphere_directions() if label != "+z"]
    if np.linalg.norm(d) > 1e-6:
        local = T[:3, :3].T @ (d / np.linalg.norm(d))
        if all(float(np.dot(local, a)) < np.cos(np.deg2rad(10.0)) for _, a in out + rest):
            out.append(("base", local))
    return out + rest


def around(direction, angle: float) -> list[np.ndarray]:
    """Four unit directions ``angle`` (rad) from ``direction``, turned towards ±e1 and ±e2 of a frame
    across it: the local refinement of ``approach = "auto"``."""
    a = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    e1 = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return [np.cos(angle) * a + np.sin(angle) * e for e in (e1, -e1, e2, -e2)]

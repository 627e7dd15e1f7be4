"""Stage 2 of Algorithm 2: ``EstimateGrasp(C_O, f_O)``.

The grasp is chosen semantically: the kinematic model's grasp frame -- the task's grasp link (a
handle), or for a free object the contact point on its surface (the ball's -y side) -- is the grasp
point. The tool moves into it along the *approach* direction, and its z axis is aligned with that
direction at the grasp:

* by default the grasp link's +z;
* ``object.approach = [x, y, z]``: that direction in the grasp link's frame;
* ``object.approach = "auto"``: ``planning.demos.choose_approach`` tries the grasp link's ±x, ±y and ±z and the
  horizontal direction from the robot's base to the grasp point, and keeps the one whose pre-grasp
  is reachable and collision-free and whose follow gets furthest along the grasp path. This is the
  paper's "choosing a part semantically" without a hand-made frame: the part (the grasp point) is
  given, the direction is found.

The result ``g`` is a *local* pose, fixed to the moving link, so the grasp path follows it through
the object's motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot.kinematics.object_model import ObjectModel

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
        How the approach was chosen: ``"+z"`` (the grasp link's own), another axis (``"-x"``, ...),
        ``"base"`` (horizontal from the robot's base) or the given direction.
    """

    T_local: np.ndarray
    approach: np.ndarray
    approach_distance: float
    contact: bool = False
    label: str = "+z"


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


def estimate_grasp(model: ObjectModel, approach_distance: float, approach=None, label: str | None = None) -> Grasp:
    """The model's grasp frame (a handle, or a contact point on a free body) as the grasp, approached
    along ``approach`` (a direction in the grasp frame; default its +z). The tool frame is the grasp
    frame turned by the smallest rotation that takes its +z to ``approach``."""
    a = Z.copy() if approach is None or len(approach) == 0 else np.asarray(approach, dtype=float)
    a = a / np.linalg.norm(a) + 0.0  # + 0.0: no -0.0 in reports
    T = model.T_joint_grasp.copy()
    if not np.array_equal(a, Z):
        T[:3, :3] = T[:3, :3] @ align_z(a)
    if label is None:
        label = "+z" if np.array_equal(a, Z) else _vector_label(a)
    return Grasp(
        T_local=T, approach=a, approach_distance=float(approach_distance), contact=model.surface_grasp, label=label
    )


def _vector_label(a: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in a) + "]"


def approach_candidates(model: ObjectModel, robot_base) -> list[tuple[str, np.ndarray]]:
    """The directions ``approach = "auto"`` tries, in the grasp link's frame, in the order that breaks
    the last ties: the grasp link's +z (its own), the horizontal direction from the robot's base to
    the grasp point at the object's start (dropped when within 10° of an axis), then +x, -x, +y,
    -y, -z."""
    T = model.grasp_transforms(np.array([model.start]))[0]
    out = [("+z", Z.copy())]
    d = T[:3, 3] - np.asarray(robot_base, dtype=float)
    d[2] = 0.0
    axes = [
        ("+x", np.array([1.0, 0.0, 0.0])),
        ("-x", np.array([-1.0, 0.0, 0.0])),
        ("+y", np.array([0.0, 1.0, 0.0])),
        ("-y", np.array([0.0, -1.0, 0.0])),
        ("-z", -Z),
    ]
    if np.linalg.norm(d) > 1e-6:
        local = T[:3, :3].T @ (d / np.linalg.norm(d))
        if all(float(np.dot(local, a)) < np.cos(np.deg2rad(10.0)) for _, a in out + axes):
            out.append(("base", local))
    return out + axes

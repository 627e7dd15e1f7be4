"""Stage 2 of Algorithm 2: ``EstimateGrasp(C_O, f_O)``.

The grasp is chosen semantically: the kinematic model's grasp frame -- the task's grasp link (a
handle), or for a free object the contact point on its surface (the ball's -y side) -- is the grasp
point, and its +z axis is the approach direction of the tool. The result ``g`` is a *local* pose,
fixed to the moving link, so the grasp path follows it through the object's motion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot.kinematics.object_model import ObjectModel


@dataclass(frozen=True)
class Grasp:
    """A grasp ``g``: pose of the tool in the frame of the joint's moving link, plus the approach.

    Attributes
    ----------
    T_local:
        (4, 4) grasp pose in the joint's child-link frame (the tool frame at contact).
    approach:
        Unit approach direction in the grasp frame (the tool moves along it into the grasp).
    approach_distance:
        Stand-off of the pre-grasp pose along ``-approach``, metres.
    contact:
        The tool touches the object at the grasp (a point on its surface to push or strike from),
        rather than reaching in around a handle without touching it: the move in from the pre-grasp
        may then touch the object's moving links.
    """

    T_local: np.ndarray
    approach: np.ndarray
    approach_distance: float
    contact: bool = False


def estimate_grasp(model: ObjectModel, approach_distance: float) -> Grasp:
    """The model's grasp frame (a handle, or a contact point on a free body) as the grasp,
    approached along its +z axis."""
    return Grasp(
        T_local=model.T_joint_grasp.copy(),
        approach=np.array([0.0, 0.0, 1.0]),
        approach_distance=float(approach_distance),
        contact=model.surface_grasp,
    )

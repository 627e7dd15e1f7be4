"""The arm's reach, for the planner's diagnostics ("0.99 m from its shoulder 'j2', which reaches 0.95 m
at most"): :class:`ArmReach`, what ``planning.model.PlannerModel.arm_reach`` returns, and
:func:`arm_reach`, a URDF arm's (``planning.scene.PlanningScene``'s). A suite's model measures its
own (``planning.mujoco_scene.MujocoScene.arm_reach``).

Units: metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot.kinematics.object_model import transform
from planboot.kinematics.urdf import parse_urdf
from planboot.tasks.spec import TaskSpec


@dataclass(frozen=True)
class ArmReach:
    """Where the arm's reach is measured from and how far it goes."""

    shoulder: np.ndarray  # world position of the shoulder joint's origin
    joint: str  # the shoulder joint's name
    reach: float  # m: the tool point is never farther than this from the shoulder


def arm_reach(task: TaskSpec) -> ArmReach:
    """The arm's reach: the *shoulder* is the origin of the last movable joint on the chain whose
    origin lies on the axes of every movable joint before it (so it stays put whatever those do: the
    KUKA's, the Panda's and the xArm6's second joint). The reach is how far the tool point can be from
    it at most, the arm stretched straight: the offsets between successive joint origins after it,
    the travel of any prismatic joint, and the tool offset."""
    urdf = parse_urdf(task.robot_urdf())
    chain = [urdf.joints[n] for n in urdf.chain_joints(task.robot.ee_link, movable_only=False)]
    T = transform(task.robot.base_position, task.robot.base_rpy)
    axes, shoulder, k_sh = [], None, -1
    for k, j in enumerate(chain):  # joint frames at the zero configuration
        T = T @ transform(j.xyz, j.rpy)
        if not j.movable:
            continue
        o = T[:3, 3]
        on_axes = all(np.linalg.norm(np.cross(o - p, a)) < 1e-6 for p, a in axes)
        if shoulder is not None and not on_axes:
            break
        if j.type == "prismatic":
            if shoulder is None:
                shoulder, k_sh = (o.copy(), j.name), k
            break
        shoulder, k_sh = (o.copy(), j.name), k
        axes.append((o.copy(), T[:3, :3] @ j.axis))
    reach = sum(
        float(np.linalg.norm(j.xyz)) + (max(abs(j.lower), abs(j.upper)) if j.type == "prismatic" else 0.0)
        for j in chain[k_sh + 1 :]
    )
    if chain[k_sh].type == "prismatic":
        reach += max(abs(chain[k_sh].lower), abs(chain[k_sh].upper))
    return ArmReach(shoulder[0], shoulder[1], reach + float(np.linalg.norm(task.robot.tool_offset)))


__all__ = ["ArmReach", "arm_reach"]

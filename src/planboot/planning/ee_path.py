"""Stage 3 of Algorithm 2: ``GraspPath(T_O, C_O, f_O, g)``.

The 6-D poses the grasp point goes through as the object follows its planned path, mapped through
the object's forward kinematics, and converted to poses of the robot's end-effector *link* by the
tool offset (the tool point in the link frame): T_world_link = T_world_joint · M(q) · g · T_tool⁻¹.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planboot.kinematics.object_model import ObjectModel, pose_of
from planboot.planning.grasp import Grasp


@dataclass(frozen=True)
class PosePath:
    """End-effector link poses: positions (n, 3), quaternions xyzw (n, 4)."""

    positions: np.ndarray
    orientations: np.ndarray

    def __len__(self) -> int:
        return len(self.positions)


def tool_transform(tool_offset) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = tool_offset
    return T


def grasp_transforms(object_path: np.ndarray, model: ObjectModel, grasp: Grasp) -> np.ndarray:
    """World transforms (n, 4, 4) of the grasp frame along the object path."""
    return model.T_world_joint @ model.motion(object_path) @ grasp.T_local


def grasp_path(object_path: np.ndarray, model: ObjectModel, grasp: Grasp, tool_offset) -> PosePath:
    """End-effector link poses that hold the tool at the grasp while the object follows ``object_path``."""
    T = grasp_transforms(object_path, model, grasp) @ np.linalg.inv(tool_transform(tool_offset))
    return PosePath(*pose_of(T))


def approach_path(object_start: float, model: ObjectModel, grasp: Grasp, tool_offset, step: float) -> PosePath:
    """Straight-line link poses from the pre-grasp to the grasp at the object's start (``step`` m apart),
    along the approach: the +z axis of the grasp's tool frame ``grasp.T_local``."""
    T_grasp = grasp_transforms(np.array([object_start]), model, grasp)[0]
    n = max(2, int(np.ceil(grasp.approach_distance / step)) + 1)
    s = np.linspace(1.0, 0.0, n)  # 1 = pre-grasp, 0 = grasp
    offsets = np.tile(np.eye(4), (n, 1, 1))
    offsets[:, :3, 3] = -(s[:, None] * grasp.approach_distance) * np.array([0.0, 0.0, 1.0])  # the tool frame's +z
    T = T_grasp @ offsets @ np.linalg.inv(tool_transform(tool_offset))
    return PosePath(*pose_of(T))

"""The planner's model of a hand-commanded robot in a MuJoCo scene (a ``planning.model.PlannerModel``).

A *hand-commanded* robot (``[robot] action = "hand_velocity"``) is driven by its hand's velocity and a
gripper command; its arm follows the hand by itself (Meta-World's Sawyer, through a mocap weld with
the hand's orientation held). Its configuration, for the planner as for the env, is
``[x, y, z, g]``: the hand's position in the world (m) and the gripper command ``g`` (-1 open,
+1 closed). The hand never turns, so a tool point is the hand position plus a fixed world offset
(``robot.tool_offset``).

Built on the planner's *own* copy of the suite's ``MjModel`` (never the env's) at the suite's start
state: the hand (the subtree of ``hand_body``: the hand, its fingers and pads) is moved rigidly to
each queried position by translating its geoms, and MuJoCo's collision detection (``mj_collision``,
the robot geoms' contact margin set to the planner's clearance) reports what they touch in the scene
(the rest of the robot is not checked: it follows the hand, above the scene). Nothing is stepped.

Units: metres; the gripper command is unitless.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from planboot.planning.mujoco_scene import body_name, move_to_estimate, subtree
from planboot.planning.part import N_SIDES, ToolShape
from planboot.planning.reach import ArmReach

HAND_JOINTS = ("hand_x", "hand_y", "hand_z", "gripper")
FIXED_QUAT = np.array([0.0, 0.0, 0.0, 1.0])  # the hand's orientation in the world frame, held: identity (xyzw)


class HandPoint:
    """The hand as the planner moves it (``planning.model.ArmKinematics``'s shape): its
    configuration ``[x, y, z, g]``, limits ``lower`` / ``upper``; its "forward kinematics" is the
    tool point, the hand position plus ``tool_offset`` (world frame), with the fixed orientation."""

    joint_names = HAND_JOINTS
    n_joints = len(HAND_JOINTS)

    def __init__(self, lower, upper, tool_offset, q0):
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.tool_offset = np.asarray(tool_offset, dtype=float)
        self._q = np.asarray(q0, dtype=float).copy()

    def set_q(self, q) -> None:
        self._q = np.asarray(q, dtype=float).copy()

    def get_q(self) -> np.ndarray:
        return self._q.copy()

    def fk_matrix(self, q) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(q, dtype=float)[:3] + self.tool_offset, np.eye(3)

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        return self.fk_matrix(q)[0], FIXED_QUAT.copy()

    def jacobian(self, q) -> np.ndarray:
        J = np.zeros((6, self.n_joints))
        J[:3, :3] = np.eye(3)
        return J


@dataclass(frozen=True)
class _HandCheck:
    """``planning.model.CollisionCheck`` of a :class:`HandScene`: a configuration ``[x, y, z(, g)]``
    is valid when the position lies within the hand's box and the hand there touches nothing (beyond
    ``allowed``: the object's moving part, along the grasp path) within ``margin``."""

    scene: HandScene
    margin: float
    allowed: frozenset  # other bodies the hand may touch

    def _contacts(self, q):
        s = self.scene
        s.place_hand(np.asarray(q, dtype=float)[:3])
        s.model.geom_margin[s.hand_geoms] = self.margin
        mujoco.mj_collision(s.model, s.data)
        out = []
        for c in s.data.contact[: s.data.ncon]:
            g1, g2 = int(c.geom1), int(c.geom2)
            if s.is_hand[g1] == s.is_hand[g2]:
                continue  # the scene with itself, or the hand with itself
            if not s.is_hand[g1]:
                g1, g2 = g2, g1
            b1, b2 = int(s.model.geom_bodyid[g1]), int(s.model.geom_bodyid[g2])
            if b2 in s.robot_bodies or b2 in self.allowed:
                continue  # the arm behind the hand moves with it; the part it pushes
            out.append((b1, b2, -1, float(c.dist)))
        return out

    def __call__(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        r = self.scene.robot
        k = len(q)
        if np.any(q < r.lower[:k] - 1e-9) or np.any(q > r.upper[:k] + 1e-9):
            return False
        return not self._contacts(q)

    def collisions(self, q):
        return self._contacts(np.asarray(q, dtype=float))

    def describe(self, q, limit: int = 3) -> str:
        return "; ".join(self.scene.contact_words(c) for c in self.collisions(q)[:limit])


class HandScene:
    """The planner's model of a hand-commanded robot in a MuJoCo scene (``PlannerModel``).

    ``model``: the planner's own copy of the suite's model; ``qpos0``: the suite's start state;
    ``hand_body``: the body whose subtree is the moving hand; ``hand_position``: (3,) its position in
    ``qpos0`` (the configuration's ``x, y, z``); ``robot_root``: the robot's base body (its subtree is
    never an obstacle); ``object_qadr`` / ``object_body``: the object joint's qpos address and the
    body it moves; ``lower`` / ``upper``: (4,) the configuration's limits; ``estimate`` / ``truth``
    (``ObjectModel``): the object is placed where the estimate believes it (its joint frame's error
    moves the object's parent body in this copy)."""

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        qpos0,
        hand_body: int,
        hand_position,
        robot_root: int,
        object_qadr: int,
        object_body: int,
        lower,
        upper,
        tool_offset=(0.0, 0.0, 0.0),
        estimate=None,
        truth=None,
    ):
        self.model = model
        self.data = mujoco.MjData(model)
        self.qpos0 = np.asarray(qpos0, dtype=float).copy()
        self.data.qpos[:] = self.qpos0
        self.hand0 = np.asarray(hand_position, dtype=float)
        self.tool_offset = np.asarray(tool_offset, dtype=float)
        hand = subtree(model, hand_body)
        self.robot_bodies = subtree(model, robot_root)
        self.is_hand = np.array([int(model.geom_bodyid[g]) in hand for g in range(model.ngeom)], dtype=bool)
        self.hand_geoms = np.flatnonzero(self.is_hand)
        self.object_qadr = int(object_qadr)
        self.object_moving = subtree(model, int(object_body))
        self.robot = HandPoint(lower, upper, tool_offset, np.r_[self.hand0, -1.0])
        move_to_estimate(model, self.data, int(object_body), estimate, truth)
        self._object_q = float(self.qpos0[self.object_qadr])
        self._kinematics()

    def _kinematics(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        self._geom_xpos0 = self.data.geom_xpos[self.hand_geoms].copy()

    def place_hand(self, p) -> None:
        """The hand's geoms translated so that the hand is at ``p`` (the scene as it is)."""
        self.data.geom_xpos[self.hand_geoms] = self._geom_xpos0 + (np.asarray(p, dtype=float) - self.hand0)

    def set_object(self, q: float) -> None:
        self.data.qpos[self.object_qadr] = float(q)
        self._kinematics()

    def validity_fn(self, *, margin: float, reference_q=None, touch_object: bool = False) -> _HandCheck:
        return _HandCheck(self, margin, self.object_moving if touch_object else frozenset())

    def grasp_part(self) -> None:
        """None: the grasp is a site, body or geom frame's origin (``object.grasp_point = "origin"``)."""
        return None

    def tool_shape(self) -> ToolShape:
        return ToolShape(np.zeros(N_SIDES))

    def arm_reach(self) -> ArmReach:
        """The hand's box as a reach: its centre and half diagonal (the diagnostics' words)."""
        lo, hi = self.robot.lower[:3], self.robot.upper[:3]
        return ArmReach((lo + hi) / 2, "hand", float(np.linalg.norm(hi - lo)) / 2)

    def contact_words(self, contact) -> str:
        a, b, _, dist = contact
        how = (
            f"penetrates {body_name(self.model, b)!r} by {-dist * 100:.1f} cm"
            if dist < 0
            else f"is {dist * 100:.1f} cm from {body_name(self.model, b)!r} (closer than the margin)"
        )
        return f"{body_name(self.model, a)!r} {how}"

    def close(self) -> None:
        pass


__all__ = ["HAND_JOINTS", "HandPoint", "HandScene"]

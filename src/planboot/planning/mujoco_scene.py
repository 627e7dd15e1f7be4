"""The planner's model in MuJoCo: the second implementation of ``planning.model.PlannerModel``.

Built on the planner's *own* ``MjModel`` and ``MjData`` (a copy of a suite's model, never the env's):
forward kinematics and Jacobians come from MuJoCo itself (``mj_kinematics``, ``mj_comPos``,
``mj_jacSite``), collision queries from its collision detection (``mj_collision``) with the
planner's clearance as the robot geoms' contact margin, against every other geom of the scene that
the model lets the robot collide with (its own ``contype`` / ``conaffinity``). Nothing here is ever
stepped. Built by the suites (``planboot.suites``), whose scenes are MJCF files.

Units: radians (metres for a prismatic joint), metres; quaternions (x, y, z, w), as everywhere in
the planner.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from planboot.errors import TaskError
from planboot.kinematics.robot import matrix_to_quat
from planboot.planning.part import N_SIDES, ToolShape
from planboot.planning.reach import ArmReach

_BODY, _JOINT, _SITE, _GEOM = (
    mujoco.mjtObj.mjOBJ_BODY,
    mujoco.mjtObj.mjOBJ_JOINT,
    mujoco.mjtObj.mjOBJ_SITE,
    mujoco.mjtObj.mjOBJ_GEOM,
)


def name_id(model: mujoco.MjModel, kind, name: str, key: str) -> int:
    """The id of ``name`` in ``model``, or a :class:`TaskError` naming ``key`` and what exists."""
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        n = {_BODY: model.nbody, _JOINT: model.njnt, _SITE: model.nsite}[kind]
        names = [mujoco.mj_id2name(model, kind, k) for k in range(n)]
        raise TaskError(f"{key}: got {name!r}; expected one of {', '.join(x for x in names if x)}")
    return i


def body_name(model: mujoco.MjModel, body: int) -> str:
    return mujoco.mj_id2name(model, _BODY, body) or f"body {body}"


def subtree(model: mujoco.MjModel, root: int) -> frozenset[int]:
    """``root`` and every body below it."""
    out = {root}
    for b in range(root + 1, model.nbody):  # MuJoCo orders bodies so that parents come first
        if model.body_parentid[b] in out:
            out.add(b)
    return frozenset(out)


def move_body(model, data, body: int, delta: np.ndarray) -> None:
    """Move ``body`` of ``model`` (and what it carries) by the world transform ``delta`` (4 x 4): its
    ``body_pos`` / ``body_quat`` in its parent's frame, from ``data``'s kinematics."""
    from scipy.spatial.transform import Rotation

    mujoco.mj_kinematics(model, data)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = data.xmat[body].reshape(3, 3), data.xpos[body]
    P = np.eye(4)
    parent = int(model.body_parentid[body])
    P[:3, :3], P[:3, 3] = data.xmat[parent].reshape(3, 3), data.xpos[parent]
    local = np.linalg.inv(P) @ delta @ T
    model.body_pos[body] = local[:3, 3]
    x, y, z, w = Rotation.from_matrix(local[:3, :3]).as_quat()
    model.body_quat[body] = (w, x, y, z)


def move_to_estimate(model, data, joint_body: int, estimate, truth) -> None:
    """The planner's copy of a suite's model with the object where its estimate puts it: the body
    that carries the object's joint (the parent of ``joint_body``) moved from the exact model's joint
    frame (``truth``) to the estimate's; nothing when the two agree (or either is None)."""
    if estimate is None or truth is None or np.array_equal(estimate.T_world_joint, truth.T_world_joint):
        return
    move_body(
        model, data, int(model.body_parentid[joint_body]), estimate.T_world_joint @ np.linalg.inv(truth.T_world_joint)
    )


class MujocoArm:
    """The arm as the IK and the path planner use it (``planning.model.ArmKinematics``): the joints
    ``joint_names`` of ``model``, and the frame of site ``ee_site`` as the end effector."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, joint_names, ee_site: str):
        self.model, self.data = model, data
        self.joint_names = list(joint_names)
        ids = [name_id(model, _JOINT, n, "robot.joints") for n in self.joint_names]
        self.n_joints = len(ids)
        self.qadr = np.array([model.jnt_qposadr[j] for j in ids])
        self.dadr = np.array([model.jnt_dofadr[j] for j in ids])
        self.lower = np.array([model.jnt_range[j][0] for j in ids], dtype=float)
        self.upper = np.array([model.jnt_range[j][1] for j in ids], dtype=float)
        self.site = name_id(model, _SITE, ee_site, "robot.ee_link")
        self.ee_body = int(model.site_bodyid[self.site])
        self._q = data.qpos[self.qadr].copy()
        self._jacp = np.zeros((3, model.nv))
        self._jacr = np.zeros((3, model.nv))

    def set_q(self, q) -> None:
        q = np.asarray(q, dtype=float)
        self.data.qpos[self.qadr] = q
        self._q = q.copy()
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)

    def get_q(self) -> np.ndarray:
        return self._q.copy()

    def fk_matrix(self, q) -> tuple[np.ndarray, np.ndarray]:
        self.set_q(q)
        return self.data.site_xpos[self.site].copy(), self.data.site_xmat[self.site].reshape(3, 3).copy()

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        p, R = self.fk_matrix(q)
        quat = matrix_to_quat(R)
        return p, quat if quat[3] >= 0 else -quat

    def jacobian(self, q) -> np.ndarray:
        self.set_q(q)
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self.site)
        return np.vstack([self._jacp[:, self.dadr], self._jacr[:, self.dadr]])


@dataclass(frozen=True)
class _Check:
    """``planning.model.CollisionCheck`` over a :class:`MujocoScene`."""

    scene: MujocoScene
    margin: float
    ignored: frozenset  # (robot body, other body) pairs ignored (robot-robot pairs touching at the reference)
    allowed: frozenset  # (robot body, other body) pairs allowed to touch (the hand on the moving part)

    def _contacts(self, q):
        s = self.scene
        s.robot.set_q(q)
        s.model.geom_margin[s.robot_geoms] = self.margin
        mujoco.mj_collision(s.model, s.data)
        out = []
        for c in s.data.contact[: s.data.ncon]:
            b1, b2 = int(s.model.geom_bodyid[c.geom1]), int(s.model.geom_bodyid[c.geom2])
            if b1 not in s.moving_robot and b2 not in s.moving_robot:
                continue  # the fixed base on its mount, or the scene with itself
            if b1 not in s.moving_robot:
                b1, b2 = b2, b1
            if (b1, b2) in self.ignored or (b1, b2) in self.allowed:
                continue
            out.append((b1, b2, -1, float(c.dist)))
        return out

    def __call__(self, q) -> bool:
        q = np.asarray(q, dtype=float)
        r = self.scene.robot
        if np.any(q < r.lower - 1e-9) or np.any(q > r.upper + 1e-9):
            return False
        return not self._contacts(q)

    def collisions(self, q):
        return self._contacts(np.asarray(q, dtype=float))

    def describe(self, q, limit: int = 3) -> str:
        return "; ".join(self.scene.contact_words(c) for c in self.collisions(q)[:limit])


class MujocoScene:
    """The planner's model of a MuJoCo scene (a :class:`~planboot.planning.model.PlannerModel`).

    ``model`` is the planner's own copy (its geom margins are changed by the queries). ``robot_root``
    is the robot's base body (its subtree is the robot; bodies that move with the arm joints are
    checked), ``object_joint`` the object's joint (q_O), ``hand_bodies`` the robot bodies allowed to
    touch the object's moving part along the grasp path. ``estimate`` (an ``ObjectModel``) places
    the object where the planner believes it is: its joint frame's error against ``truth`` moves the
    object's parent body in this copy. ``tool_offset``: the tool point in the ``ee_site`` frame
    (``robot.tool_offset``), for :meth:`arm_reach`."""

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        arm_joints,
        ee_site: str,
        robot_root: str,
        object_joint: str,
        hand_bodies=(),
        qpos0=None,
        estimate=None,
        truth=None,
        tool_offset=(0.0, 0.0, 0.0),
    ):
        self.model = model
        self.tool_offset = np.asarray(tool_offset, dtype=float)
        self.data = mujoco.MjData(model)
        if qpos0 is not None:
            self.data.qpos[:] = qpos0
        self.robot = MujocoArm(model, self.data, arm_joints, ee_site)
        root = name_id(model, _BODY, robot_root, "robot root")
        self.robot_bodies = subtree(model, root)
        arm_bodies = {int(model.jnt_bodyid[mujoco.mj_name2id(model, _JOINT, n)]) for n in arm_joints}
        self.moving_robot = frozenset(b for b in self.robot_bodies if any(a in self._ancestors(b) for a in arm_bodies))
        self.robot_geoms = np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in self.robot_bodies])
        j = name_id(model, _JOINT, object_joint, "object.joint")
        self.object_qadr = int(model.jnt_qposadr[j])
        self.object_moving = subtree(model, int(model.jnt_bodyid[j]))
        self.hand = frozenset(name_id(model, _BODY, n, "hand body") for n in hand_bodies)
        move_to_estimate(model, self.data, int(model.jnt_bodyid[j]), estimate, truth)
        mujoco.mj_kinematics(model, self.data)

    def _ancestors(self, b: int) -> set[int]:
        out = {b}
        while b > 0:
            b = int(self.model.body_parentid[b])
            out.add(b)
        return out

    def set_object(self, q: float) -> None:
        self.data.qpos[self.object_qadr] = float(q)
        mujoco.mj_kinematics(self.model, self.data)

    def validity_fn(self, *, margin: float, reference_q=None, touch_object: bool = False) -> _Check:
        allowed = frozenset((h, b) for h in self.hand for b in self.object_moving) if touch_object else frozenset()
        ignored: frozenset = frozenset()
        if reference_q is not None:  # robot-robot pairs already touching at the reference: the mesh's own
            probe = _Check(self, margin, frozenset(), frozenset())
            ignored = frozenset((a, b) for a, b, _, _ in probe.collisions(reference_q) if b in self.robot_bodies)
        return _Check(self, margin, ignored, allowed)

    def grasp_part(self) -> None:
        """None: a suite's grasp link is a site (a frame), with no geometry of its own, so the grasp
        point is its origin (``object.grasp_point``)."""
        return None

    def tool_shape(self) -> ToolShape:
        """Not measured here (only a surface grasp asks, and a site has none): a point."""
        return ToolShape(np.zeros(N_SIDES))

    def arm_reach(self) -> ArmReach:
        """The arm's reach, from its second joint's anchor (the shoulder): the lengths between
        successive joint anchors at the model's zero configuration, to the end-effector site, and the
        tool offset."""
        m = self.model
        d = mujoco.MjData(m)  # the zero configuration, not the planner's state
        mujoco.mj_kinematics(m, d)
        ids = [name_id(m, _JOINT, n, "robot.joints") for n in self.robot.joint_names]
        anchors = [d.xanchor[j].copy() for j in ids[1:]]
        pts = anchors + [d.site_xpos[self.robot.site].copy()]
        reach = sum(float(np.linalg.norm(b - a)) for a, b in zip(pts, pts[1:]))
        return ArmReach(anchors[0], self.robot.joint_names[1], reach + float(np.linalg.norm(self.tool_offset)))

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


__all__ = ["MujocoArm", "MujocoScene", "name_id", "subtree", "body_name"]

"""What the planner knows of the robot: a fixed-base serial arm in a kinematics-only PyBullet client.

The planner never touches the simulation's client: :class:`RobotModel` lives in a client of its own
(usually a ``pybullet.DIRECT`` connection made by the caller) and is used for forward kinematics,
Jacobians and collision checks only. Every PyBullet call passes ``physicsClientId`` explicitly.

Precision note
--------------
``getLinkState`` returns the *link frame* (outputs 4 and 5) in single precision, but the centre-of-mass
frame (outputs 0 and 1) and the inertial offset (outputs 2 and 3) in double precision. :meth:`RobotModel.fk`
therefore rebuilds the link frame in double precision as ``T_world_com @ inv(T_link_com)``, which makes
finite-difference checks of the Jacobian possible to ~1e-8.

Why PyBullet, although ``kinematics.urdf`` parses URDFs itself
--------------------------------------------------------------
The planner's collision queries (``planning.scene``: ``getClosestPoints`` between the robot's links and
the scene) need the robot's body in a PyBullet client at ``q``, so the client stays whatever computes
the FK. FK and Jacobians could come from the parse (a numpy chain of the URDF's joint origins and
axes): measured against this class on the KUKA, the Panda and the xArm6, 200 random configurations
each, positions agree to 9e-16 m, rotations and Jacobians to 1.2e-15. That is not bit-identical, and
the IK, the planned demos and the policy search downstream carry the difference: the drawer's and the
t-ball's reference rows (``tests/sim/test_reference_rows.py``) moved in the 12th to 9th significant
digit (t-ball's iteration 1 return -119309.78613 -> -119309.78639). So PyBullet computes them, and
numbers stay as they are.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from planboot._bullet import load_urdf
from planboot._bullet import pybullet as pb
from planboot.errors import ConfigError

__all__ = ["RobotModel", "quat_to_matrix", "matrix_to_quat"]

_MOVABLE_TYPES = (pb.JOINT_REVOLUTE, pb.JOINT_PRISMATIC)


# ----------------------------------------------------------------------------------------------
# Quaternions: scipy's Rotation, whose (x, y, z, w) order is PyBullet's (one convention in the package,
# as in kinematics.object_model). Measured on scipy 1.17: 5-15x slower per call than the hand-written
# formulas these replaced (78 against 14 us for a matrix, 375 against 25 us for a quaternion), so the
# FK keeps its constant rotation precomputed (RobotModel.__init__) and converts one quaternion per call.
# ----------------------------------------------------------------------------------------------
def quat_to_matrix(q_xyzw) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion given as (x, y, z, w) (normalised first)."""
    return Rotation.from_quat(np.asarray(q_xyzw, dtype=float).reshape(4)).as_matrix()


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (x, y, z, w) of a rotation matrix, with w >= 0 (scipy's canonical form)."""
    return Rotation.from_matrix(np.asarray(R, dtype=float).reshape(3, 3)).as_quat(canonical=True)


def _resolve_urdf(urdf_path: str) -> str:
    if os.path.isfile(urdf_path):
        return urdf_path
    try:
        import pybullet_data

        candidate = os.path.join(pybullet_data.getDataPath(), urdf_path)
        if os.path.isfile(candidate):
            return candidate
    except ImportError:  # pragma: no cover - pybullet always ships pybullet_data
        pass
    raise ConfigError("urdf_path", urdf_path, "an existing URDF file (absolute, relative, or inside pybullet_data)")


class RobotModel:
    """What the planner knows of the robot: a fixed-base serial arm in a PyBullet client used only
    for kinematics/collision (never the simulation's client).

    Parameters
    ----------
    client:
        PyBullet physics client id that holds the body (kinematics/collision only).
    body:
        Body unique id of the robot in ``client``.
    joint_indices:
        PyBullet joint indices of the arm joints, in the order of the configuration vector ``q``.
    ee_link:
        Link index of the end effector; :meth:`fk` and :meth:`jacobian` refer to this link's URDF frame.

    Attributes
    ----------
    n_joints, lower, upper, velocity_limits:
        Number of arm joints, their position limits and velocity limits as read from the URDF.
        Continuous joints (PyBullet reports ``upper < lower``) get limits ``[-pi, pi]``.
    link_parents:
        ``{link index: parent link index}`` for every link of the body (base = -1).
    """

    def __init__(self, client: int, body: int, joint_indices: Sequence[int], ee_link: int):
        self.client = int(client)
        self.body = int(body)
        self.joint_indices = [int(j) for j in joint_indices]
        self.ee_link = int(ee_link)
        self.n_joints = len(self.joint_indices)

        n_body_joints = pb.getNumJoints(self.body, physicsClientId=self.client)
        if not (0 <= self.ee_link < n_body_joints):
            raise ConfigError("ee_link", ee_link, f"a link index in [0, {n_body_joints - 1}]")
        infos = [pb.getJointInfo(self.body, j, physicsClientId=self.client) for j in range(n_body_joints)]
        self.link_parents = {j: int(info[16]) for j, info in enumerate(infos)}
        self.link_names = {j: info[12].decode() for j, info in enumerate(infos)}
        self.joint_names = [infos[j][1].decode() for j in self.joint_indices]

        lower, upper, vel = [], [], []
        for j in self.joint_indices:
            info = infos[j]
            if info[2] not in _MOVABLE_TYPES:
                raise ConfigError("joint_indices", j, "indices of revolute or prismatic joints")
            lo, hi = float(info[8]), float(info[9])
            if hi < lo:  # continuous joint
                lo, hi = -np.pi, np.pi
            lower.append(lo)
            upper.append(hi)
            vel.append(float(info[11]))
        self.lower = np.array(lower)
        self.upper = np.array(upper)
        self.velocity_limits = np.array(vel)

        # calculateJacobian wants positions of ALL movable joints, in joint-index order, and returns one
        # column per movable joint (fixed base). Remember where the arm's joints sit among them.
        self._movable = [j for j, info in enumerate(infos) if info[2] in _MOVABLE_TYPES]
        self._arm_columns = np.array([self._movable.index(j) for j in self.joint_indices], dtype=int)
        # Constant offset of the ee link's centre-of-mass frame in its link frame (double precision).
        dyn = pb.getDynamicsInfo(self.body, self.ee_link, physicsClientId=self.client)
        self._com_pos_in_link = np.array(dyn[3], dtype=float)
        self._com_orn_in_link = np.array(dyn[4], dtype=float)
        self._R_link_com = quat_to_matrix(self._com_orn_in_link)  # constant: once, not in every FK call
        self._zeros = [0.0] * len(self._movable)
        # calculateJacobian answers in the base's frame, not the world's (measured: with the base turned
        # 1.3 rad about z its columns are off by up to 1 against finite differences of fk, and turned by
        # R_base they agree to 3e-10). The base is fixed, so R_base is a constant; an unturned base keeps
        # PyBullet's numbers exactly as they are (no product with the identity).
        R_base = quat_to_matrix(pb.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[1])
        self._R_base = None if np.array_equal(R_base, np.eye(3)) else R_base

    # ------------------------------------------------------------------------------------------
    @classmethod
    def load(
        cls,
        client: int,
        urdf_path: str,
        base_position=(0.0, 0.0, 0.0),
        base_orientation_xyzw=(0.0, 0.0, 0.0, 1.0),
        ee_link_name: str = "lbr_iiwa_link_7",
    ) -> RobotModel:
        """Load a URDF with a fixed base into ``client`` and build the model of the arm.

        ``urdf_path`` may be a path to a file or a path relative to ``pybullet_data`` (e.g.
        ``"kuka_iiwa/model.urdf"``). The arm joints are the revolute/prismatic joints on the chain from
        the base to ``ee_link_name`` (found by walking parent indices). Raises :class:`ConfigError` if
        no link has that name.
        """
        path = _resolve_urdf(urdf_path)
        body = load_urdf(
            path,
            key="robot.urdf",
            basePosition=list(base_position),
            baseOrientation=list(base_orientation_xyzw),
            useFixedBase=True,
            physicsClientId=client,
        )
        n = pb.getNumJoints(body, physicsClientId=client)
        infos = [pb.getJointInfo(body, j, physicsClientId=client) for j in range(n)]
        names = [info[12].decode() for info in infos]
        if ee_link_name not in names:
            pb.removeBody(body, physicsClientId=client)
            raise ConfigError("ee_link_name", ee_link_name, f"one of {names}")
        ee_link = names.index(ee_link_name)
        chain = []
        link = ee_link
        while link >= 0:
            if infos[link][2] in _MOVABLE_TYPES:
                chain.append(link)
            link = int(infos[link][16])
        chain.reverse()
        if not chain:
            pb.removeBody(body, physicsClientId=client)
            raise ConfigError("ee_link_name", ee_link_name, "a link with movable joints between it and the base")
        return cls(client, body, chain, ee_link)

    # ------------------------------------------------------------------------------------------
    @property
    def home(self) -> np.ndarray:
        """Zero configuration clipped to the joint limits (a convenient default start)."""
        return np.clip(np.zeros(self.n_joints), self.lower, self.upper)

    def set_q(self, q) -> None:
        """Reset the arm joints to ``q`` (no physics, zero velocity)."""
        q = np.asarray(q, dtype=float).reshape(self.n_joints)
        pb.resetJointStatesMultiDof(
            self.body,
            self.joint_indices,
            [[float(v)] for v in q],
            targetVelocities=[[0.0]] * self.n_joints,
            physicsClientId=self.client,
        )

    def get_q(self) -> np.ndarray:
        """Current arm joint positions in the kinematics client."""
        states = pb.getJointStates(self.body, self.joint_indices, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def fk_matrix(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and rotation matrix (3, 3) of the ee link frame at ``q`` (sets the joints)."""
        self.set_q(q)
        st = pb.getLinkState(self.body, self.ee_link, computeForwardKinematics=True, physicsClientId=self.client)
        # PyBullet's own conversion (C): the hot path of IK, where scipy's per-call overhead costs 1.7x
        R = np.asarray(pb.getMatrixFromQuaternion(st[1]), dtype=float).reshape(3, 3) @ self._R_link_com.T
        p = np.asarray(st[0], dtype=float) - R @ self._com_pos_in_link
        return p, R

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and quaternion xyzw (4,) of the ee link FRAME at ``q`` (sets the joints).

        Uses ``computeForwardKinematics=True`` and rebuilds the link frame from the double-precision
        centre-of-mass outputs (see module docstring). The quaternion has ``w >= 0``.
        """
        p, R = self.fk_matrix(q)
        return p, matrix_to_quat(R)

    def jacobian(self, q) -> np.ndarray:
        """Geometric Jacobian (6, n) at the ee link frame origin: rows [linear; angular], world frame
        (PyBullet's, turned from the base's frame into the world's when the base is turned).

        ``calculateJacobian`` needs positions for every movable joint of the body; joints that are not
        arm joints (e.g. gripper fingers) take their current positions in the kinematics client. Its
        ``localPosition`` is expressed in the URDF link frame, so ``[0, 0, 0]`` is the frame origin.
        """
        q = np.asarray(q, dtype=float).reshape(self.n_joints)
        if len(self._movable) == self.n_joints:
            all_q = np.empty(self.n_joints)
        else:
            states = pb.getJointStates(self.body, self._movable, physicsClientId=self.client)
            all_q = np.array([s[0] for s in states], dtype=float)
        all_q[self._arm_columns] = q
        all_q = all_q.tolist()
        lin, ang = pb.calculateJacobian(
            self.body, self.ee_link, [0.0, 0.0, 0.0], all_q, self._zeros, self._zeros, physicsClientId=self.client
        )
        J = np.vstack([np.asarray(lin, dtype=float), np.asarray(ang, dtype=float)])
        if self._R_base is not None:  # from the base's frame to the world's (see __init__)
            J = np.vstack([self._R_base @ J[:3], self._R_base @ J[3:]])
        return J[:, self._arm_columns]

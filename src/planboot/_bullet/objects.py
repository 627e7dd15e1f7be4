"""The task object as a loaded PyBullet body, whatever its kind: one interface for q_O.

:class:`JointObject` is an articulated object whose q_O is one joint's value (the drawer's slide,
the microwave's hinge). :class:`FreeObject` is a free rigid body whose q_O is its displacement along
an axis from its rest pose (the t-ball's ball, whose q_O is how far it went along +y). The PyBullet
engine (``sim.bullet``) and the planner's PyBullet scene (``planning.scene``) both load and hold
their object through these, so nothing else branches on the kind; the engine alone asks
:meth:`~JointObject.sane_range` and :meth:`~JointObject.escaped` (whether a step failed).
"""

from __future__ import annotations

import numpy as np

from planboot._bullet import joint_index_map, load_urdf, rpy_to_quat
from planboot._bullet import pybullet as p
from planboot.faults import ESCAPE_DISTANCE, free_body_escape
from planboot.kinematics.urdf import parse_urdf


class JointObject:
    """q_O is the value of joint ``joint`` of ``body``."""

    def __init__(self, client: int, body: int, joint: int):
        self.client, self.body, self.joint = client, body, joint

    def set(self, q: float) -> None:
        p.resetJointState(self.body, self.joint, float(q), 0.0, physicsClientId=self.client)

    def q(self) -> float:
        return p.getJointState(self.body, self.joint, physicsClientId=self.client)[0]

    def qd(self) -> float:
        return p.getJointState(self.body, self.joint, physicsClientId=self.client)[1]

    def moving_links(self) -> list[int]:
        """Links moved by the joint (its child and the child's descendants)."""
        c = self.client
        parents = {
            j: p.getJointInfo(self.body, j, physicsClientId=c)[16]
            for j in range(p.getNumJoints(self.body, physicsClientId=c))
        }
        out = []
        for link in parents:
            l = link
            while l >= 0:
                if l == self.joint:
                    out.append(link)
                    break
                l = parents[l]
        return out

    def left_rest(self) -> bool | None:
        """Not defined for an articulated object (it cannot leave its support)."""
        return None

    def sane_range(self) -> tuple[float, float]:
        """The q_O beyond which the simulation has failed: the joint's range widened by its length
        (at least 0.1) on each side; a joint without limits has none."""
        info = p.getJointInfo(self.body, self.joint, physicsClientId=self.client)
        lower, upper = float(info[8]), float(info[9])
        if not lower < upper:
            return -np.inf, np.inf
        margin = max(upper - lower, 0.1)
        return lower - margin, upper + margin

    def escaped(self) -> str | None:
        """A joint's value is all there is to check (see :meth:`sane_range`)."""
        return None


class FreeObject:
    """q_O is the displacement of the body's centre of mass along ``axis`` (world frame) from ``rest``.

    ``radius`` is the body's size for :meth:`left_rest`: the body has left its rest support (the ball
    has left the tee) once its centre is more than one radius from the rest position.
    """

    def __init__(self, client: int, body: int, rest_position, rest_orientation, axis, radius: float):
        self.client, self.body = client, body
        self.radius = float(radius)
        self._zero = [0.0, 0.0, 0.0]
        self.place(rest_position, rest_orientation, axis)

    def place(self, rest_position, rest_orientation, axis) -> None:
        """A new rest pose and axis (world frame), from which :meth:`q` is measured and to which
        :meth:`set` puts the body (the engine's ``place``); the body itself is not moved."""
        self.rest = np.asarray(rest_position, dtype=float)
        self.rest_orientation = list(rest_orientation)
        self.axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
        self._rest = tuple(self.rest.tolist())
        self._last = self._rest

    def position(self) -> np.ndarray:
        return np.asarray(p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0])

    def set(self, q: float) -> None:
        """At rest, displaced by ``q`` along the axis (q = 0: the rest pose of the task file)."""
        pos = (self.rest + float(q) * self.axis).tolist()
        p.resetBasePositionAndOrientation(self.body, pos, self.rest_orientation, physicsClientId=self.client)
        p.resetBaseVelocity(self.body, self._zero, self._zero, physicsClientId=self.client)

    def q(self) -> float:
        # the position is kept for escaped(), which runs right after it in every env step
        self._last = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)[0]
        return float((np.asarray(self._last) - self.rest) @ self.axis)

    def qd(self) -> float:
        return float(np.asarray(p.getBaseVelocity(self.body, physicsClientId=self.client)[0]) @ self.axis)

    def moving_links(self) -> list[int]:
        return [-1]

    def left_rest(self) -> bool:
        return bool(np.linalg.norm(self.position() - self.rest) > self.radius)

    def sane_range(self) -> tuple[float, float]:
        return -ESCAPE_DISTANCE, ESCAPE_DISTANCE

    def escaped(self) -> str | None:
        """Why the body's last read position (:meth:`q`) is a failed simulation, or None: more than
        ``ESCAPE_DISTANCE`` from rest in any direction, or below the floor by more than its size
        plus ``FLOOR_TOLERANCE`` (it fell through)."""
        return free_body_escape(self._last, self._rest, self.radius)


def free_axis(axis, quat) -> np.ndarray:
    """A free object's ``axis`` (in its ``base_rpy`` frame, ``quat`` xyzw) in the world frame."""
    R = np.asarray(p.getMatrixFromQuaternion(list(quat))).reshape(3, 3)
    return R @ np.asarray(axis, dtype=float)


def load_object(client: int, task, *, simulate: bool, base_pose=None):
    """Load the task's object into ``client``; returns (body id, handle).

    ``simulate=False`` (the planner's scene) loads every object with a fixed base: it is only
    placed, never stepped. ``base_pose`` (position, quaternion xyzw) overrides the task's placement
    (the planner's scene puts the object where its estimated model says it is).
    """
    o = task.object
    position, quat = (list(o.base_position), rpy_to_quat(o.base_rpy)) if base_pose is None else base_pose
    body = load_urdf(
        task.resolve(o.urdf),
        list(position),
        list(quat),
        key="object.urdf",
        useFixedBase=not (o.free and simulate),
        physicsClientId=client,
    )
    urdf = parse_urdf(task.resolve(o.urdf))
    if o.free:
        handle = FreeObject(client, body, position, quat, free_axis(o.axis, quat), urdf.sphere_radius[urdf.root])
    else:
        joints, _ = joint_index_map(client, body)
        handle = JointObject(client, body, joints[o.joint])
    return body, handle


def load_fixtures(client: int, task) -> list[int]:
    """The task's static bodies (fixed base)."""
    return [
        load_urdf(
            task.resolve(f.urdf),
            list(f.base_position),
            list(rpy_to_quat(f.base_rpy)),
            key="fixtures.urdf",
            useFixedBase=True,
            physicsClientId=client,
        )
        for f in task.fixtures
    ]

"""The planner's kinematic model of the object: what the robot *believes* about it.

Built from the object's URDF and its placement in the task, it reduces the object to what Algorithm 2
needs: the configuration space C_O of the task joint (type, limits) and the forward kinematics f_O of
the grasp frame,

    T_world_grasp(q) = T_world_joint · M(q) · T_joint_grasp,

where T_world_joint is the placement of the base times the fixed transforms down to the task joint's
frame, M(q) is the joint motion (rotation about / translation along ``axis`` by q) and T_joint_grasp
collects the fixed transforms from the joint's child link to the grasp link. The simulator keeps the
truth; this model can be perturbed (noise on the axis, origin, grasp point, limits) without touching
the simulation, which is what makes estimated-kinematics experiments possible.

A *free* object (``object.kind = "free"``, the t-ball's ball) has no joint. The planner still sees
one: a virtual prismatic joint along ``object.axis`` at the body's rest pose, so q_O is the body's
displacement along the axis and every stage of Algorithm 2 works unchanged. Its "grasp link" is the
contact frame on the body's collision sphere: at ``-radius · axis`` from the centre, with +z along
the axis (the tool strikes along it) and +x horizontal (see :func:`contact_frame`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from planboot.errors import TaskError
from planboot.kinematics.urdf import parse_urdf
from planboot.tasks.spec import TaskSpec


def _rotation():
    """scipy's ``Rotation``, imported when first used: ``scipy.spatial`` costs about 0.4 s to import,
    which ``planboot --help`` and loading a task need not pay."""
    from scipy.spatial.transform import Rotation  # heavy: scipy.spatial

    return Rotation


def transform(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Homogeneous transform of a URDF origin (rpy = fixed-axis roll, pitch, yaw)."""
    T = np.eye(4)
    T[:3, :3] = _rotation().from_euler("xyz", rpy).as_matrix()
    T[:3, 3] = xyz
    return T


def pose_of(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, quaternion xyzw) of homogeneous transform(s) ``T`` (..., 4, 4)."""
    return T[..., :3, 3].copy(), _rotation().from_matrix(T[..., :3, :3]).as_quat()


def contact_frame(axis: np.ndarray, radius: float, up: np.ndarray) -> np.ndarray:
    """(4, 4) frame on a sphere of ``radius`` at the origin: at ``-radius · axis``, +z = ``axis``,
    +x = z × ``up`` (horizontal when ``up`` is the world's vertical), +y completing the frame."""
    z = axis / np.linalg.norm(axis)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:  # striking straight up or down: any horizontal x will do
        x = np.cross(z, [1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    T[:3, 3] = -radius * z
    return T


@dataclass(frozen=True)
class ObjectModel:
    """Estimated kinematics of a one-joint articulated object (see module docstring)."""

    joint_type: str  # "revolute" or "prismatic"
    axis: np.ndarray  # unit vector in the joint frame
    T_world_joint: np.ndarray  # (4, 4)
    T_joint_grasp: np.ndarray  # (4, 4), from the joint's child link frame to the grasp frame
    lower: float
    upper: float
    start: float
    goal: float
    surface_grasp: bool = False  # the grasp frame is on the object's surface: the tool touches it there

    @classmethod
    def from_task(cls, task: TaskSpec) -> ObjectModel:
        """The exact kinematics of a planboot task's object, from its URDF (a suite's task: its
        suite's ``object_model``, from the suite's model)."""
        o = task.object
        if not o.urdf:
            raise TaskError(
                f"object.urdf: task {task.name!r} has none, its object is a joint of its suite's "
                "model; its kinematics are the suite's (planboot.suites.of(task).object_model; the planner takes "
                "the suite as world=)"
            )
        urdf = parse_urdf(task.resolve(o.urdf))
        if o.free:
            if urdf.root not in urdf.sphere_radius:
                raise TaskError(f"object.urdf: a free object needs a <sphere> collision on link {urdf.root!r}")
            T = transform(o.base_position, o.base_rpy)
            axis = np.asarray(o.axis, dtype=float) / np.linalg.norm(o.axis)
            up = T[:3, :3].T @ np.array([0.0, 0.0, 1.0])  # world +z in the joint frame
            return cls(
                joint_type="prismatic",
                axis=axis,
                T_world_joint=T,
                T_joint_grasp=contact_frame(axis, urdf.sphere_radius[urdf.root], up),
                lower=min(o.start, o.goal),
                upper=max(o.start, o.goal),
                start=o.start,
                goal=o.goal,
                surface_grasp=True,
            )
        chain = urdf.chain_joints(o.grasp_link, movable_only=False)
        if o.joint not in chain:
            raise TaskError(f"object.grasp_link: {o.grasp_link!r} is not moved by joint {o.joint!r}")
        T = transform(o.base_position, o.base_rpy)
        T_after = np.eye(4)
        seen = False
        for name in chain:
            j = urdf.joints[name]
            if name == o.joint:
                T = T @ transform(j.xyz, j.rpy)
                seen = True
                continue
            # other joints on the chain are held at 0 (their origin only)
            if seen:
                T_after = T_after @ transform(j.xyz, j.rpy)
            else:
                T = T @ transform(j.xyz, j.rpy)
        joint = urdf.joints[o.joint]
        return cls(
            joint_type=joint.type,
            axis=joint.axis.copy(),
            T_world_joint=T,
            T_joint_grasp=T_after,
            lower=joint.lower,
            upper=joint.upper,
            start=o.start,
            goal=o.goal,
        )

    def motion(self, q: np.ndarray) -> np.ndarray:
        """M(q), (n, 4, 4), for joint values q (n,)."""
        q = np.atleast_1d(np.asarray(q, dtype=float))
        M = np.tile(np.eye(4), (len(q), 1, 1))
        if self.joint_type == "prismatic":
            M[:, :3, 3] = q[:, None] * self.axis
        else:
            M[:, :3, :3] = _rotation().from_rotvec(q[:, None] * self.axis).as_matrix()
        return M

    def grasp_transforms(self, q) -> np.ndarray:
        """f_O: world transforms of the grasp frame, (n, 4, 4), for joint values q (n,)."""
        return self.T_world_joint @ self.motion(q) @ self.T_joint_grasp

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """Grasp-frame positions (n, 3) and quaternions xyzw (n, 4) for joint values q (n,)."""
        return pose_of(self.grasp_transforms(q))

    def perturbed(
        self,
        rng: np.random.Generator,
        *,
        axis_std: float = 0.0,
        origin_std: float = 0.0,
        grasp_std: float = 0.0,
        limits_std: float = 0.0,
    ) -> ObjectModel:
        """This model with Gaussian errors (see ``tasks.spec.NoiseSpec`` for each term's meaning).

        The draws are made in a fixed order (axis, origin, grasp, limits) whatever the stds, so a
        zero std leaves its term alone without shifting the others' noise.
        """
        d_axis = rng.normal(0.0, 1.0, 3) * axis_std
        d_origin = rng.normal(0.0, 1.0, 3) * origin_std
        d_grasp = rng.normal(0.0, 1.0, 3) * grasp_std
        d_limits = rng.normal(0.0, 1.0, 2) * limits_std
        axis = _rotation().from_rotvec(d_axis).apply(self.axis)
        T_joint = self.T_world_joint.copy()
        T_joint[:3, 3] += d_origin
        T_grasp = self.T_joint_grasp.copy()
        T_grasp[:3, 3] += d_grasp
        lower, upper = self.lower + d_limits[0], self.upper + d_limits[1]
        if not lower < upper:
            lower, upper = sorted((lower, upper))
        return replace(
            self,
            axis=axis / np.linalg.norm(axis),
            T_world_joint=T_joint,
            T_joint_grasp=T_grasp,
            lower=float(lower),
            upper=float(upper),
            start=float(np.clip(self.start, lower, upper)),
            goal=float(np.clip(self.goal, lower, upper)),
        )

    @classmethod
    def estimated(cls, task: TaskSpec, exact: ObjectModel | None = None) -> ObjectModel:
        """What the planner believes: the task's exact model (``exact``, default :meth:`from_task`;
        a suite's task: its suite's ``object_model``) with the task's ``[noise]`` (none by default)."""
        model = cls.from_task(task) if exact is None else exact
        n = task.noise
        if not (n.axis_std or n.origin_std or n.grasp_std or n.limits_std):
            return model
        return model.perturbed(
            np.random.default_rng([n.seed, 4]),
            axis_std=n.axis_std,
            origin_std=n.origin_std,
            grasp_std=n.grasp_std,
            limits_std=n.limits_std,
        )

    def in_limits(self, q: float) -> bool:
        return self.lower - 1e-12 <= q <= self.upper + 1e-12

    def with_(self, **changes) -> ObjectModel:
        return replace(self, **changes)

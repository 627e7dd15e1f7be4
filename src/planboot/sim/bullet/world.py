"""The PyBullet engine: one PyBullet client holding the ground truth of a task.

:class:`BulletEngine` (also ``World``, its name before the engine seam) implements
:class:`planboot.sim.engine.Engine` and is the only place that talks to PyBullet for simulation. It
owns its client (never the default global one), loads the floor, the robot (fixed base, with its
tool), the fixtures and the object (through :mod:`planboot._bullet.objects`, which the planner's
PyBullet scene shares), and offers the few operations an environment needs: reset to a state,
command joint velocities, step, read the state, render an image. The planner never sees this
client: it works on its own kinematic model.

Engine-specific settings: ``[sim.bullet]`` (``joint_erp``, ``solver_residual_threshold``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pybullet_data

from planboot._bullet import BulletClient, joint_index_map, load_urdf, rpy_to_quat
from planboot._bullet import pybullet as p
from planboot._bullet.objects import free_axis, load_fixtures, load_object
from planboot.kinematics.urdf import parse_urdf
from planboot.tasks.spec import TaskSpec

__all__ = ["BulletEngine", "World", "WorldState", "joint_index_map", "rpy_to_quat"]


@dataclass(frozen=True)
class WorldState:
    q_robot: np.ndarray
    qd_robot: np.ndarray
    q_object: float
    qd_object: float


class BulletEngine(BulletClient):
    """Ground-truth simulation of a task in PyBullet (an :class:`~planboot.sim.engine.Engine`).

    Parameters
    ----------
    task:
        The task specification.
    gui:
        Open a PyBullet GUI window instead of the headless DIRECT client.
    """

    def __init__(self, task: TaskSpec, gui: bool = False):
        self.task = task
        self._gui = gui
        self.client = p.connect(p.GUI if gui else p.DIRECT)
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(1.0 / task.sim.physics_hz, physicsClientId=c)
        p.setPhysicsEngineParameter(
            deterministicOverlappingPairs=1,
            erp=task.sim.bullet.joint_erp,
            solverResidualThreshold=task.sim.bullet.solver_residual_threshold,
            physicsClientId=c,
        )
        self.floor = load_urdf(pybullet_data.getDataPath() + "/plane.urdf", key="plane.urdf", physicsClientId=c)
        r = task.robot
        robot_urdf = task.robot_urdf()
        self.robot = load_urdf(
            robot_urdf,
            list(r.base_position),
            list(rpy_to_quat(r.base_rpy)),
            key="robot.urdf",
            useFixedBase=True,
            physicsClientId=c,
        )
        self.fixtures = load_fixtures(c, task)
        self.object, self.obj = load_object(c, task, simulate=True)
        rj, rl = joint_index_map(c, self.robot)
        self.arm_joints = [rj[name] for name in parse_urdf(robot_urdf).chain_joints(r.ee_link)]
        self.n_joints = len(self.arm_joints)
        self.ee_link = rl[r.ee_link]
        self.robot_links = rl
        # the largest torque each velocity motor may apply: the task's effort limits (the URDF's
        # <limit effort> unless the task file sets them; with_robot_defaults fills them in)
        self.effort = np.asarray(r.effort_limits, dtype=float)
        if self.effort.shape != (len(self.arm_joints),):  # pragma: no cover - validate_task checks this
            raise ValueError(f"robot.effort_limits: {len(self.effort)} values for {len(self.arm_joints)} arm joints")
        self._effort = self.effort.tolist()  # what every velocity command sends
        # Other movable robot joints (e.g. fingers) are held where they are by stiff position motors.
        self.held_joints = [
            j
            for j in range(p.getNumJoints(self.robot, physicsClientId=c))
            if j not in self.arm_joints and p.getJointInfo(self.robot, j, physicsClientId=c)[2] != p.JOINT_FIXED
        ]
        o = task.object
        if not o.free:
            _, self.object_links = joint_index_map(c, self.object)
            self.grasp_link = self.object_links[o.grasp_link]
            joint = parse_urdf(task.resolve(o.urdf)).joints[o.joint]
            # PyBullet reads the URDF's damping but ignores its friction: model Coulomb friction with a
            # zero-velocity motor whose force limit is the friction force (the usual PyBullet idiom).
            p.changeDynamics(self.object, self.obj.joint, jointDamping=joint.damping, physicsClientId=c)
            for j in range(p.getNumJoints(self.object, physicsClientId=c)):
                p.setJointMotorControl2(
                    self.object,
                    j,
                    p.VELOCITY_CONTROL,
                    targetVelocity=0.0,
                    force=joint.friction if j == self.obj.joint else 0.0,
                    physicsClientId=c,
                )
                p.changeDynamics(self.object, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        else:
            # no air drag model: Bullet's default linear/angular damping (0.04) would slow a ball in
            # flight; rolling resistance comes from the URDF's rolling friction
            p.changeDynamics(self.object, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self.home = np.asarray(r.home, dtype=float)
        self._zeros = [0.0] * len(self.arm_joints)
        self.reset()

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        info = [p.getJointInfo(self.robot, j, physicsClientId=self.client) for j in self.arm_joints]
        return np.array([i[8] for i in info]), np.array([i[9] for i in info])

    # ------------------------------------------------------------------ state
    def reset(self, q_robot=None, q_object: float | None = None) -> None:
        """Put the robot and object at rest in the given configuration (defaults: home, start)."""
        c = self.client
        q_robot = self.home if q_robot is None else np.asarray(q_robot, dtype=float)
        q_object = self.task.object.start if q_object is None else float(q_object)
        for j, q in zip(self.arm_joints, q_robot):
            p.resetJointState(self.robot, j, float(q), 0.0, physicsClientId=c)
        self.obj.set(q_object)
        for j in self.held_joints:
            p.setJointMotorControl2(
                self.robot,
                j,
                p.POSITION_CONTROL,
                targetPosition=p.getJointState(self.robot, j, physicsClientId=c)[0],
                physicsClientId=c,
            )
        self.command_velocity(np.zeros(len(self.arm_joints)))

    def place(self, task: TaskSpec) -> None:
        """The world of ``task``'s poses, rebuilt (a new PyBullet client loading every body there):
        exactly the engine a fresh build of ``task`` gives. ``task`` becomes :attr:`task`.

        Why not move the bodies (:meth:`move`, ``resetBasePositionAndOrientation``): the episodes
        that follow then depend on where the bodies were placed before. Placing scene A and then B
        gives an episode in B that differs from placing B directly (in about 1 of 11 pairs of
        drawer-varied's scenes, by up to 0.05 rad in the observations), although every base, link
        pose and AABB is bit for bit the same: state inside Bullet's collision detection keeps the
        history. A run resumed, or an evaluation, would then not repeat an uninterrupted run's
        numbers. MuJoCo's ``place`` moves its bodies (its model holds no such state)."""
        same = (
            task.object.base_position == self.task.object.base_position
            and task.object.base_rpy == self.task.object.base_rpy
            and task.fixtures == self.task.fixtures
        )
        if same:
            self.task = task
            return
        p.disconnect(physicsClientId=self.client)
        self.__init__(task, self._gui)

    def move(self, task: TaskSpec) -> None:
        """Move the object's base and the fixtures to ``task``'s poses (``resetBasePositionAndOrientation``,
        which moves a fixed base as well: PyBullet updates its links and collision shapes at once);
        a free object's rest pose and axis follow. ``task`` becomes :attr:`task`: ``reset`` reads
        its ``object.start``, rendering its ``object.base_position``. Faster than :meth:`place`, but
        what follows depends on earlier placements (see there): for inspection, not for episodes."""
        o = task.object
        quat = rpy_to_quat(o.base_rpy)
        if o.free:
            # the body is placed by its rest pose (FreeObject.set): its centre of mass, as loaded
            self.obj.place(list(o.base_position), quat, free_axis(o.axis, quat))
            self.obj.set(o.start)
        else:
            self._move_base(self.object, o.base_position, quat)
        for body, f in zip(self.fixtures, task.fixtures):
            self._move_base(body, f.base_position, rpy_to_quat(f.base_rpy))
        self.task = task

    def _move_base(self, body: int, position, quat) -> None:
        """Put ``body``'s base link frame (the URDF's, as ``loadURDF`` places it) at (position, quat).

        PyBullet's base pose is its inertial frame's: the link frame composed with the URDF's
        ``<inertial><origin>``, computed here in double precision as ``loadURDF`` computes it (so
        that the base lands on the very bits a fresh load gives; ``p.multiplyTransforms`` rounds to
        float32). An inertial frame turned against its link (``rpy``) is composed by quaternion
        product, to round-off."""
        c = self.client
        dyn = p.getDynamicsInfo(body, -1, physicsClientId=c)
        ipos, iorn = dyn[3], dyn[4]
        M = _bt_matrix(quat)
        pos = [M[i][0] * ipos[0] + M[i][1] * ipos[1] + M[i][2] * ipos[2] + float(position[i]) for i in range(3)]
        # loadURDF keeps the base's rotation as a matrix and reads its quaternion back from it
        orn = _bt_rotation(M) if tuple(iorn) == (0.0, 0.0, 0.0, 1.0) else _quat_mul(quat, iorn)
        p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=c)

    def command_velocity(self, qd: np.ndarray) -> None:
        """Joint-velocity command for the arm, tracked by PyBullet's velocity motors, each applying at
        most its joint's ``robot.effort_limits`` torque."""
        p.setJointMotorControlArray(
            self.robot,
            self.arm_joints,
            p.VELOCITY_CONTROL,
            targetVelocities=qd.tolist(),
            forces=self._effort,
            physicsClientId=self.client,
        )

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.client)

    def state(self) -> WorldState:
        c = self.client
        js = p.getJointStates(self.robot, self.arm_joints, physicsClientId=c)
        q = np.fromiter((s[0] for s in js), float, len(js))
        qd = np.fromiter((s[1] for s in js), float, len(js))
        return WorldState(q, qd, self.obj.q(), self.obj.qd())

    def robot_q(self) -> np.ndarray:
        js = p.getJointStates(self.robot, self.arm_joints, physicsClientId=self.client)
        return np.fromiter((s[0] for s in js), float, len(js))

    def object_q(self) -> float:
        return self.obj.q()

    def object_left_rest(self) -> bool | None:
        """A free object: has it left its rest support (the ball the tee)? None for articulated ones."""
        return self.obj.left_rest()

    def success(self) -> None:
        """No criterion of its own: planboot's applies (``sim.env.is_success``)."""
        return None

    def object_sane_range(self) -> tuple[float, float]:
        """The q_O interval outside which the simulation has failed (``_bullet.objects``: a joint's
        range widened by its length, a free body's ``ESCAPE_DISTANCE``)."""
        return self.obj.sane_range()

    def object_escaped(self) -> str | None:
        """What went wrong if a free object was ejected or fell through the floor (at the position
        the last :meth:`object_q` read), else None."""
        return self.obj.escaped()

    def link_pose(self, body: int, link: int) -> tuple[np.ndarray, np.ndarray]:
        """World pose (position, quaternion xyzw) of a link frame (the URDF frame, not the inertial one)."""
        if link == -1:
            # PyBullet reports the base's inertial frame; undo the URDF's <inertial><origin>.
            com_pos, com_quat = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
            dyn = p.getDynamicsInfo(body, -1, physicsClientId=self.client)
            inv_pos, inv_quat = p.invertTransform(dyn[3], dyn[4])
            pos, quat = p.multiplyTransforms(com_pos, com_quat, inv_pos, inv_quat)
        else:
            s = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=self.client)
            pos, quat = s[4], s[5]
        return np.array(pos), np.array(quat)

    def contact_points(self):
        """Contacts between the robot and the object."""
        return p.getContactPoints(self.robot, self.object, physicsClientId=self.client)

    # ------------------------------------------------------------------ images
    def camera_image(
        self,
        width: int = 480,
        height: int = 360,
        target=None,
        distance: float = 1.6,
        yaw: float = 50.0,
        pitch: float = -30.0,
    ) -> np.ndarray:
        """An RGB image (H, W, 3) from TinyRenderer (works headless)."""
        target = list(self.task.object.base_position) if target is None else list(target)
        target[2] = max(target[2], 0.3)
        view = p.computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch, 0, 2, physicsClientId=self.client)
        proj = p.computeProjectionMatrixFOV(60, width / height, 0.05, 10.0, physicsClientId=self.client)
        img = p.getCameraImage(width, height, view, proj, renderer=p.ER_TINY_RENDERER, physicsClientId=self.client)
        return np.reshape(np.asarray(img[2], dtype=np.uint8), (height, width, 4))[:, :, :3]


def _bt_matrix(quat) -> list[list[float]]:
    """The rotation matrix of quaternion ``quat`` (x, y, z, w) as Bullet's ``btMatrix3x3::setRotation``
    computes it (double precision, in its order of operations)."""
    x, y, z, w = (float(v) for v in quat)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    xs, ys, zs = x * s, y * s, z * s
    wx, wy, wz = w * xs, w * ys, w * zs
    xx, xy, xz = x * xs, x * ys, x * zs
    yy, yz, zz = y * ys, y * zs, z * zs
    return [
        [1.0 - (yy + zz), xy - wz, xz + wy],
        [xy + wz, 1.0 - (xx + zz), yz - wx],
        [xz - wy, yz + wx, 1.0 - (xx + yy)],
    ]


def _bt_rotation(m) -> list[float]:
    """The quaternion (x, y, z, w) of rotation matrix ``m`` as ``btMatrix3x3::getRotation`` reads it."""
    trace = m[0][0] + m[1][1] + m[2][2]
    q = [0.0, 0.0, 0.0, 0.0]
    if trace > 0.0:
        s = math.sqrt(trace + 1.0)
        q[3] = s * 0.5
        s = 0.5 / s
        q[0] = (m[2][1] - m[1][2]) * s
        q[1] = (m[0][2] - m[2][0]) * s
        q[2] = (m[1][0] - m[0][1]) * s
    else:
        i = (2 if m[1][1] < m[2][2] else 1) if m[0][0] < m[1][1] else (2 if m[0][0] < m[2][2] else 0)
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(m[i][i] - m[j][j] - m[k][k] + 1.0)
        q[i] = s * 0.5
        s = 0.5 / s
        q[3] = (m[k][j] - m[j][k]) * s
        q[j] = (m[j][i] + m[i][j]) * s
        q[k] = (m[k][i] + m[i][k]) * s
    return q


def _quat_mul(a, b) -> list[float]:
    """The product a * b of quaternions (x, y, z, w)."""
    ax, ay, az, aw = (float(v) for v in a)
    bx, by, bz, bw = (float(v) for v in b)
    return [
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by + ay * bw + az * bx - ax * bz,
        aw * bz + az * bw + ax * by - ay * bx,
        aw * bw - ax * bx - ay * by - az * bz,
    ]


World = BulletEngine  # the name before the engine seam (issue 15)

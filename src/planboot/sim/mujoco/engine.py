"""``MujocoEngine``: the :class:`planboot.sim.engine.Engine` protocol on MuJoCo.

The scene is built once (``scene.build_scene``); the engine then only writes ``data.ctrl`` and
``data.qpos``/``qvel`` at reset, calls ``mj_step``, and reads the state through views of
``data.qpos`` made at construction (nothing is allocated per physics step).

q_O is the object joint's ``qpos`` or, for a free object, its centre of mass's displacement along
``object.axis`` from its rest position, with ``left_rest`` and ``escaped`` as the PyBullet engine
defines them (``sim.objects``).
"""

from __future__ import annotations

import numpy as np

from planboot.faults import ESCAPE_DISTANCE, free_body_escape
from planboot.kinematics.urdf import parse_urdf
from planboot.sim.mujoco.gl import MujocoUnavailable, import_mujoco
from planboot.sim.mujoco.profile import breakdown
from planboot.sim.mujoco.render import Renderers
from planboot.sim.mujoco.scene import build_scene, quat_wxyz, without_drivers_inertia
from planboot.tasks.spec import TaskSpec

mujoco = import_mujoco()

# as in sim/objects.py (the PyBullet engine): a free body this far from rest (m) was ejected; this far
# below the floor plus its radius, it fell through


def _slice_or_index(addresses: list[int]):
    """A slice when the addresses are consecutive (numpy then returns a view), else an index array."""
    if addresses == list(range(addresses[0], addresses[0] + len(addresses))):
        return slice(addresses[0], addresses[0] + len(addresses))
    return np.asarray(addresses)


class MujocoEngine:
    """Ground-truth simulation of a task on MuJoCo.

    Parameters
    ----------
    task:
        The task specification; ``task.sim.mujoco`` (``[sim.mujoco]``) holds this engine's settings.
    gui:
        Not supported (MuJoCo's viewer needs a display and its own loop); ``True`` is an error.
    """

    def __init__(self, task: TaskSpec, gui: bool = False):
        if gui:
            raise MujocoUnavailable(
                "the MuJoCo engine has no GUI here; run headless (gui=False) and use "
                "camera_image or planboot's rendering"
            )
        self.task = task
        self.scene = build_scene(task)
        m = self.model = self.scene.model
        self.data = mujoco.MjData(m)
        d = self.data
        arm = [m.joint(name).id for name in self.scene.arm_joints]
        self.n_joints = len(arm)
        self._arm_jnt = np.asarray(arm)
        self._q = _slice_or_index([int(m.jnt_qposadr[j]) for j in arm])
        # the motors' drivers: their velocity is the command (see scene: the motors are constraints)
        self._cmd = _slice_or_index([int(m.jnt_dofadr[m.joint(n).id]) for n in self.scene.motor_joints])
        self._held = [(int(m.jnt_qposadr[m.joint(n).id]), k) for k, n in enumerate(self.scene.held_joints)]
        self._motor_tendons = {m.tendon(n).id: k for k, n in enumerate(self.scene.motor_joints)}
        # views of MjData's buffers, made once: the per-step calls read and write through them (MjData's
        # own attributes make a new array object at every access); an index array where the addresses
        # are not consecutive (then indexing copies)
        self._qpos, self._qvel = d.qpos, d.qvel
        self._q_view = d.qpos[self._q] if isinstance(self._q, slice) else None
        self._cmd_view = d.qvel[self._cmd] if isinstance(self._cmd, slice) else None
        o = task.object
        self._free = o.free
        if o.free:
            body = m.body(self.scene.object_body)
            j = int(m.body_jntadr[body.id])
            self._obj_qadr = int(m.jnt_qposadr[j])
            self._obj_vadr = int(m.jnt_dofadr[j])
            self._pos = d.qpos[self._obj_qadr : self._obj_qadr + 3]  # views: the body frame's position
            self._quat = d.qpos[self._obj_qadr + 3 : self._obj_qadr + 7]
            ipos = np.asarray(m.body_ipos[body.id], dtype=float)
            self._ipos = ipos if np.any(ipos) else None  # the centre of mass in the body frame
            self._set_rest(o)
            urdf = parse_urdf(task.resolve(o.urdf))
            self.radius = float(urdf.sphere_radius[urdf.root])
            self._obj_range = (-ESCAPE_DISTANCE, ESCAPE_DISTANCE)
        else:
            j = m.joint(self.scene.object_joint).id
            self._obj_qadr = int(m.jnt_qposadr[j])
            self._obj_vadr = int(m.jnt_dofadr[j])
            lower, upper = (float(v) for v in m.jnt_range[j]) if m.jnt_limited[j] else (0.0, 0.0)
            if lower < upper:
                margin = max(upper - lower, 0.1)
                self._obj_range = (lower - margin, upper + margin)
            else:
                self._obj_range = (-np.inf, np.inf)
        # the bodies place() moves: the object's root (an articulated object's is welded to the world,
        # fusestatic off) and each fixture's; the URDF's root link is its body's frame (urdf_spec)
        self._object_body = m.body(self.scene.object_body).id
        self._fixture_bodies = [m.body(name).id for name in self.scene.fixture_bodies]
        self.home = np.asarray(task.robot.home, dtype=float)
        self._renderers = Renderers(self.model)
        self._camera = None
        self.reset()

    def _set_rest(self, o) -> None:
        """A free object's rest pose and axis from ``o`` (the task's object): its body frame, its
        centre of mass (what q_O is measured from) and its axis, in the world frame."""
        rest_quat = quat_wxyz(o.base_rpy)
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, rest_quat)
        R = R.reshape(3, 3)
        frame = np.asarray(o.base_position, dtype=float)
        self._rest_frame, self._rest_quat = frame, rest_quat
        self.rest = frame + (R @ self._ipos if self._ipos is not None else 0.0)  # the centre of mass at rest
        self.axis = R @ np.asarray(o.axis, dtype=float)
        self.axis /= np.linalg.norm(self.axis)
        self._last = tuple(self.rest.tolist())
        self._rest_t = self._last

    def place(self, task: TaskSpec) -> None:
        """Move the object's root body and each fixture's to ``task``'s poses (``model.body_pos`` /
        ``body_quat``, as the compiler sets them from the task file; a static body's world pose is
        computed from them at every ``mj_kinematics``), followed by ``mj_forward``; a free object's
        rest pose (its free joint's ``qpos0`` too) follows. ``task`` becomes :attr:`task`."""
        m, d = self.model, self.data
        o = task.object
        self._move_body(self._object_body, o.base_position, o.base_rpy)
        if self._free:
            self._set_rest(o)
            m.qpos0[self._obj_qadr : self._obj_qadr + 3] = self._rest_frame
            m.qpos0[self._obj_qadr + 3 : self._obj_qadr + 7] = self._rest_quat
            m.qpos_spring[self._obj_qadr : self._obj_qadr + 7] = m.qpos0[self._obj_qadr : self._obj_qadr + 7]
            self._pos[:] = self._rest_frame
            self._quat[:] = self._rest_quat
        for body, f in zip(self._fixture_bodies, task.fixtures):
            self._move_body(body, f.base_position, f.base_rpy)
        self.task = task
        # the constants the compiler derives at qpos0 (body and dof invweight0, which scale the
        # constraints' regularisation; dof_M0, dof_length), as a fresh build of ``task`` has them
        mujoco.mj_setConst(m, d)
        without_drivers_inertia(m, len(self.scene.motor_joints))
        mujoco.mj_forward(m, d)

    def _move_body(self, body: int, position, rpy) -> None:
        self.model.body_pos[body] = position
        self.model.body_quat[body] = quat_wxyz(rpy)

    # ------------------------------------------------------------------ state
    def reset(self, q_robot=None, q_object: float | None = None) -> None:
        """Robot and object at rest in the given configuration (defaults: home, start), every other
        state of the simulation (time, contacts, solver warm start) as after construction."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._q] = self.home if q_robot is None else np.asarray(q_robot, dtype=float)
        q_object = self.task.object.start if q_object is None else float(q_object)
        if self._free:
            com = self.rest + q_object * self.axis
            self._quat[:] = self._rest_quat
            if self._ipos is None:
                self._pos[:] = com
            else:
                R = np.empty(9)
                mujoco.mju_quat2Mat(R, self._rest_quat)
                self._pos[:] = com - R.reshape(3, 3) @ self._ipos
            self._last = tuple(com.tolist())
        else:
            d.qpos[self._obj_qadr] = q_object
        for qadr, act in self._held:
            d.ctrl[act] = d.qpos[qadr]
        d.qvel[self._cmd] = 0.0
        mujoco.mj_forward(m, d)

    def command_velocity(self, qd: np.ndarray) -> None:
        """Velocity command of the arm's motors (each applies at most its ``robot.effort_limits``):
        the velocity of their drivers, which their inertia keeps until the next command."""
        if self._cmd_view is not None:
            self._cmd_view[:] = qd
        else:
            self._qvel[self._cmd] = qd

    def step(self, n: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, n)

    def robot_q(self) -> np.ndarray:
        return self._q_view.copy() if self._q_view is not None else self._qpos[self._q]

    def robot_qd(self) -> np.ndarray:
        """(n_joints,) arm joint velocities (not part of the protocol; tests and benchmarks use it)."""
        m = self.model
        return self.data.qvel[[int(m.jnt_dofadr[j]) for j in self._arm_jnt]]

    def motor_torques(self) -> np.ndarray:
        """(n_joints,) the torque each arm motor applied in the last step (not part of the protocol;
        tests use it): its tendon's friction-constraint force, at most the joint's effort limit."""
        d = self.data
        out = np.zeros(self.n_joints)
        n = d.nefc
        rows = np.flatnonzero(d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_FRICTION_TENDON)
        for r in rows:
            k = self._motor_tendons.get(int(d.efc_id[r]))
            if k is not None:
                out[k] = d.efc_force[r]
        return out

    def object_q(self) -> float:
        if not self._free:
            return self._qpos.item(self._obj_qadr)
        p = self._pos
        if self._ipos is None:
            x, y, z = p.tolist()
        else:
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, self._quat)
            x, y, z = (p + R.reshape(3, 3) @ self._ipos).tolist()
        self._last = (x, y, z)  # kept for object_escaped, which runs right after this in every env step
        rx, ry, rz = self._rest_t
        ax, ay, az = self.axis.tolist()
        return (x - rx) * ax + (y - ry) * ay + (z - rz) * az

    def object_qd(self) -> float:
        """q̇_O (not part of the protocol)."""
        if not self._free:
            return float(self.data.qvel[self._obj_vadr])
        return float(self.data.qvel[self._obj_vadr : self._obj_vadr + 3] @ self.axis)

    def object_left_rest(self) -> bool | None:
        if not self._free:
            return None
        self.object_q()
        return bool(np.linalg.norm(np.asarray(self._last) - self.rest) > self.radius)

    def success(self) -> None:
        """No criterion of its own: planboot's applies (``sim.env.is_success``)."""
        return None

    def breakdown(self, run, every: int = 7) -> dict:
        """Where MuJoCo's time goes while ``run()`` steps this engine (not part of the protocol;
        ``planboot bench`` uses it): ``planboot.sim.mujoco.profile.breakdown``. Resets the engine."""
        return breakdown(self, run, every)

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        m = self.model
        lower = np.where(m.jnt_limited[self._arm_jnt], m.jnt_range[self._arm_jnt, 0], -np.inf)
        upper = np.where(m.jnt_limited[self._arm_jnt], m.jnt_range[self._arm_jnt, 1], np.inf)
        return lower.astype(float), upper.astype(float)

    def object_sane_range(self) -> tuple[float, float]:
        return self._obj_range

    def object_escaped(self) -> str | None:
        """As the PyBullet engine: more than ``ESCAPE_DISTANCE`` from rest, or through the floor; from
        the position :meth:`object_q` last read."""
        if not self._free:
            return None
        return free_body_escape(self._last, self._rest_t, self.radius)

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
        """An RGB image (height, width, 3) uint8 from MuJoCo's renderer, headless (OSMesa or EGL),
        seen as PyBullet's ``computeViewMatrixFromYawPitchRoll(target, distance, yaw, pitch)`` sees
        the scene (MuJoCo's azimuth is PyBullet's yaw + 90°), with PyBullet's 60° field of view."""
        target = list(self.task.object.base_position) if target is None else list(target)
        target[2] = max(target[2], 0.3)
        return self._renderers.image(self.data, width, height, target, distance, yaw, pitch)

    def close(self) -> None:
        """Close the renderers (their GL contexts) and drop the model and data."""
        self._renderers.close()
        self.data = None
        self.model = None
        self._qpos = self._qvel = self._q_view = self._cmd_view = self._pos = self._quat = None

    def __enter__(self):
        return self

    def __del__(self):  # pragma: no cover - best effort: a renderer left open complains at exit
        try:
            self.close()
        except Exception:
            pass

    def __exit__(self, *exc):
        self.close()

"""The engine seam: the PyBullet engine is an Engine, the env uses nothing else, and the task keys and
the gymnasium kwarg that choose an engine."""

from __future__ import annotations

import dataclasses
import logging
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import planboot  # noqa: F401  (registers the envs)
from planboot import registry
from planboot.errors import TaskError
from planboot.sim import env as env_module
from planboot.sim.bullet import BulletEngine, World
from planboot.sim.engine import ENGINES, Engine, engine_class, make_engine
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import TASK_DIR, load_task, task_from_dict, with_engine


def _mujoco_installed() -> bool:
    try:
        engine_class("mujoco")
    except TaskError:
        return False
    return True


# ------------------------------------------------------------------ the PyBullet engine is an Engine


@pytest.mark.parametrize("name", ["drawer", "tball"])
def test_bullet_engine_implements_the_protocol(name):
    task = load_task(name)
    with make_engine(task) as e:
        assert isinstance(e, Engine) and type(e) is BulletEngine and World is BulletEngine
        assert e.task is task and e.n_joints == 7
        lo, hi = e.joint_limits()
        assert lo.shape == hi.shape == (7,) and np.all(lo < hi)
        e.reset()
        assert np.array_equal(e.robot_q(), np.asarray(task.robot.home))
        assert e.object_q() == pytest.approx(task.object.start)
        e.command_velocity(np.full(7, 0.1))
        e.step(4)
        assert np.all(e.robot_q() != np.asarray(task.robot.home))
        low, high = e.object_sane_range()
        assert low < task.object.start < high
        assert e.object_escaped() is None
        assert (e.object_left_rest() is None) == (name == "drawer")
        assert e.success() is None  # no criterion of its own: planboot's applies
        assert e.camera_image(32, 24).shape == (24, 32, 3)
    assert e.client is None  # closed


def test_engine_names_come_from_the_registry():
    assert ENGINES == tuple(registry.ENGINES) == ("bullet", "mujoco")
    assert engine_class("bullet") is BulletEngine
    with pytest.raises(TaskError, match=r"sim.engine: got 'ode'; expected one of bullet, mujoco"):
        engine_class("ode")


@pytest.mark.skipif(_mujoco_installed(), reason="the MuJoCo engine is installed")
def test_a_missing_engine_says_what_to_install():
    with pytest.raises(TaskError) as err:
        make_engine(with_engine(load_task("drawer"), "mujoco"))
    assert str(err.value).count("\n") == 0 and 'pip install -c constraints.txt -e ".[mujoco]"' in str(err.value)


# ------------------------------------------------------------------ the env sees only the protocol


class KinematicEngine:
    """An Engine without physics: the arm integrates its commanded velocity, the object follows the
    first joint. Enough to show that PlanbootEnv needs nothing but the protocol."""

    def __init__(self, task, gui=False):
        self.task, self.n_joints = task, len(task.robot.home)
        self.dt = 1.0 / task.sim.physics_hz
        self.closed = False
        self.reset()

    def reset(self, q_robot=None, q_object=None):
        self.q = np.array(self.task.robot.home if q_robot is None else q_robot, dtype=float)
        self.q0 = float(self.task.object.start if q_object is None else q_object)
        self.qd = np.zeros(self.n_joints)

    def command_velocity(self, qd):
        self.qd = np.array(qd, dtype=float)

    def step(self, n=1):
        self.q = self.q + n * self.dt * self.qd

    def robot_q(self):
        return self.q.copy()

    def object_q(self):
        return self.q0 + 0.1 * (self.q[0] - self.task.robot.home[0])

    def object_left_rest(self):
        return None

    def success(self):
        return None

    def joint_limits(self):
        return np.full(self.n_joints, -3.0), np.full(self.n_joints, 3.0)

    def object_sane_range(self):
        return -1.0, 1.0

    def object_escaped(self):
        return None

    def camera_image(self, width=480, height=360, target=None, distance=1.6, yaw=50.0, pitch=-30.0):
        return np.zeros((height, width, 3), np.uint8)

    def place(self, task):  # no scene to move
        self.task = task

    def close(self):
        self.closed = True


def test_the_env_runs_on_any_engine_of_the_protocol(monkeypatch):
    built = []

    def make(task, *, gui=False):
        built.append(KinematicEngine(task, gui=gui))
        return built[-1]

    monkeypatch.setattr(env_module, "make_engine", make)
    assert isinstance(KinematicEngine(load_task("drawer")), Engine)
    env = PlanbootEnv("drawer")
    obs, _ = env.reset()
    a = np.zeros(7)
    a[0] = 1.0
    obs2, r, term, trunc, info = env.step(a)
    assert not term and obs2[0] == pytest.approx(obs[0] + env.dt) and obs2[-1] == pytest.approx(obs[-1] + 0.1 * env.dt)
    assert r == pytest.approx(-60.0 * (0.3 - obs2[-1]) ** 2 - 0.001)
    # a fault (the object beyond the engine's sane range) ends the episode and the next reset
    # builds a new engine through make_engine
    built[-1].q0 = 5.0
    _, _, term, _, info = env.step(np.zeros(7))
    assert term and "far outside its range" in info["fault"]
    env.reset()
    assert len(built) == 2 and built[0].closed and env.engine is built[1] and env.world is built[1]
    assert env.render().shape == (360, 480, 3)
    env.close()
    assert built[1].closed


# ------------------------------------------------------------------ choosing the engine


def test_gym_make_passes_the_engine_through():
    e = gym.make("planboot/DrawerOpen-v0", engine="bullet")
    try:
        assert e.unwrapped.task.sim.engine == "bullet" and isinstance(e.unwrapped.env.engine, BulletEngine)
        e.reset()
    finally:
        e.close()
    if _mujoco_installed():
        from planboot.sim.mujoco import MujocoEngine  # optional: mujoco

        e = gym.make("planboot/DrawerOpen-v0", engine="mujoco")
        assert e.unwrapped.task.sim.engine == "mujoco" and type(e.unwrapped.env.engine) is MujocoEngine
        e.close()
    else:
        with pytest.raises(TaskError, match=r"\.\[mujoco\]"):
            gym.make("planboot/DrawerOpen-v0", engine="mujoco")
    with pytest.raises(TaskError, match="engine: got 'ode'"):
        gym.make("planboot/DrawerOpen-v0", engine="ode")


def test_with_engine_is_a_different_configuration():
    t = load_task("drawer")
    assert t.sim.engine == "bullet" and with_engine(t, None) is t and with_engine(t, "bullet") is t
    m = with_engine(t, "mujoco")
    assert m.sim.engine == "mujoco" and m.to_dict() != t.to_dict()
    assert dataclasses.replace(m, sim=t.sim) == t


def _microwave_text(tmp_path, old: str, new: str):
    text = (TASK_DIR / "microwave.toml").read_text().replace('"assets/', f'"{(TASK_DIR / "assets").as_posix()}/')
    assert text.count(old) == 1
    path = tmp_path / "door.toml"
    path.write_text(text.replace(old, new))
    return path


def _slam(task, speed: float) -> float:
    """The door's angle 2 s after it was at 0.6 rad moving shut at ``speed`` (test_joint_stop)."""
    from planboot._bullet import pybullet as p

    with make_engine(task) as w:
        w.reset(q_robot=np.zeros(7), q_object=0.6)
        p.resetJointState(w.object, w.obj.joint, 0.6, -speed, physicsClientId=w.client)
        w.step(int(2 * task.sim.physics_hz))
        return w.object_q()


def test_sim_bullet_joint_erp_is_read_and_the_old_key_is_an_alias(tmp_path, caplog):
    assert load_task("microwave").sim.bullet.joint_erp == 0.01
    assert load_task("drawer").sim.bullet.joint_erp == 0.2  # Bullet's default
    new = load_task(_microwave_text(tmp_path, "joint_erp = 0.01", "joint_erp = 0.2"))
    assert new.sim.bullet.joint_erp == 0.2
    assert (
        _slam(new, 5.0) > 0.5 and abs(_slam(load_task("microwave"), 5.0)) < 0.02
    )  # the engine uses it: Bullet's default ERP throws the door back open
    with caplog.at_level(logging.WARNING, logger="planboot"):
        old = load_task(_microwave_text(tmp_path, "[sim.bullet]\njoint_erp = 0.01", "joint_erp = 0.05"))
    assert old.sim.bullet.joint_erp == 0.05
    assert "sim.joint_erp is deprecated: write it as [sim.bullet] joint_erp" in caplog.text
    # the config.json of a run directory written before the engine seam
    import json

    d = json.loads(json.dumps(load_task("microwave").to_dict()))
    sim = {k: v for k, v in d["sim"].items() if k not in ("engine", "bullet", "mujoco")}
    assert task_from_dict({**d, "sim": {**sim, "joint_erp": 0.01}}) == load_task("microwave")


def test_sim_bullet_solver_residual_threshold_reaches_pybullet(monkeypatch):
    """The setting is passed to PyBullet's solver (which does not report it back): each world
    sets ``solverResidualThreshold`` to the task's value, PyBullet's own 1e-7 by default."""
    from planboot.sim.bullet import world as world_module

    real, sent = world_module.p.setPhysicsEngineParameter, []

    def spy(**kw):
        sent.append(kw.get("solverResidualThreshold"))
        return real(**kw)

    monkeypatch.setattr(world_module.p, "setPhysicsEngineParameter", spy)
    for task in (load_task("drawer"), load_task("drawer", ["sim.bullet.solver_residual_threshold=0"])):
        World(task).close()
    assert sent == [1e-7, 0.0]


def test_a_task_with_local_paths_loads_without_pybullet_data(tmp_path):
    """pybullet_data is where relative asset paths may point; a task whose paths are all absolute
    does not need it to load (assets are shared by every engine)."""
    import pybullet_data

    data = pybullet_data.getDataPath()
    text = (TASK_DIR / "drawer.toml").read_text().replace('"assets/', f'"{(TASK_DIR / "assets").as_posix()}/')
    text = text.replace('urdf = "kuka_iiwa/model.urdf"', f'urdf = "{data}/kuka_iiwa/model.urdf"')
    path = tmp_path / "local.toml"
    path.write_text(text)
    code = (
        "import sys; sys.modules['pybullet_data'] = None; sys.modules['pybullet'] = None\n"
        "from planboot.tasks.spec import load_task\n"
        f"t = load_task({str(path)!r})\n"
        "assert t.sim.engine == 'bullet' and 'torch' not in sys.modules\n"
        "print('ok')"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr

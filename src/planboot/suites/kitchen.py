"""FrankaKitchen-v1 (gymnasium-robotics) as planboot tasks: the suite's own env, model and success.

The env is ``gymnasium.make("FrankaKitchen-v1", tasks_to_complete=[suite.task])`` itself, stepped as
the suite steps it (its MJCF, its Franka, its 2 ms physics with 40 substeps per action, so control at
12.5 Hz, its position servos driven from a normalised joint-velocity action, its observation noise).
planboot wraps it to the paper's MDP (``sim.env.PlanbootEnv`` over :class:`KitchenEngine`):

* state [q_R, q_O]: the suite's observation of the 7 arm joints and of the task's joint
  (``object.joint``), noise included (what any agent on the suite sees);
* action: the 7 arm joint velocities in rad/s; the suite's normalised action is a / 2 (its
  ``act_rng``: action 1 is 2 rad/s), so the velocity limits are 2 rad/s. The fingers are not part of
  the action; ``suite.gripper`` says what they do, through their own actuators: ``"open"`` (held
  open: a bar between them is pushed sideways), ``"closed"`` (held shut, a blunt pusher) or
  ``"reflex"`` (open until the tool point comes within ``GRASP_RADIUS`` of the grasp site, then
  closed for the rest of the episode: a grasp reflex, the same for every policy, planner's or random);
* reward: planboot's, −c (q_O* − q_O)² − w ‖a‖², computed by the env as for every task;
* success: the suite's own bookkeeping, ``info["episode_task_completions"]`` (its distance
  threshold ``BONUS_THRESH`` on the task's joints), read by :meth:`KitchenEngine.success`.

An episode starts from the suite's own reset (``env.reset(seed=suite.seed)``, so its observation
noise repeats episode after episode) with the suite's start state, or with the arm and the task's
joint elsewhere (a perturbed demo's start) through the suite's ``init_qpos``: nothing is set inside
an episode. Every contact is the suite's physics.

The planner's model is a copy of the env's ``MjModel`` (``planning.mujoco_scene.MujocoScene``): FK
and Jacobians of the ``end_effector`` site from MuJoCo, collisions from MuJoCo's collision detection
against the whole kitchen; the hand and fingers may touch the moving part along the grasp path.

:class:`KitchenSuite` is all of it as a ``planboot.suites.base.Suite`` (``registry.SUITES["kitchen"]``);
a task's ``[suite]`` keys besides ``name`` are :class:`KitchenSettings` (``task.suite.settings``).
"""

from __future__ import annotations

import contextlib
import copy
import functools
import io
from dataclasses import dataclass

import numpy as np

from planboot.errors import TaskError
from planboot.kinematics.object_model import ObjectModel, transform
from planboot.suites.base import NoExpert, own_env_only
from planboot.tasks.spec import validate_horizon

ENV_ID = "FrankaKitchen-v1"
ARM_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
EE_SITE = "end_effector"
ROBOT_ROOT = "panda0_link0"
HAND = ("panda0_link7", "panda0_leftfinger", "panda0_rightfinger")
ACTION_SCALE = 2.0  # rad/s per unit of the suite's normalised action (its act_rng)
GRIPPER = {"open": 1.0, "closed": -1.0, "reflex": 1.0}  # the fingers' normalised command at the start
GRASP_RADIUS = 0.03  # m: gripper "reflex" closes the fingers once the tool point is this near the grasp site
OBS_ROBOT = 18  # the observation's robot part: 9 joint positions, 9 velocities; then qpos[9:], qvel[9:]


def _gym():
    """gymnasium with gymnasium-robotics' envs registered (its import prints a notice about Adroit
    envs on stdout: kept off the user's terminal). MuJoCo's headless GL back end is chosen first
    (``planboot.sim.mujoco``), before gymnasium-robotics imports mujoco."""
    import gymnasium  # optional: the kitchen extra (gymnasium-robotics), imported when a kitchen env is made

    import planboot.sim.mujoco  # noqa: F401  optional: mujoco (imported with the headless GL back end)

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        import gymnasium_robotics  # optional: the kitchen extra
    gymnasium.register_envs(gymnasium_robotics)
    return gymnasium


def make_suite_env(suite, max_steps: int):
    """The suite's env for ``suite`` (its ``KitchenSettings``): the task alone, no termination on completion
    (planboot's episodes have a fixed horizon), completions still recorded."""
    gym = _gym()
    try:
        return gym.make(
            suite.env,
            tasks_to_complete=[suite.task],
            terminate_on_tasks_completed=False,
            max_episode_steps=max(1, int(max_steps)),
            disable_env_checker=True,
        )
    except ValueError as e:
        raise TaskError(f"suite.task: got {suite.task!r}; {e}") from None


def bare_env(task):
    """The suite's env of ``task`` as the suite makes it, for an episode of the task's horizon."""
    return make_suite_env(task.suite.settings, task.n_steps + 1)


@dataclass(frozen=True)
class Facts:
    """What the loaded suite model says about its robot and joints (read once per process)."""

    init_qpos: np.ndarray
    control_hz: float
    effort: tuple[float, ...]
    base: tuple[float, ...]
    joints: dict  # joint name -> (type "revolute"/"prismatic"/other, qpos address, lower, upper)
    sites: tuple[str, ...]
    goals: dict  # suite task -> its goal vector
    task_indices: dict  # suite task -> qpos indices of its goal
    threshold: float


def facts(env_id: str = ENV_ID) -> Facts:
    """What the suite's loaded model says (its env is made once per process: ``_loaded``)."""
    return _loaded(env_id)[0]


@functools.lru_cache(maxsize=2)
def _loaded(env_id: str):
    """(``Facts``, a copy of the suite env's ``MjModel``), from one env made and closed here."""
    import mujoco  # optional: mujoco

    if env_id != ENV_ID:
        raise TaskError(f"suite.env: got {env_id!r}; expected {ENV_ID!r}")
    env = make_suite_env(_Suite(env_id, "microwave"), 1)
    try:
        u = env.unwrapped
        m, d = u.model, u.data
        from gymnasium_robotics.envs.franka_kitchen import kitchen_env as ke  # optional: the kitchen extra

        mujoco.mj_forward(m, d)
        kinds = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}
        joints = {}
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j)
            joints[name] = (
                kinds.get(int(m.jnt_type[j]), "other"),
                int(m.jnt_qposadr[j]),
                float(m.jnt_range[j][0]),
                float(m.jnt_range[j][1]),
            )
        act = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, f"panda0_joint{i}") for i in range(1, 8)]
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, ROBOT_ROOT)
        return Facts(
            init_qpos=np.array(u.robot_env.init_qpos, dtype=float),
            control_hz=1.0 / float(u.robot_env.dt),
            effort=tuple(float(m.actuator_forcerange[a][1]) for a in act),
            base=tuple(float(v) for v in d.xpos[root]),
            joints=joints,
            sites=tuple(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_SITE, s) for s in range(m.nsite)),
            goals={k: np.asarray(v, dtype=float) for k, v in ke.OBS_ELEMENT_GOALS.items()},
            task_indices={k: np.asarray(v) for k, v in ke.OBS_ELEMENT_INDICES.items()},
            threshold=float(ke.BONUS_THRESH),
        ), copy.deepcopy(m)
    finally:
        env.close()


@dataclass(frozen=True)
class _Suite:  # what make_suite_env needs, before a task's KitchenSettings exist
    env: str
    task: str


# --------------------------------------------------------------------------------------------
# The task file
# --------------------------------------------------------------------------------------------

_NOT_HERE = {
    "robot": ("urdf", "tool", "tool_parent", "tool_xyz", "tool_rpy", "base_position", "base_rpy"),
    "object": ("urdf", "kind", "axis", "base_position", "base_rpy"),
    "sim": ("physics_hz", "control_hz"),
}


def _table(data: dict, key: str) -> dict:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise TaskError(f"{key}: got {t!r}; expected a table")
    return dict(t)


def fill(data: dict) -> dict:
    """A kitchen task file's table, with what the suite decides filled in: the robot (the suite's
    Franka: its arm joints' start, 2 rad/s velocity limits, the actuators' force limits, its base),
    the rates (the suite's), the engine. Keys that name what the suite owns are errors."""
    data = dict(data)
    suite = _table(data, "suite")
    suite.setdefault("env", ENV_ID)
    if not isinstance(suite["env"], str):
        raise TaskError(f"suite.env: got {suite['env']!r}; expected {ENV_ID!r}")
    f = facts(suite["env"])
    for table, keys in _NOT_HERE.items():
        t = _table(data, table)
        for k in keys:
            if k in t:
                raise TaskError(
                    f"{table}.{k}: a kitchen task's {'scene and robot are' if table != 'sim' else 'rates are'} "
                    f"the suite's ({suite['env']}); leave it out"
                )
    if "fixtures" in data:
        raise TaskError(f"fixtures: a kitchen task's scene is the suite's ({suite['env']}); leave it out")
    sim = _table(data, "sim")
    if sim.get("engine", "mujoco") != "mujoco":
        raise TaskError(
            f"sim.engine: got {sim['engine']!r}; a kitchen task runs on the suite's own MuJoCo env "
            "(expected 'mujoco' or nothing)"
        )
    sim.update(engine="mujoco", physics_hz=f.control_hz, control_hz=f.control_hz)
    robot = _table(data, "robot")
    robot.update(urdf="", base_position=list(f.base))
    robot.setdefault("ee_link", EE_SITE)
    adr = [f.joints[j][1] for j in ARM_JOINTS]
    # the suite's start; its joint 2 (-1.7685) lies 6 mrad beyond its own range, which the planner
    # cannot start from: clipped into it (the env still resets to the suite's own start)
    lo, hi = arm_limits_of(f)
    robot.setdefault("home", [float(min(max(f.init_qpos[a], l), h)) for a, l, h in zip(adr, lo, hi)])
    robot.setdefault("velocity_limits", [ACTION_SCALE] * len(ARM_JOINTS))
    robot.setdefault("effort_limits", list(f.effort))
    robot.setdefault("acceleration_limits", [5.0] * len(ARM_JOINTS))
    data.update(suite=suite, sim=sim, robot=robot)
    return data


def validate(spec) -> None:
    """The kitchen's checks of a loaded task (after ``fill``)."""
    s, o, r = spec.suite.settings, spec.object, spec.robot
    if len(s.grasp_rpy) != 3:
        raise TaskError(f"suite.grasp_rpy: got {list(s.grasp_rpy)!r}; expected 3 numbers")
    f = facts(s.env)
    if s.task not in f.goals:
        raise TaskError(f"suite.task: got {s.task!r}; expected one of {', '.join(map(repr, f.goals))}")
    if s.gripper not in GRIPPER:
        raise TaskError(
            f"suite.gripper: got {s.gripper!r}; expected 'open' (fingers held open), 'closed' "
            f"(held shut) or 'reflex' (closed once the tool point is within {GRASP_RADIUS} m of the grasp site)"
        )
    if o.joint not in f.joints:
        movable = [
            n for n, (k, *_) in f.joints.items() if k != "other" and n not in ARM_JOINTS and not n.startswith("robot:")
        ]
        raise TaskError(f"object.joint: got {o.joint!r}; expected a joint of the kitchen: {', '.join(movable)}")
    kind, adr, lo, hi = f.joints[o.joint]
    if kind not in ("revolute", "prismatic") or o.joint.startswith("robot:"):
        raise TaskError(f"object.joint: {o.joint!r} is not a revolute or prismatic joint of the scene")
    if adr not in set(f.task_indices[s.task].tolist()):
        raise TaskError(
            f"object.joint: {o.joint!r} is not a joint of suite task {s.task!r} (its joints' qpos "
            f"indices are {f.task_indices[s.task].tolist()})"
        )
    if o.grasp_link not in f.sites:
        raise TaskError(
            f"object.grasp_link: got {o.grasp_link!r}; expected a site of the kitchen: "
            f"{', '.join(x for x in f.sites if x)}"
        )
    if r.ee_link not in f.sites:
        raise TaskError(f"robot.ee_link: got {r.ee_link!r}; expected a site of the kitchen (the hand's is {EE_SITE!r})")
    for key in ("start", "goal"):
        v = getattr(o, key)
        if not lo - 1e-9 <= v <= hi + 1e-9:
            raise TaskError(f"object.{key}: got {v!r}; expected a value within the joint limits [{lo}, {hi}]")
    if o.start == o.goal:
        raise TaskError(f"object.goal: got {o.goal!r}, equal to object.start; expected a different configuration")
    if isinstance(o.approach, str):
        raise TaskError(
            f"object.approach: got {o.approach!r}; a kitchen task takes a direction [x, y, z] in the "
            "grasp frame (suite.grasp_rpy turns the site's frame into it), or nothing (its +z)"
        )
    if r.action != "joint_velocity":
        raise TaskError(
            f"robot.action: got {r.action!r}; the kitchen's Franka is commanded by its joints, expected 'joint_velocity'"
        )
    for key in ("home", "velocity_limits", "acceleration_limits", "effort_limits"):
        if len(getattr(r, key)) != len(ARM_JOINTS):
            raise TaskError(
                f"robot.{key}: got {len(getattr(r, key))} values; expected {len(ARM_JOINTS)} (one per arm joint)"
            )
    for name, q, a, b in zip(ARM_JOINTS, r.home, *arm_limits_of(f)):
        if not a - 1e-9 <= q <= b + 1e-9:
            raise TaskError(f"robot.home: {name} = {q!r} is outside its limits [{a}, {b}]")


# --------------------------------------------------------------------------------------------
# The planner's side: the object's kinematic estimate, the robot and the scene
# --------------------------------------------------------------------------------------------


def planner_mjmodel(env_id: str = ENV_ID):
    """A fresh copy of the suite's model, the planner's own (never the env's)."""
    return copy.deepcopy(_loaded(env_id)[1])


def object_model(task):
    """The task joint's kinematics as the loaded model gives them, at the suite's start state: its
    type, axis and frame in the world, its limits, and the grasp frame (``object.grasp_link``, a
    site, turned by ``suite.grasp_rpy``) in the joint's moving frame (a ``kinematics.object_model.
    ObjectModel``)."""
    import mujoco  # optional: mujoco

    f = facts(task.suite.settings.env)
    m = planner_mjmodel(task.suite.settings.env)
    d = mujoco.MjData(m)
    d.qpos[:] = f.init_qpos
    kind, adr, lo, hi = f.joints[task.object.joint]
    d.qpos[adr] = 0.0  # the joint's zero: ObjectModel's motion M(q) is about it
    mujoco.mj_kinematics(m, d)
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, task.object.joint)
    body = int(m.jnt_bodyid[j])
    T_body = np.eye(4)
    T_body[:3, :3], T_body[:3, 3] = d.xmat[body].reshape(3, 3), d.xpos[body]
    T_joint = T_body @ transform(m.jnt_pos[j])  # the joint's frame: the body's axes at the anchor
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, task.object.grasp_link)
    T_site = np.eye(4)
    T_site[:3, :3], T_site[:3, 3] = d.site_xmat[site].reshape(3, 3), d.site_xpos[site]
    T_grasp = np.linalg.inv(T_joint) @ T_site @ transform((0.0, 0.0, 0.0), task.suite.settings.grasp_rpy)
    axis = np.asarray(m.jnt_axis[j], dtype=float)
    return ObjectModel(
        joint_type=kind,
        axis=axis / np.linalg.norm(axis),
        T_world_joint=T_joint,
        T_joint_grasp=T_grasp,
        lower=lo,
        upper=hi,
        start=task.object.start,
        goal=task.object.goal,
    )


def planner_model(task, estimate=None):
    """The planner's MuJoCo model of the kitchen (``planning.mujoco_scene.MujocoScene``), the arm at
    home and the object at its start, placed where ``estimate`` believes it."""
    from planboot.planning.mujoco_scene import MujocoScene  # optional: mujoco (imported by it)

    f = facts(task.suite.settings.env)
    qpos = f.init_qpos.copy()
    qpos[f.joints[task.object.joint][1]] = task.object.start
    truth = object_model(task) if estimate is not None else None
    scene = MujocoScene(
        planner_mjmodel(task.suite.settings.env),
        arm_joints=ARM_JOINTS,
        ee_site=task.robot.ee_link,
        robot_root=ROBOT_ROOT,
        object_joint=task.object.joint,
        hand_bodies=HAND,
        qpos0=qpos,
        estimate=estimate,
        truth=truth,
        tool_offset=task.robot.tool_offset,
    )
    scene.robot.set_q(task.robot.home)
    return scene


def arm_limits_of(f: Facts) -> tuple[np.ndarray, np.ndarray]:
    return np.array([f.joints[j][2] for j in ARM_JOINTS]), np.array([f.joints[j][3] for j in ARM_JOINTS])


def arm_limits(task) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the arm joints in the suite's model."""
    return arm_limits_of(facts(task.suite.settings.env))


# --------------------------------------------------------------------------------------------
# The engine: the suite's env behind planboot's Engine protocol
# --------------------------------------------------------------------------------------------


class KitchenEngine:
    """The suite's env as a ``sim.engine.Engine``: one ``step`` is one step of the suite's env (its
    40 MuJoCo steps of 2 ms), so the task's physics_hz and control_hz are both the suite's 12.5 Hz."""

    def __init__(self, task, gui: bool = False):
        if gui:
            raise TaskError("gui: the kitchen suite's env is run headless here; render with `planboot render`")
        self.task = task
        f = facts(task.suite.settings.env)
        self.n_joints = len(ARM_JOINTS)
        self.env = make_suite_env(task.suite.settings, task.n_steps + 1)
        u = self.env.unwrapped
        self._robot_env = u.robot_env
        self._init = f.init_qpos.copy()
        self._arm_adr = np.array([f.joints[j][1] for j in ARM_JOINTS])
        self._obj_adr = f.joints[task.object.joint][1]
        self._obj_obs = OBS_ROBOT + self._obj_adr - 9  # the task joint in the suite's observation
        _, _, lo, hi = f.joints[task.object.joint]
        self._range = (lo, hi)
        self._action = np.zeros(9)
        self._reflex = task.suite.settings.gripper == "reflex"
        import mujoco  # optional: mujoco

        m = u.model
        self._data = u.data
        self._ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, task.robot.ee_link)
        self._grasp = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, task.object.grasp_link)
        self._tool = np.asarray(task.robot.tool_offset, dtype=float)
        self.closed_at: int | None = None  # the step at which the reflex closed the fingers
        self._obs = None
        self._done: list = []
        from planboot.sim.mujoco.render import Renderers  # optional: mujoco (imported by it)

        self._renderers = Renderers(u.model)
        self.reset()

    # -- the protocol --

    def place(self, task) -> None:
        """The kitchen's scene does not vary: its objects stand where the suite's env puts them."""
        raise TaskError(
            f"variation: task {task.name!r} is a kitchen task, whose scene does not vary; "
            "expected a planboot task (drawer, microwave, tball, or a task file of one)"
        )

    def reset(self, q_robot=None, q_object=None) -> None:
        init = self._init.copy()
        if q_robot is not None:
            init[self._arm_adr] = np.asarray(q_robot, dtype=float)
        init[self._obj_adr] = self.task.object.start if q_object is None else float(q_object)
        self._robot_env.init_qpos = init  # the suite's own reset puts it there
        obs, info = self.env.reset(seed=int(self.task.suite.settings.seed))
        self._obs = obs["observation"]
        self._done = list(info.get("episode_task_completions", []))
        self._action[:7] = 0.0
        self._action[7:] = GRIPPER[self.task.suite.settings.gripper]
        self._t = 0
        self.closed_at = None

    def command_velocity(self, qd) -> None:
        self._action[:7] = np.asarray(qd, dtype=float) / ACTION_SCALE

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            obs, _, _, _, info = self.env.step(self._action)
            self._obs = obs["observation"]
            self._done = list(info["episode_task_completions"])
            self._t += 1
            if self._reflex and self.closed_at is None and self._near_grasp():
                self._action[7:] = GRIPPER["closed"]
                self.closed_at = self._t

    def _near_grasp(self) -> bool:
        d = self._data
        tool = d.site_xpos[self._ee] + d.site_xmat[self._ee].reshape(3, 3) @ self._tool
        return float(np.linalg.norm(tool - d.site_xpos[self._grasp])) < GRASP_RADIUS

    def robot_q(self) -> np.ndarray:
        return self._obs[:7]

    def object_q(self) -> float:
        return float(self._obs[self._obj_obs])

    def success(self) -> bool:
        """The suite's own success: its bookkeeping has recorded the task complete this episode."""
        return self.task.suite.settings.task in self._done

    def object_left_rest(self):
        return None

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return arm_limits(self.task)

    def object_sane_range(self) -> tuple[float, float]:
        lo, hi = self._range
        span = hi - lo
        return lo - span, hi + span

    def object_escaped(self):
        return None

    def camera_image(
        self,
        width: int = 480,
        height: int = 360,
        target=None,
        distance: float = 2.2,
        yaw: float = -20.0,
        pitch: float = -30.0,
    ) -> np.ndarray:
        """An RGB image of the suite's scene, headless (``sim.mujoco.render`` on the env's model)."""
        target = [-0.3, 0.5, 2.1] if target is None else list(target)
        return self._renderers.image(self.env.unwrapped.data, width, height, target, distance, yaw, pitch)

    def close(self) -> None:
        self._renderers.close()
        with contextlib.suppress(Exception):
            self.env.close()


def make_engine(task, gui: bool = False) -> KitchenEngine:
    return KitchenEngine(task, gui=gui)


# --------------------------------------------------------------------------------------------
# The suite: its [suite] keys and its Suite (planboot.suites.base)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class KitchenSettings:
    """A kitchen task's ``[suite]`` keys (besides ``name = "kitchen"``): ``env`` is the suite's
    gymnasium id, ``task`` its name of the task (its ``tasks_to_complete`` entry). The object is a
    joint of the suite's model (``object.joint``) and its grasp point a site (``object.grasp_link``);
    the grasp frame is that site's frame turned by ``grasp_rpy`` (the approach is its +z unless
    ``object.approach`` says otherwise, and a ``"fixed"`` roll holds its x axis). ``gripper``: what the
    fingers do, ``"open"`` (held open, so a handle between them is hooked), ``"closed"`` or
    ``"reflex"`` (see the module docstring). ``seed`` seeds the suite env's reset (its observation
    noise), the same every episode."""

    env: str = ENV_ID
    task: str = ""
    grasp_rpy: tuple[float, ...] = (0.0, 0.0, 0.0)
    gripper: str = "open"
    seed: int = 0


class KitchenSuite(NoExpert):
    """FrankaKitchen-v1 (gymnasium-robotics) as a ``planboot.suites.base.Suite``."""

    name = "kitchen"
    settings = KitchenSettings
    draws_scenes = False

    def complete(self, data: dict) -> dict:
        return fill(data)

    def validate(self, task) -> None:
        validate_horizon(task)
        validate(task)

    def check_engine(self, task, engine: str) -> None:
        own_env_only(task, engine)

    def make_engine(self, task, *, gui: bool = False) -> KitchenEngine:
        return KitchenEngine(task, gui=gui)

    def planner_model(self, task, estimate=None):
        return planner_model(task, estimate)

    def object_model(self, task):
        return object_model(task)

    def arm_joints(self, task) -> tuple[list[str], np.ndarray, np.ndarray]:
        return list(ARM_JOINTS), *arm_limits(task)

    def success_criterion(self, task) -> str:
        s = task.suite.settings
        return f"suite: {s.env}'s own, {s.task!r} in info['episode_task_completions']"

    def source(self, task) -> str:
        s = task.suite.settings
        return f"{s.env}: {s.task!r}"

    def object_position(self, task) -> np.ndarray:
        """The grasp point at the start (the object is a joint of the suite's scene)."""
        return object_model(task).fk([task.object.start])[0][0]


__all__ = [
    "ENV_ID",
    "KitchenEngine",
    "bare_env",
    "KitchenSettings",
    "KitchenSuite",
    "fill",
    "validate",
    "object_model",
    "planner_model",
    "make_engine",
    "arm_limits",
    "facts",
]

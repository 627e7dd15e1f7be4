"""Meta-World v3 as planboot tasks: the suite's own env, model, scripted experts and success.

The env is Meta-World's own, made as its README makes it, ``gym.make("Meta-World/MT1",
env_name=suite.env, seed=suite.seed)``: the task's 50 variants (object and goal placements) drawn
from that seed. A fixed scene is variant ``suite.variant`` of them, pinned with the env's own
``set_task`` (its task sampling on reset switched off; a per-episode variant is the same call with
another of the suite's tasks). It is stepped as the suite steps it: its Sawyer, whose hand follows a
mocap body through a weld with the orientation held, 2.5 ms physics × 5 substeps (control at 80 Hz),
its finger actuators, its 500-step truncation. planboot wraps it to the paper's MDP
(``sim.env.PlanbootEnv`` over :class:`MetaWorldEngine`), a hand-commanded robot
(``[robot] action = "hand_velocity"``):

* state ``[x, y, z, g, q_O]``: the hand's position as the suite observes it (``obs[:3]``, the
  ``hand`` body), the gripper command ``g`` (-1 open, +1 closed; the last one sent), and the task
  joint's value read from the model by name (``object.joint``);
* action ``[vx, vy, vz, ġ]``: the hand velocity in m/s and the gripper command's rate in 1/s. The
  suite's normalised action is ``[v dt / 0.01, g]`` (its ``action_scale``: 1 is 1 cm per step, so
  the velocity limits are 0.8 m/s; the gripper command integrates its rate, within [-1, 1], and its
  limit of 20/s swings it fully in 0.1 s);
* reward: planboot's, ``-c (q_O* - q_O)² - w ‖a‖²``, computed by the env as for every task;
* success: the suite's own, ``info["success"]`` (its threshold per task), true at some step of the
  episode so far (as the suite's own evaluation counts it, which ends an episode at its first
  success): :meth:`MetaWorldEngine.success`.

The planner's model is a copy of the env's ``MjModel`` at the suite's start state
(``planning.hand_scene.HandScene``): the object joint's type, axis, frame and limits read from it by
name, the grasp a site's, body's or geom's frame (``object.grasp_link``, shifted by
``suite.grasp_offset``), the hand moved through the scene by MuJoCo's collision detection.

The suite's scripted policies (``metaworld.policies``) are the expert: :func:`record_expert` runs one
in the wrapped env on the same variant and records its episode as a demonstration
(``planning.demo.Demo``, a demo file for ``--init demo:FILE``: the same fit and search as a
planner's demo); :func:`expert_ceiling` is its own success on the suite's env stepped bare.

:class:`MetaWorldSuite` is all of it as a ``planboot.suites.base.Suite`` (``registry.SUITES
["metaworld"]``); a task's ``[suite]`` keys besides ``name`` are :class:`MetaWorldSettings`.

A task file for any single-joint articulated v3 task (``docs/metaworld.md``)::

    [suite]
    name = "metaworld"
    env = "drawer-close-v3"      # a v3 task name (metaworld.ALL_V3_ENVIRONMENTS)
    seed = 0                      # MT1's seed: the task's 50 variants
    variant = 0                   # which of them is the fixed scene
    grasp_offset = [0, -0.16, 0]  # the grasp point in the grasp element's frame (m)

    [object]
    joint = "goal_slidey"         # the object's joint, or the body of an unnamed one
    grasp_link = "drawer_link"    # a site, body or geom of the model
    start = -0.15                 # q_O (the joint's units); default the suite's start
    goal = 0.0
    approach = [0, 1, 0]          # a direction in the grasp frame

    [planning]
    gripper = "open"              # "open", "closed" or "grasp"
"""

from __future__ import annotations

import contextlib
import copy
import functools
import io
import warnings
from dataclasses import dataclass

import numpy as np

from planboot.errors import TaskError
from planboot.kinematics.object_model import ObjectModel, transform
from planboot.suites.base import own_env_only
from planboot.tasks.spec import validate_horizon

ENV_ID = "Meta-World/MT1"
ACTION_SCALE = 0.01  # m per step per unit of the suite's normalised hand action (its action_scale)
GRIPPER_RATE = 20.0  # 1/s: the gripper command's rate limit (a full swing in 0.1 s)
HAND_BODY = "hand"  # the body whose position the suite observes (obs[:3])
ROBOT_ROOT = "right_arm_base_link"
OPEN = -1.0  # the gripper command at the suite's reset
HAND_ACCELERATION = 5.0  # m/s²: the planner's retiming limit of the hand
GRIPPER_ACCELERATION = 400.0  # 1/s²
N_VARIANTS = 50  # MT1's variants per task
BOX_SLACK = 0.01  # m: the hand's box is the mocap's, moved by the hand's offset and widened by this


def _gym():
    """gymnasium with Meta-World's envs registered; MuJoCo's headless GL back end is chosen first
    (``planboot.sim.mujoco``), before Meta-World imports mujoco."""
    import gymnasium  # optional: the metaworld extra

    import planboot.sim.mujoco  # noqa: F401  optional: mujoco (imported with the headless GL back end)

    with contextlib.redirect_stdout(io.StringIO()):
        import metaworld  # noqa: F401  optional: the metaworld extra (registers Meta-World/MT1)
    return gymnasium


def _mujoco():
    """mujoco, imported after ``planboot.sim.mujoco`` has chosen the headless GL back end (``_gym``)."""
    _gym()
    import mujoco  # optional: mujoco

    return mujoco


def env_names() -> tuple[str, ...]:
    """The suite's v3 task names."""
    _gym()
    import metaworld  # optional: the metaworld extra

    return tuple(metaworld.ALL_V3_ENVIRONMENTS)


def make_suite_env(env: str, seed: int, variant: int, rand_vec=None):
    """The suite's env of task ``env`` as its README makes it, pinned to variant ``variant`` of the
    50 that MT1 draws from ``seed`` (its task sampling on reset switched off), or to that variant
    with its object placed by ``rand_vec`` instead (:func:`with_rand_vec`)."""
    gym = _gym()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium's passive checker on the suite's observation box
        e = gym.make(ENV_ID, env_name=env, seed=int(seed), disable_env_checker=True)
    tasks = e.get_wrapper_attr("tasks")
    e.get_wrapper_attr("toggle_sample_tasks_on_reset")(False)
    task = tasks[int(variant)]
    e.unwrapped.set_task(task if rand_vec is None else with_rand_vec(task, rand_vec))
    return e


def with_rand_vec(task, rand_vec):
    """The suite's task ``task`` (a ``metaworld.Task``) with its random vector replaced: the vector its
    env's ``reset`` places the scene by (for the single-joint articulated v3 tasks: the object's
    position, 3 values drawn uniformly in the env's ``_random_reset_space``). The task's other data
    (its observability) is kept."""
    import pickle

    data = pickle.loads(task.data)  # the suite's own Task data (pickled by metaworld itself)
    data["rand_vec"] = np.asarray(rand_vec, dtype=float)
    return type(task)(env_name=task.env_name, data=pickle.dumps(data))


@dataclass(frozen=True)
class Facts:
    """What the loaded suite model says at a variant's start state (read once per process)."""

    qpos0: np.ndarray
    rand_vec: np.ndarray  # the variant's random vector: where the suite's reset placed the object
    reset_space: tuple[np.ndarray, np.ndarray]  # (low, high) of the env's randomisation of rand_vec
    hand0: np.ndarray  # (3,) the hand's position (obs[:3]) after the suite's reset
    mocap_offset: np.ndarray  # (3,) the mocap's position less the hand's, after reset
    tcp_offset: np.ndarray  # (3,) the suite's tool point (between the finger pads) less the hand's
    box: tuple[np.ndarray, np.ndarray]  # the hand's box (the mocap's, moved by the offset)
    control_hz: float
    max_path_length: int
    joints: dict  # joint name (or "body NAME" for an unnamed one) -> (kind, qpos address, lower, upper, body id)
    body_joints: dict  # body name -> the names (keys of joints) of its joints
    sites: dict  # name -> id
    bodies: dict
    geoms: dict


@functools.lru_cache(maxsize=64)
def _loaded(env: str, seed: int, variant: int, rand_vec: tuple | None = None):
    """(``Facts``, a copy of the suite env's ``MjModel``) of a variant (its object placed by
    ``rand_vec``, if given), from one env made and closed here."""
    mujoco = _mujoco()

    e = make_suite_env(env, seed, variant, rand_vec)
    try:
        obs, _ = e.reset()
        u = e.unwrapped
        m, d = u.model, u.data
        kinds = {int(mujoco.mjtJoint.mjJNT_HINGE): "revolute", int(mujoco.mjtJoint.mjJNT_SLIDE): "prismatic"}
        joints, body_joints = {}, {}
        for j in range(m.njnt):
            body = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.jnt_bodyid[j])) or ""
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"body {body}"
            joints[name] = (
                kinds.get(int(m.jnt_type[j]), "other"),
                int(m.jnt_qposadr[j]),
                float(m.jnt_range[j][0]),
                float(m.jnt_range[j][1]),
                int(m.jnt_bodyid[j]),
            )
            body_joints.setdefault(body, []).append(name)

        def names(kind, n):
            return {mujoco.mj_id2name(m, kind, i): i for i in range(n) if mujoco.mj_id2name(m, kind, i)}

        hand0 = np.array(obs[:3], dtype=float)
        offset = np.array(d.mocap_pos[0], dtype=float) - hand0
        lo = np.asarray(u.mocap_low, dtype=float) - offset - BOX_SLACK
        hi = np.asarray(u.mocap_high, dtype=float) - offset + BOX_SLACK
        space = u._random_reset_space
        return Facts(
            qpos0=np.array(d.qpos, dtype=float),
            rand_vec=np.array(u._last_rand_vec, dtype=float),
            reset_space=(np.array(space.low, dtype=float), np.array(space.high, dtype=float)),
            hand0=hand0,
            mocap_offset=offset,
            tcp_offset=np.array(u.tcp_center, dtype=float) - hand0,
            box=(lo, hi),
            control_hz=1.0 / float(u.dt),
            max_path_length=int(u.max_path_length),
            joints=joints,
            body_joints=body_joints,
            sites=names(mujoco.mjtObj.mjOBJ_SITE, m.nsite),
            bodies=names(mujoco.mjtObj.mjOBJ_BODY, m.nbody),
            geoms=names(mujoco.mjtObj.mjOBJ_GEOM, m.ngeom),
        ), copy.deepcopy(m)
    finally:
        e.close()


def facts_of(settings) -> Facts:
    """The facts of the settings' variant as the suite places it."""
    return _loaded(settings.env, int(settings.seed), int(settings.variant))[0]


def scene_rand_vec(task) -> tuple | None:
    """The random vector of the task's scene: its object's position (``object.base_position``, which
    ``fill`` sets to the variant's and ``tasks.variation.task_at`` moves), or None where that is the
    variant's own."""
    s = task.suite.settings
    rv = tuple(float(x) for x in task.object.base_position)
    return None if np.array_equal(rv, facts_of(s).rand_vec) else rv


def scene_facts(task) -> Facts:
    """The facts of the task's scene (:func:`scene_rand_vec`)."""
    s = task.suite.settings
    return _loaded(s.env, int(s.seed), int(s.variant), scene_rand_vec(task))[0]


def planner_mjmodel(task):
    """A fresh copy of the suite's model in the task's scene, the planner's own (never the env's)."""
    s = task.suite.settings
    return copy.deepcopy(_loaded(s.env, int(s.seed), int(s.variant), scene_rand_vec(task))[1])


def object_joint(f: Facts, name: str) -> str | None:
    """The key in ``f.joints`` of ``object.joint``: a joint's name, or a body's with one joint (an
    unnamed joint, e.g. handle-pull's slide on ``handle_link``)."""
    if name in f.joints:
        return name
    js = f.body_joints.get(name, [])
    return js[0] if len(js) == 1 else None


def grasp_element(f: Facts, name: str) -> tuple[str, int] | None:
    """``object.grasp_link`` as ("site" | "body" | "geom", id): a site first, then a body, then a geom."""
    for kind, table in (("site", f.sites), ("body", f.bodies), ("geom", f.geoms)):
        if name in table:
            return kind, table[name]
    return None


# --------------------------------------------------------------------------------------------
# The task file
# --------------------------------------------------------------------------------------------

_NOT_HERE = {
    "robot": ("urdf", "tool", "tool_parent", "tool_xyz", "tool_rpy", "base_position", "base_rpy"),
    "object": ("urdf", "kind", "axis", "base_position", "base_rpy"),  # base_position: the suite's (fill)
    "sim": ("physics_hz", "control_hz"),
}


def _table(data: dict, key: str) -> dict:
    t = data.get(key, {})
    if not isinstance(t, dict):
        raise TaskError(f"{key}: got {t!r}; expected a table")
    return dict(t)


def _settings_of(suite: dict) -> MetaWorldSettings:
    """The [suite] keys ``fill`` needs before the table is read (env, seed, variant), checked."""
    env = suite.get("env", "")
    names = env_names()
    if not isinstance(env, str) or env not in names:
        raise TaskError(f"suite.env: got {env!r}; expected a Meta-World v3 task name: {', '.join(names)}")
    for key, top, what in (
        ("seed", 2**32, "a whole number in [0, 2**32 - 1] (numpy's legacy seeding, which MT1 uses)"),
        ("variant", N_VARIANTS, f"a whole number in [0, {N_VARIANTS - 1}] (MT1's variants)"),
    ):
        v = suite.get(key, 0)
        if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v < top:
            raise TaskError(f"suite.{key}: got {v!r}; expected {what}")
    return MetaWorldSettings(env=env, seed=suite.get("seed", 0), variant=suite.get("variant", 0))


def fill(data: dict) -> dict:
    """A Meta-World task file's tables, with what the suite decides filled in: the robot (the
    suite's hand: its start, 0.8 m/s and 20/s velocity limits, its tool point), the rates (the
    suite's 80 Hz), the engine, the object's start (the suite's). Keys that name what the suite owns
    are errors."""
    data = dict(data)
    suite = _table(data, "suite")
    s = _settings_of(suite)
    f = facts_of(s)
    for table, keys in _NOT_HERE.items():
        t = _table(data, table)
        for k in keys:
            if k in t:
                what = "rates are" if table == "sim" else "scene and robot are"
                raise TaskError(f"{table}.{k}: a Meta-World task's {what} the suite's ({s.env}); leave it out")
    if "fixtures" in data:
        raise TaskError(f"fixtures: a Meta-World task's scene is the suite's ({s.env}); leave it out")
    sim = _table(data, "sim")
    if sim.get("engine", "mujoco") != "mujoco":
        raise TaskError(
            f"sim.engine: got {sim['engine']!r}; a Meta-World task runs on the suite's own MuJoCo env "
            "(expected 'mujoco' or nothing)"
        )
    sim.update(engine="mujoco", physics_hz=f.control_hz, control_hz=f.control_hz)
    robot = _table(data, "robot")
    robot.update(urdf="", base_position=[0.0, 0.0, 0.0])
    robot.setdefault("action", "hand_velocity")
    robot.setdefault("ee_link", HAND_BODY)
    robot.setdefault("tool_offset", [round(float(v), 4) for v in f.tcp_offset])
    robot.setdefault("home", [*map(float, f.hand0), OPEN])
    v = ACTION_SCALE * f.control_hz
    robot.setdefault("velocity_limits", [v, v, v, GRIPPER_RATE])
    robot.setdefault("acceleration_limits", [HAND_ACCELERATION] * 3 + [GRIPPER_ACCELERATION])
    robot.setdefault("effort_limits", [1.0] * 4)  # unused: the hand is moved through the weld, not by motors
    obj = _table(data, "object")
    obj.setdefault("grasp_point", "origin")
    key = object_joint(f, obj["joint"]) if isinstance(obj.get("joint"), str) else None
    if key is not None and "start" not in obj:
        obj["start"] = float(f.qpos0[f.joints[key][1]])
    obj["base_position"] = [float(v) for v in f.rand_vec]  # where the suite put the object (the scene's context)
    data.update(suite=suite, sim=sim, robot=robot, object=obj)
    if "variation" in data:
        data["variation"] = _suite_variation(_table(data, "variation"), s, f)
    return data


def _suite_variation(var: dict, s: MetaWorldSettings, f: Facts) -> dict:
    """``[variation]`` of a Meta-World task: ``suite = true`` (a fresh scene of the suite's own
    randomisation per episode) becomes the ranges of that randomisation, as offsets of the object's
    position from the variant's (``object_position``; the env draws its random vector uniformly in
    its ``_random_reset_space``); planboot's own ranges are refused (the scene is the suite's)."""
    own = [k for k in ("object_position", "object_yaw", "robot_home", "object_start") if k in var]
    if own:
        raise TaskError(
            f"variation.{own[0]}: a Meta-World task's scenes are the suite's own randomisation ({s.env}); "
            "expected suite = true (with curve_contexts, final_contexts) instead"
        )
    if var.get("suite") is not True:
        return var
    lo, hi = f.reset_space
    if len(f.rand_vec) != 3:
        raise TaskError(
            f"variation.suite: {s.env}'s randomisation draws {len(f.rand_vec)} values (its object's position and "
            "more); expected a task whose random vector is its object's position (3 values)"
        )
    var["object_position"] = [[float(a - r), float(b - r)] for a, b, r in zip(lo, hi, f.rand_vec)]
    return var


def validate(spec) -> None:
    """The suite's checks of a loaded task (after ``fill``)."""
    s, o, r = spec.suite.settings, spec.object, spec.robot
    f = facts_of(s)
    if r.action != "hand_velocity":
        raise TaskError(
            f"robot.action: got {r.action!r}; Meta-World's Sawyer is commanded by its hand, expected 'hand_velocity'"
        )
    key = object_joint(f, o.joint)
    if key is None:
        movable = [n for n, (k, *_) in f.joints.items() if k != "other" and not n.startswith(("right_", "r_", "l_"))]
        raise TaskError(
            f"object.joint: got {o.joint!r}; expected a joint of {s.env} (or the body of an unnamed one): "
            f"{', '.join(movable)}"
        )
    kind = f.joints[key][0]
    if s.joint_range and (len(s.joint_range) != 2 or not s.joint_range[0] < s.joint_range[1]):
        raise TaskError(f"suite.joint_range: got {list(s.joint_range)!r}; expected [lower, upper] with lower < upper")
    lo, hi = joint_range(spec)
    if kind not in ("revolute", "prismatic") or key.startswith(("right_", "r_", "l_")):
        raise TaskError(f"object.joint: {o.joint!r} is not a revolute or prismatic joint of the scene")
    if grasp_element(f, o.grasp_link) is None:
        raise TaskError(
            f"object.grasp_link: got {o.grasp_link!r}; expected a site, body or geom of {s.env} "
            f"(sites: {', '.join(f.sites)})"
        )
    if o.grasp_point != "origin":
        raise TaskError(
            f"object.grasp_point: got {o.grasp_point!r}; a Meta-World grasp is a frame's origin, expected 'origin'"
        )
    for k in ("start", "goal"):
        v = getattr(o, k)
        if not lo - 1e-9 <= v <= hi + 1e-9:
            raise TaskError(f"object.{k}: got {v!r}; expected a value within the joint limits [{lo}, {hi}]")
    if o.start == o.goal:
        raise TaskError(f"object.goal: got {o.goal!r}, equal to object.start; expected a different configuration")
    if isinstance(o.approach, str) or len(o.approach) != 3:
        raise TaskError(
            f"object.approach: got {o.approach!r}; a hand-commanded robot takes a direction [x, y, z] in the "
            "grasp frame (its +z if left out), not 'auto'"
        )
    for k in ("home", "velocity_limits", "acceleration_limits", "effort_limits"):
        if len(getattr(r, k)) != 4:
            raise TaskError(f"robot.{k}: got {len(getattr(r, k))} values; expected 4 (the hand's x, y, z, the gripper)")
    lower, upper = hand_limits(f)
    for name, q, a, b in zip(("x", "y", "z", "gripper"), r.home, lower, upper):
        if not a - 1e-9 <= q <= b + 1e-9:
            raise TaskError(f"robot.home: {name} = {q!r} is outside the hand's limits [{a:.4g}, {b:.4g}]")
    if spec.n_steps > f.max_path_length:
        raise TaskError(
            f"horizon: got {spec.horizon!r} s, {spec.n_steps} steps; the suite truncates at {f.max_path_length} "
            f"(expected at most {f.max_path_length / f.control_hz:g} s)"
        )


def hand_limits(f: Facts) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) of the hand's configuration [x, y, z, g]: its box and the gripper's [-1, 1]."""
    return np.r_[f.box[0], -1.0], np.r_[f.box[1], 1.0]


# --------------------------------------------------------------------------------------------
# The planner's side: the object's kinematic estimate and the hand's scene
# --------------------------------------------------------------------------------------------


def _frame(kind: str, i: int, d) -> np.ndarray:
    T = np.eye(4)
    if kind == "site":
        T[:3, :3], T[:3, 3] = d.site_xmat[i].reshape(3, 3), d.site_xpos[i]
    elif kind == "body":
        T[:3, :3], T[:3, 3] = d.xmat[i].reshape(3, 3), d.xpos[i]
    else:
        T[:3, :3], T[:3, 3] = d.geom_xmat[i].reshape(3, 3), d.geom_xpos[i]
    return T


def object_model(task) -> ObjectModel:
    """The task joint's kinematics as the loaded model gives them at the variant's start state: its
    type, axis and frame in the world, its limits, and the grasp frame (``object.grasp_link``'s
    frame, its origin moved by ``suite.grasp_offset`` in it) in the joint's moving frame."""
    mujoco = _mujoco()

    s = task.suite.settings
    f = scene_facts(task)
    m = planner_mjmodel(task)
    d = mujoco.MjData(m)
    d.qpos[:] = f.qpos0
    key = object_joint(f, task.object.joint)
    kind, adr, _, _, body = f.joints[key]
    lo, hi = joint_range(task)
    d.qpos[adr] = 0.0  # the joint's zero: ObjectModel's motion M(q) is about it
    mujoco.mj_kinematics(m, d)
    j = next(i for i in range(m.njnt) if int(m.jnt_qposadr[i]) == adr)
    T_joint = _frame("body", body, d) @ transform(m.jnt_pos[j])
    T_grasp = np.linalg.inv(T_joint) @ _frame(*grasp_element(f, task.object.grasp_link), d) @ transform(s.grasp_offset)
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
    """The planner's model of the scene (``planning.hand_scene.HandScene``): the hand at its start,
    the object at its start, placed where ``estimate`` believes it."""
    f = scene_facts(task)  # first: it imports mujoco after planboot.sim.mujoco has chosen the GL back end
    from planboot.planning.hand_scene import HandScene  # optional: mujoco (imported by it)

    m = planner_mjmodel(task)
    kind, adr, _, _, body = f.joints[object_joint(f, task.object.joint)]
    qpos = f.qpos0.copy()
    qpos[adr] = task.object.start
    lower, upper = hand_limits(f)
    return HandScene(
        m,
        qpos0=qpos,
        hand_body=f.bodies[HAND_BODY],
        hand_position=f.hand0,
        robot_root=f.bodies[ROBOT_ROOT],
        object_qadr=adr,
        object_body=body,
        lower=lower,
        upper=upper,
        tool_offset=task.robot.tool_offset,
        estimate=estimate,
        truth=object_model(task) if estimate is not None else None,
    )


# --------------------------------------------------------------------------------------------
# The engine: the suite's env behind planboot's Engine protocol
# --------------------------------------------------------------------------------------------


class MetaWorldEngine:
    """The suite's env as a ``sim.engine.Engine`` of a hand-commanded robot: one ``step`` is one
    step of the suite's env (5 MuJoCo steps of 2.5 ms), so physics_hz and control_hz are both its
    80 Hz. Its "joints" are the hand's x, y, z and the gripper command (the module docstring)."""

    def __init__(self, task, gui: bool = False):
        if gui:
            raise TaskError("gui: the Meta-World suite's env is run headless here; render with `planboot render`")
        mujoco = _mujoco()

        self.task = task
        s = task.suite.settings
        self._f = f = facts_of(s)
        self.n_joints = 4
        self.env = make_suite_env(s.env, s.seed, s.variant)
        u = self.u = self.env.unwrapped
        self.dt = float(u.dt)  # s: one control step, the suite's
        self._obj_adr = f.joints[object_joint(f, task.object.joint)][1]
        self._range = joint_range(task)
        self._action = np.zeros(4)
        self._g = OPEN
        self._rate = 0.0  # 1/s: the gripper command's rate, held until the next command
        self._hand_init = np.array(u.hand_init_pos, dtype=float)
        self._home = np.asarray(task.robot.home, dtype=float)
        self._mj = mujoco
        from planboot.sim.mujoco.render import Renderers  # optional: mujoco (imported by it)

        self._renderers = Renderers(u.model)
        if scene_rand_vec(task) is not None:
            self.place(task)
        self.reset()

    # -- the protocol --
    def reset(self, q_robot=None, q_object=None) -> None:
        u = self.u
        q = self._home if q_robot is None else np.asarray(q_robot, dtype=float)
        moved = not np.array_equal(q[:3], self._f.hand0)
        u.hand_init_pos = (q[:3] + self._f.mocap_offset) if moved else self._hand_init
        try:
            obs, _ = self.env.reset()
        finally:
            u.hand_init_pos = self._hand_init
        if q_object is not None and float(q_object) != float(u.data.qpos[self._obj_adr]):
            u.data.qpos[self._obj_adr] = float(q_object)
            self._mj.mj_forward(u.model, u.data)
        self.obs = obs
        self._g = float(np.clip(q[3], -1.0, 1.0))
        self._action[:] = 0.0
        self._action[3] = self._g
        self._success = False
        self._t = 0

    def command_velocity(self, qd) -> None:
        qd = np.asarray(qd, dtype=float)
        self._action[:3] = qd[:3] * (self.dt / ACTION_SCALE)
        self._rate = float(qd[3])

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            self._g = min(max(self._g + self._rate * self.dt, -1.0), 1.0)
            self._action[3] = self._g
            self.obs, _, _, _, info = self.env.step(self._action)
            self._success = self._success or bool(info["success"])
            self._t += 1

    @property
    def gripper(self) -> float:
        """The gripper command now (-1 open, +1 closed)."""
        return self._g

    def robot_q(self) -> np.ndarray:
        return np.r_[self.obs[:3], self._g]

    def object_q(self) -> float:
        return float(self.u.data.qpos[self._obj_adr])

    def success(self) -> bool:
        """The suite's own success: ``info["success"]`` at some step of the episode so far."""
        return self._success

    def object_left_rest(self):
        return None

    def joint_limits(self) -> tuple[np.ndarray, np.ndarray]:
        return hand_limits(self._f)

    def place(self, task) -> None:
        """Put the object where ``task``'s scene has it (``[variation] suite = true``: a scene of the
        suite's own randomisation), as the suite does: its variant's task with the object's position
        as the random vector (``set_task``), which the next ``reset`` places the scene by."""
        s = task.suite.settings
        tasks = self.env.get_wrapper_attr("tasks")
        self.u.set_task(with_rand_vec(tasks[int(s.variant)], task.object.base_position))

    def object_sane_range(self) -> tuple[float, float]:
        lo, hi = self._range
        span = hi - lo
        return lo - span, hi + span

    def object_escaped(self):
        return None

    def camera_image(self, width=480, height=360, target=None, distance=1.2, yaw=-30.0, pitch=-30.0) -> np.ndarray:
        """An RGB image of the suite's scene, headless (``sim.mujoco.render`` on the env's model)."""
        target = [0.0, 0.7, 0.2] if target is None else list(target)
        return self._renderers.image(self.u.data, width, height, target, distance, yaw, pitch)

    def close(self) -> None:
        self._renderers.close()
        with contextlib.suppress(Exception):
            self.env.close()


# --------------------------------------------------------------------------------------------
# The expert: the suite's scripted policy
# --------------------------------------------------------------------------------------------


def scripted_policy(env: str):
    """The suite's scripted policy of task ``env`` (``metaworld.policies.ENV_POLICY_MAP``)."""
    _gym()
    from metaworld.policies import ENV_POLICY_MAP  # optional: the metaworld extra

    if env not in ENV_POLICY_MAP:
        raise TaskError(f"suite.env: {env!r} has no scripted policy in metaworld.policies")
    return ENV_POLICY_MAP[env]()


def expert_action(engine: MetaWorldEngine, a) -> np.ndarray:
    """The suite's normalised action ``a`` as the hand robot's: the hand velocity (m/s) its first
    three move the hand at, and the rate that takes the gripper command to its fourth in one step
    (within the rate limit)."""
    a = np.clip(np.asarray(a, dtype=float), -1.0, 1.0)
    dt = engine.dt
    rate = np.clip((a[3] - engine.gripper) / dt, -GRIPPER_RATE, GRIPPER_RATE)
    return np.r_[a[:3] * (ACTION_SCALE / dt), rate]


def record_expert(task):
    """The suite's scripted policy's episode on the task's variant, in the wrapped env (the env the
    learners use), recorded as a ``planning.demo.Demo``: the hand configuration after reset and
    after each step, the velocities sent, q_O; its report says the episode's success and its return.
    Executed with the tracking controller (``experiments.rollouts.demo_transitions``) it replays this
    episode exactly: every desired position is the one observed."""
    from planboot.planning.demo import Demo
    from planboot.sim.env import PlanbootEnv

    policy = scripted_policy(task.suite.settings.env)
    env = PlanbootEnv(task, engine=make_engine)
    with contextlib.closing(env), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the scripted policies' "Constant(s) may be too high" (they clip)
        obs, _ = env.reset()
        q, qd, qo, rewards = [obs[:4].copy()], [], [float(obs[4])], []
        success = False
        for _ in range(env.max_steps):
            a = expert_action(env.engine, policy.get_action(env.engine.obs))
            obs, r, terminated, _, info = env.step(a)
            q.append(obs[:4].copy())
            qd.append(np.asarray(info["action"], dtype=float))
            qo.append(float(obs[4]))
            rewards.append(float(r))
            success = bool(info["success"])
            if terminated:
                break
        qd.append(np.zeros(4))
        t = np.arange(len(q)) * env.dt
        report = {
            "source": f"metaworld.policies: {type(policy).__name__} on {task.suite.settings.env} "
            f"variant {task.suite.settings.variant} (seed {task.suite.settings.seed})",
            "success": success,
            "return": float(np.sum(rewards)),
            "recorded": True,
        }
        return Demo(t, np.array(q), np.array(qd), np.array(qo), np.array([]), report)


def expert_ceiling(task) -> dict:
    """The scripted policy on the suite's env stepped bare (its own actions, no planboot in between),
    for the task's horizon: its success (``info["success"]`` at some step) and the first step of it."""
    s = task.suite.settings
    policy = scripted_policy(s.env)
    e = make_suite_env(s.env, s.seed, s.variant, scene_rand_vec(task))
    with contextlib.closing(e), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the scripted policies' "Constant(s) may be too high" (they clip)
        obs, _ = e.reset()
        first = None
        for i in range(task.n_steps):
            obs, _, _, _, info = e.step(policy.get_action(obs))
            if info["success"] and first is None:
                first = i
        return {"success": first is not None, "first_success_step": first, "steps": task.n_steps}


def make_engine(task, gui: bool = False) -> MetaWorldEngine:
    return MetaWorldEngine(task, gui=gui)


def bare_env(task):
    """The suite's env of ``task`` as the suite makes it (``planboot bench``'s reference)."""
    s = task.suite.settings
    return make_suite_env(s.env, s.seed, s.variant)


# --------------------------------------------------------------------------------------------
# The suite: its [suite] keys and its Suite (planboot.suites.base)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MetaWorldSettings:
    """A Meta-World task's ``[suite]`` keys (besides ``name = "metaworld"``): ``env`` the v3 task
    name (``"drawer-open-v3"``); ``seed`` MT1's seed, from which the suite draws the task's 50
    variants; ``variant`` which of them is the fixed scene (0-49); ``grasp_offset`` the grasp point
    in ``object.grasp_link``'s frame (m)."""

    env: str = ""
    seed: int = 0
    variant: int = 0
    grasp_offset: tuple[float, ...] = (0.0, 0.0, 0.0)
    joint_range: tuple[float, ...] = ()


def joint_range(task) -> tuple[float, float]:
    """The object joint's (lower, upper) as the planner believes them: ``suite.joint_range``, else
    the model's range. The model's limits are soft (MuJoCo's constraint, solref 0.02 s): pushed,
    Meta-World's objects go beyond them, and some tasks' success lies there (drawer-open's target
    is 3 cm past its range)."""
    s = task.suite.settings
    if s.joint_range:
        return float(s.joint_range[0]), float(s.joint_range[1])
    f = facts_of(s)
    return f.joints[object_joint(f, task.object.joint)][2:4]


class MetaWorldSuite:
    """Meta-World v3 as a ``planboot.suites.base.Suite``."""

    name = "metaworld"
    settings = MetaWorldSettings
    draws_scenes = True  # [variation] suite = true: the env's own randomisation of the object's position

    def complete(self, data: dict) -> dict:
        return fill(data)

    def validate(self, task) -> None:
        if len(task.suite.settings.grasp_offset) != 3:
            raise TaskError(f"suite.grasp_offset: got {list(task.suite.settings.grasp_offset)!r}; expected 3 numbers")
        validate_horizon(task)
        validate(task)

    def check_engine(self, task, engine: str) -> None:
        own_env_only(task, engine)

    def make_engine(self, task, *, gui: bool = False) -> MetaWorldEngine:
        return MetaWorldEngine(task, gui=gui)

    def planner_model(self, task, estimate=None):
        return planner_model(task, estimate)

    def object_model(self, task):
        return object_model(task)

    def arm_joints(self, task) -> tuple[list[str], np.ndarray, np.ndarray]:
        f = facts_of(task.suite.settings)  # first: mujoco imported after planboot.sim.mujoco
        from planboot.planning.hand_scene import HAND_JOINTS  # optional: mujoco (imported by it)

        return list(HAND_JOINTS), *hand_limits(f)

    def success_criterion(self, task) -> str:
        return f"suite: Meta-World's own, info['success'] of {task.suite.settings.env} at some step of the episode"

    def source(self, task) -> str:
        s = task.suite.settings
        return f"Meta-World {s.env} (MT1 seed {s.seed}, variant {s.variant})"

    def object_position(self, task) -> np.ndarray:
        return object_model(task).fk([task.object.start])[0][0]

    def expert_source(self, task) -> str:
        s = task.suite.settings
        return f"metaworld.policies: {type(scripted_policy(s.env)).__name__}"

    def expert_demo(self, task):
        """:func:`record_expert` in the task's scene, with the scripted policy's own success on the
        suite's env stepped bare there (:func:`expert_ceiling`) as ``report["ceiling"]``."""
        demo = record_expert(task)
        demo.report["ceiling"] = expert_ceiling(task)
        return demo


__all__ = [
    "MetaWorldEngine",
    "MetaWorldSettings",
    "MetaWorldSuite",
    "bare_env",
    "expert_ceiling",
    "fill",
    "make_engine",
    "object_model",
    "planner_model",
    "record_expert",
    "validate",
]

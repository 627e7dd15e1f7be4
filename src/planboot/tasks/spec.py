"""Task specifications: plain data loaded from TOML task files, validated at load time.

A task file describes the robot, the articulated object, the object's start and goal configuration,
the reward constants, the simulation rates and the budgets of planning and learning. The three tasks
of the paper are task files shipped with the package (``planboot/tasks/*.toml``); a user's own task
is a TOML file with the same schema, given by path.

Every table maps onto a frozen dataclass. The task's own tables are below (the robot, the object,
the fixtures, the search's budgets); each subsystem owns the dataclass of its table and its checks,
and this module only assembles them: ``[sim]`` and ``[reward]`` are ``planboot.sim.settings``'s,
``[planning]``, ``[demos]`` and ``[noise]`` ``planboot.planning.settings``'s, ``[dmp]`` and ``[mlp]``
``planboot.policies.settings``'s, ``[npg]`` and ``[pi2cma]`` ``planboot.search.settings``'s,
``[safety]`` ``planboot.robot.settings``'s. A field declares its simple checks in its metadata
(:data:`FIELD_CHECKS`); a table's ``check(prefix)`` method does the rest.

Unknown keys, wrong types, non-finite numbers and missing files are errors
(:class:`planboot.errors.TaskError`) naming the key; nothing is ignored. Lengths are metres, angles
radians, times seconds. Paths are absolute, relative to the task file, or relative to
``pybullet_data``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import math
import sys
import types
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from types import MappingProxyType
from typing import Any, get_args, get_origin, get_type_hints

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from planboot import registry
from planboot.errors import TaskError
from planboot.kinematics.urdf import Urdf, UrdfError, compose_tool, parse_urdf
from planboot.planning.settings import DemoSpec, NoiseSpec, PlanningSpec
from planboot.policies.settings import DMPSpec, MLPSpec
from planboot.registry import ENGINES, POLICIES, SEARCHES, load_plugins, plugin_tables, reserve_tables
from planboot.robot.settings import SafetySpec
from planboot.search.settings import NPGSpec, PI2CMASpec
from planboot.sim.settings import BulletSimSpec, MujocoSimSpec, RewardSpec, SimSpec
from planboot.tasks.variation import VariationSpec

__all__ = [  # the settings dataclasses are read from here too, wherever they live
    "TASK_DIR",
    "FIELD_CHECKS",
    "TaskSpec",
    "RobotSpec",
    "ObjectSpec",
    "FixtureSpec",
    "SearchSpec",
    "SuiteSpec",
    "RewardSpec",
    "SimSpec",
    "BulletSimSpec",
    "MujocoSimSpec",
    "PlanningSpec",
    "DemoSpec",
    "NoiseSpec",
    "DMPSpec",
    "MLPSpec",
    "NPGSpec",
    "PI2CMASpec",
    "SafetySpec",
    "VariationSpec",
    "load_task",
    "task_from_mapping",
    "task_from_dict",
    "validate_task",
    "with_robot_defaults",
    "with_engine",
    "builtin_tasks",
    "upgrade_task_dict",
    "choices",
    "AT_MOST",
    "apply_overrides",
    "parse_override",
    "override_texts",
    "blamed_on_overrides",
]

log = logging.getLogger("planboot")

TASK_DIR = Path(__file__).resolve().parent

# What a settings field may declare in its ``metadata`` (``dataclasses.field(metadata={...})``),
# checked as its table is read (``_build``, each error one line naming the dotted key) and stated in
# the task-file reference (``planboot._docs``). The settings modules write these keys as plain
# strings (they import nothing of this module); tests/tasks checks that no other key is used.
FIELD_CHECKS = {
    "positive": "a number > 0",
    "non_negative": "a number >= 0",
    "at_most": "a number <= N (counts: a typo with extra digits is caught at load time, not after hours "
    "of planning or rollouts)",
    "length": "a list of exactly N numbers",
    "one_of": "one of these names (a mapping: name -> what it means, said in the message)",
}
_XYZ = {"length": 3}
# object.kind -> the object's virtual joint (ObjectSpec)
OBJECT_KINDS = ("articulated", "free")
# object.grasp_point -> where the grasp point is (planning.grasp)
GRASP_POINTS = MappingProxyType(
    {
        "surface": "on the grasp link's collision geometry, per approach (its origin when it has none)",
        "origin": "the grasp link's origin, whatever the approach",
    }
)
# object.grasp_roll -> how the tool may turn about the approach axis (planning.robot_path)
GRASP_ROLLS = MappingProxyType(
    {"free": "the roll about the approach axis is left to the arm", "fixed": "the grasp frame's x axis is held"}
)
# robot.action -> what the robot is commanded by (the env's action, the planner's robot path stage)
ROBOT_ACTIONS = MappingProxyType(
    {
        "joint_velocity": "arm joint velocities (a URDF arm, the kitchen's Franka)",
        "hand_velocity": "the hand's velocity in m/s and a gripper command (a Cartesian hand: Meta-World's Sawyer)",
    }
)


@dataclass(frozen=True)
class RobotSpec:
    """The arm: a fixed-base serial-arm URDF.

    ``tool_offset`` is the tool point (e.g. the flange face) in the ``ee_link`` frame; grasp poses
    are reached with that point. ``velocity_limits`` bound the commanded joint velocities (the env
    clips actions to them) and, scaled by ``planning.velocity_scale``, the retimed demo.
    ``effort_limits`` (N·m, or N for a prismatic joint) are the largest torques the simulated
    velocity motors may apply, one per arm joint; they default to the URDF's ``<limit effort>``
    (pybullet_data's KUKA says 300 N·m on every joint, far above the real iiwa 7 R800's 176, 176,
    110, 110, 110, 40, 40 N·m, which the built-in tasks set).

    ``tool`` (optional) is the URDF of a rigid tool (a bat, a paddle, a hook) fixed to the arm's
    ``tool_parent`` link at ``tool_xyz`` / ``tool_rpy`` in that link's frame. The tool becomes part of
    the robot: the simulator, the planner's scene and its kinematic model all load the arm and tool
    composed into one URDF (``planboot.kinematics.urdf.compose_tool``), and ``ee_link`` may be a link
    of the tool (e.g. the bat's striking face).
    """

    urdf: str = "kuka_iiwa/model.urdf"
    ee_link: str = "lbr_iiwa_link_7"
    base_position: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    base_rpy: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    tool_offset: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    tool: str = ""
    tool_parent: str = ""
    tool_xyz: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    tool_rpy: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    home: tuple[float, ...] = ()
    velocity_limits: tuple[float, ...] = ()
    acceleration_limits: tuple[float, ...] = ()
    effort_limits: tuple[float, ...] = ()
    action: str = field(default="joint_velocity", metadata={"one_of": ROBOT_ACTIONS})

    def check(self, prefix: str, urdf: Urdf) -> None:
        """The arm against ``urdf``, its URDF as loaded (with the tool composed in, if any): the
        end-effector link, a chain of 6 or 7 movable joints, one value per arm joint in each given
        list (positive limits, ``home`` within the joints' limits), and limits the URDF gives for
        the lists left out. A URDF arm is commanded by its joints (``action = "joint_velocity"``)."""
        if self.action != "joint_velocity":
            raise TaskError(
                f"{prefix}.action: got {self.action!r}; a URDF arm ({self.urdf}) is commanded by its joints, "
                "expected 'joint_velocity' (a hand-commanded robot is a suite's: metaworld)"
            )
        if self.ee_link not in urdf.links:
            raise TaskError(
                f"{prefix}.ee_link: got {self.ee_link!r}; expected a link of {self.urdf}: {', '.join(urdf.links)}"
            )
        arm = urdf.chain_joints(self.ee_link, movable_only=True)
        if not 6 <= len(arm) <= 7:
            raise TaskError(
                f"{prefix}.ee_link: got {self.ee_link!r} with {len(arm)} movable joints on its chain; expected 6 or 7"
            )
        n = len(arm)
        for key in ("home", "velocity_limits", "acceleration_limits", "effort_limits"):
            v = getattr(self, key)
            if len(v) == 0:
                continue  # optional: filled in by with_robot_defaults
            if len(v) != n:
                raise TaskError(f"{prefix}.{key}: got {len(v)} values; expected {n} (one per arm joint)")
            if key != "home" and min(v) <= 0:
                raise TaskError(f"{prefix}.{key}: got {list(v)!r}; expected positive numbers")
        for key, attr, unit in (("velocity_limits", "velocity", "rad/s"), ("effort_limits", "effort", "N·m")):
            if not getattr(self, key):
                missing = [j for j in arm if not getattr(urdf.joints[j], attr) > 0]
                if missing:
                    raise TaskError(
                        f"{prefix}.{key}: missing, and {self.urdf} gives no <limit {attr}> for "
                        f"{', '.join(missing)}; expected {n} values ({unit})"
                    )
        for j, q in zip(arm, self.home):
            jt = urdf.joints[j]
            if not jt.lower - 1e-9 <= q <= jt.upper + 1e-9:
                raise TaskError(f"{prefix}.home: {j} = {q!r} is outside its limits [{jt.lower}, {jt.upper}]")


@dataclass(frozen=True)
class ObjectSpec:
    """The object and the task on it: move its configuration q_O from ``start`` to ``goal``.

    ``kind = "articulated"`` (default): a fixed-base URDF; q_O is the value of ``joint`` (revolute or
    prismatic), and ``grasp_link`` is the part to grasp (``grasp_point`` below says where on it). The
    tool's z axis is aligned with the approach direction at the grasp, and the tool moves along it
    into the grasp:

    * ``approach`` left out (or ``[]``): the grasp link's +z;
    * ``approach = [x, y, z]``: that direction in the grasp link's frame (normalised); the grasp frame
      is turned by the smallest rotation that takes its +z there;
    * ``approach = "auto"``: EstimateGrasp tries 26 directions over the sphere in the grasp link's
      frame (±x, ±y, ±z, the 12 between two axes and the 8 between three) and the horizontal
      direction from the robot's base to the grasp point, and keeps the one whose pre-grasp is
      reachable and collision-free and whose follow gets furthest along the grasp path; unless that
      one follows the whole path or stops where the tool point leaves the arm's reach, it then
      tries 4 directions 15° around each of the best 3 and 4 directions 7.5° around the best of
      all (the demo's report lists every candidate and why it lost). With the grasp link's origin
      as the grasp point (``grasp_point = "origin"``, or a link without geometry) it tries the
      grasp link's ±x, ±y and ±z and the base's horizontal only, as it always did.

    ``grasp_point`` is where the grasp point is: ``"surface"`` (default) on the grasp link's
    collision geometry, found per approach direction: a tool that pushes (a bare flange, a hook,
    fingers held shut) touches the face the object's motion pushes against, backed off by the
    planning margin; open fingers straddle the part across a width that fits their opening
    (``planning.grasp``). A grasp link with no collision geometry (a frame-only link, as the
    built-in tasks' hand-made frames are) uses its origin. ``"origin"``: the grasp link's origin,
    whatever the approach.

    ``grasp_roll`` is how the tool may turn about that approach axis: ``"free"`` (default) solves the
    pre-grasp IK and the follower as a 5-D task (tool point plus approach axis; the roll is whatever
    the arm reaches best, and stays continuous along the path because every solve starts from the
    previous one); ``"fixed"`` holds the grasp frame's x axis, a 6-D task.

    ``kind = "free"``: a free rigid body (a ball) resting at ``base_position``. q_O is its
    displacement along ``axis`` (a unit vector in the ``base_rpy`` frame) from that rest pose; the
    planner models it as a *virtual prismatic joint* along ``axis`` with limits [start, goal]. The
    contact point is on the body's collision sphere at ``-axis`` from its centre, approached along
    ``+axis``; ``joint``, ``grasp_link`` and ``approach`` must be empty.
    """

    urdf: str = ""
    kind: str = field(default="articulated", metadata={"one_of": OBJECT_KINDS})
    joint: str = ""
    grasp_link: str = ""
    axis: tuple[float, ...] = field(default=(0.0, 1.0, 0.0), metadata=_XYZ)
    start: float = 0.0
    goal: float = 0.0
    base_position: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    base_rpy: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    approach: str | tuple[float, ...] = ()
    grasp_roll: str = field(default="free", metadata={"one_of": GRASP_ROLLS})
    grasp_point: str = field(default="surface", metadata={"one_of": GRASP_POINTS})

    @property
    def free(self) -> bool:
        return self.kind == "free"

    def check(self, prefix: str, urdf: Urdf) -> None:
        """The object against ``urdf``, its URDF: a free object's one rigid body with a sphere to
        push and its unit axis; an articulated object's joint, grasp link and approach, and a start
        and goal apart within the joint's limits."""
        if self.free:
            for key in ("joint", "grasp_link"):
                if getattr(self, key):
                    raise TaskError(
                        f"{prefix}.{key}: got {getattr(self, key)!r}; a free object has none (its "
                        f"virtual joint is {prefix}.axis), leave it out"
                    )
            if urdf.movable_joints():
                raise TaskError(f"{prefix}.urdf: {self.urdf!r} has movable joints; a free object is one rigid body")
            if urdf.root not in urdf.sphere_radius:
                raise TaskError(
                    f"{prefix}.urdf: {self.urdf!r}: a free object needs a <sphere> collision on its "
                    f"base link {urdf.root!r} (the contact point is on it)"
                )
            if not math.isclose(sum(a * a for a in self.axis), 1.0, rel_tol=1e-6):
                raise TaskError(f"{prefix}.axis: got {list(self.axis)!r}; expected a unit vector")
            if not self.goal > self.start:
                raise TaskError(
                    f"{prefix}.goal: got {self.goal!r}; expected a displacement > {prefix}.start "
                    f"({self.start!r}) along {prefix}.axis"
                )
            if self.approach != ():
                raise TaskError(
                    f"{prefix}.approach: got {_show(self.approach)}; a free object is approached along "
                    f"{prefix}.axis, leave it out"
                )
            if self.grasp_point != "surface":
                raise TaskError(
                    f"{prefix}.grasp_point: got {self.grasp_point!r}; a free object's contact point is on its "
                    "sphere, leave it out"
                )
            return
        if isinstance(self.approach, str):
            if self.approach != "auto":
                raise TaskError(
                    f'{prefix}.approach: got {self.approach!r}; expected "auto" or a direction '
                    "[x, y, z] in the grasp link's frame"
                )
        elif self.approach != ():
            if len(self.approach) != 3 or not math.sqrt(sum(a * a for a in self.approach)) > 1e-9:
                raise TaskError(
                    f'{prefix}.approach: got {list(self.approach)!r}; expected "auto" or a non-zero '
                    "direction [x, y, z] in the grasp link's frame"
                )
        if self.joint not in urdf.joints:
            raise TaskError(
                f"{prefix}.joint: got {self.joint!r}; expected a joint of {self.urdf}: {', '.join(urdf.joints)}"
            )
        joint = urdf.joints[self.joint]
        if joint.type not in ("revolute", "prismatic"):
            raise TaskError(f"{prefix}.joint: {self.joint!r} is {joint.type}; expected a revolute or prismatic joint")
        if self.grasp_link not in urdf.links:
            raise TaskError(
                f"{prefix}.grasp_link: got {self.grasp_link!r}; expected a link of {self.urdf}: {', '.join(urdf.links)}"
            )
        if self.joint not in urdf.chain_joints(self.grasp_link, movable_only=False):
            raise TaskError(f"{prefix}.grasp_link: {self.grasp_link!r} is not moved by joint {self.joint!r}")
        for key in ("start", "goal"):
            v = getattr(self, key)
            if not joint.lower - 1e-9 <= v <= joint.upper + 1e-9:
                raise TaskError(
                    f"{prefix}.{key}: got {v!r}; expected a value within the joint limits "
                    f"[{joint.lower}, {joint.upper}]"
                )
        if self.start == self.goal:
            raise TaskError(
                f"{prefix}.goal: got {self.goal!r}, equal to {prefix}.start; expected a different configuration"
            )


@dataclass(frozen=True)
class FixtureSpec:
    """A static body of the scene (a table, a tee): fixed base, in the simulator and, as an
    obstacle, in the planner's scene."""

    urdf: str = ""
    base_position: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)
    base_rpy: tuple[float, ...] = field(default=(0.0, 0.0, 0.0), metadata=_XYZ)


@dataclass(frozen=True)
class SearchSpec:
    """``[search]``: the budgets of Algorithm 1, whatever the search. ``iterations`` policy updates
    E, ``rollouts`` exploration episodes K per update. ``algorithm`` is the parameter search of a
    learner that takes one (the DMP's: ``"pi2cma"``, the default, or one added with
    ``planboot.register_search``); empty for the learner's own. Each algorithm's settings are its
    own table (``[pi2cma]``, ``[npg]``, a plugin's ``[name]``)."""

    iterations: int = field(default=30, metadata={"positive": True, "at_most": 100_000})
    rollouts: int = field(default=10, metadata={"positive": True, "at_most": 10_000})
    algorithm: str = ""


@dataclass(frozen=True)
class SuiteSpec:
    """``[suite]``: the task is another benchmark suite's (``planboot.suites``), run in the suite's own
    env and scored by its own success. ``name`` is the suite (a name of ``registry.SUITES``; empty:
    a planboot task of URDFs); the table's other keys are the suite's own, ``settings``: an instance
    of the suite's settings dataclass (``Suite.settings``), read like a plugin's table (None for a
    task of no suite, or a suite without settings)."""

    name: str = ""
    settings: Any = None


@dataclass(frozen=True)
class TaskSpec:
    """A whole task; see the module docstring for the file format."""

    name: str
    path: Path
    description: str = ""
    env_id: str = ""
    policy: str = "dmp"
    horizon: float = field(default=5.0, metadata={"positive": True})
    robot: RobotSpec = field(default_factory=RobotSpec)
    object: ObjectSpec = field(default_factory=ObjectSpec)
    fixtures: tuple[FixtureSpec, ...] = ()
    reward: RewardSpec = field(default_factory=RewardSpec)
    sim: SimSpec = field(default_factory=SimSpec)
    planning: PlanningSpec = field(default_factory=PlanningSpec)
    demos: DemoSpec = field(default_factory=DemoSpec)
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    dmp: DMPSpec = field(default_factory=DMPSpec)
    mlp: MLPSpec = field(default_factory=MLPSpec)
    npg: NPGSpec = field(default_factory=NPGSpec)
    search: SearchSpec = field(default_factory=SearchSpec)
    pi2cma: PI2CMASpec = field(default_factory=PI2CMASpec)
    suite: SuiteSpec = field(default_factory=SuiteSpec)
    safety: SafetySpec = field(default_factory=SafetySpec)
    variation: VariationSpec = field(default_factory=VariationSpec)  # scenes that vary per episode
    # the [name] tables of registered learners and searches (planboot.register_learner), as
    # (name, settings dataclass) pairs: read them with table(name)
    extensions: tuple[tuple[str, Any], ...] = ()

    @property
    def substeps(self) -> int:
        return int(round(self.sim.physics_hz / self.sim.control_hz))

    @property
    def control_dt(self) -> float:
        return self.substeps / self.sim.physics_hz

    @property
    def n_steps(self) -> int:
        """Control steps per episode (the horizon is fixed in seconds)."""
        return int(round(self.horizon / self.control_dt))

    def resolve(self, relpath: str) -> Path:
        """A path from the task file: absolute, relative to the task file, or to ``pybullet_data``."""
        p = Path(relpath)
        if p.is_absolute():
            return p
        local = (self.path.parent / p).resolve()
        if local.exists():
            return local
        import pybullet_data  # optional here: only a path relative to it needs it

        return Path(pybullet_data.getDataPath()) / p

    def robot_urdf(self) -> Path:
        """The robot's URDF as the simulator and the planner load it: the arm's file, or the arm and
        its ``tool`` composed into one file (cached; see ``kinematics.urdf.compose_tool``)."""
        r = self.robot
        if not r.tool:
            return self.resolve(r.urdf)
        return compose_tool(self.resolve(r.urdf), self.resolve(r.tool), r.tool_parent, r.tool_xyz, r.tool_rpy)

    def table(self, name: str) -> Any:
        """The settings of a registered learner or search: its ``[name]`` table as its dataclass
        (the dataclass's defaults where the task file has none)."""
        for n, v in self.extensions:
            if n == name:
                return v
        cls = plugin_tables().get(name)
        if cls is None:
            raise TaskError(f"{name}: no registered learner or search has a [{name}] table")
        return cls()

    def to_dict(self) -> dict[str, Any]:
        ext = self.extensions
        d = dataclasses.asdict(dataclasses.replace(self, extensions=()))
        del d["extensions"]
        d["path"] = str(self.path)
        d["suite"] = {
            "name": self.suite.name,
            **(
                dataclasses.asdict(self.suite.settings)  # as the task file writes it
                if self.suite.settings is not None
                else {}
            ),
        }
        d.update({name: dataclasses.asdict(v) for name, v in ext})  # as the task file writes them
        return d


# --------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------

# A plugin may not name its [name] table after one of the task file's own
reserve_tables(f.name for f in dataclasses.fields(TaskSpec))


def task_fields(cls: type = TaskSpec, prefix: str = "") -> Iterator[tuple[str, dataclasses.Field, Any]]:
    """(dotted key, field, type) of every key of a task file that holds a value, not a table
    (``search.rollouts``, ``sim.mujoco.collision``, ``fixtures.urdf``), in the dataclasses' order."""
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if cls is TaskSpec and f.name in ("path", "extensions"):
            continue
        key, hint = f"{prefix}.{f.name}" if prefix else f.name, hints[f.name]
        if dataclasses.is_dataclass(hint):
            yield from task_fields(hint, key)
        elif get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
            yield from task_fields(get_args(hint)[0], key)
        else:
            yield key, f, hint


def declared(check: str) -> dict[str, Any]:
    """The keys whose field declares ``check`` (one of :data:`FIELD_CHECKS`), and its value."""
    return {key: f.metadata[check] for key, f, _ in task_fields() if check in f.metadata}


def choices() -> dict[str, tuple[str, ...]]:
    """The keys whose value is one of a few names, and those names (their owners' constants)."""
    return {key: tuple(names) for key, names in declared("one_of").items()}


# The bound of each count (and of each number at most 1); the CLI's --iterations and --rollouts use
# the same bounds as the task file's keys.
AT_MOST = declared("at_most")


def _one_of(names: Sequence[str] | Mapping[str, str]) -> str:
    if isinstance(names, Mapping):  # what each name means
        said = [f"{n!r} ({meaning})" for n, meaning in names.items()]
        return " or ".join([", ".join(said[:-1]), said[-1]] if len(said) > 1 else said)
    return f"one of {', '.join(map(repr, names))}"


def _check_field(key: str, f: dataclasses.Field, v: Any) -> None:
    """The checks ``f`` declares in its metadata (:data:`FIELD_CHECKS`), of its converted value ``v``."""
    checks = f.metadata
    if checks.get("positive") and not v > 0:
        raise TaskError(f"{key}: got {v!r}; expected a positive number")
    if checks.get("non_negative") and v < 0:
        raise TaskError(f"{key}: got {v!r}; expected a number >= 0")
    if "at_most" in checks and v > checks["at_most"]:
        bound = checks["at_most"]
        raise TaskError(
            f"{key}: got {v!r}; expected " + (f"at most {bound}" if isinstance(bound, int) else f"a value <= {bound:g}")
        )
    if "length" in checks and len(v) != checks["length"]:
        raise TaskError(f"{key}: got {list(v)!r}; expected {checks['length']} numbers")
    if "one_of" in checks and v not in checks["one_of"]:
        raise TaskError(f"{key}: got {v!r}; expected {_one_of(checks['one_of'])}")


# Keys that moved; the old spelling is read as the new one, with a warning (old task files and the
# config.json of old run directories still load). Both spellings at once is an error.
_MOVED = {("sim", "joint_erp"): ("bullet", "joint_erp")}
# keys that moved to another top-level table (the search split of version 0.2): (table, key) -> table
_MOVED_TABLE = {
    ("search", k): "pi2cma"
    for k in (
        "eliteness",
        "weight_std",
        "goal_std",
        "tau_std",
        "covariance_floor",
        "covariance_ceiling",
        "random_weight_std",
    )
}


def _convert(key: str, value: Any, hint: Any) -> Any:
    origin = get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise TaskError(f"{key}: got {value!r}; expected true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise TaskError(f"{key}: got {value!r}; expected an integer")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TaskError(f"{key}: got {value!r}; expected a number")
        try:
            v = float(value)
        except OverflowError:  # an integer beyond the float range (TOML integers are unbounded here)
            v = math.inf
        if not math.isfinite(v):
            raise TaskError(f"{key}: got {value!r}; expected a finite number")
        return v
    if isinstance(hint, types.UnionType):  # a string or a list of numbers (object.approach)
        if isinstance(value, str) and str in get_args(hint):
            return value
        if isinstance(value, list):
            return _convert(key, value, next(h for h in get_args(hint) if get_origin(h) is tuple))
        raise TaskError(f"{key}: got {value!r}; expected a string or a list of numbers")
    if hint is str:
        if not isinstance(value, str):
            raise TaskError(f"{key}: got {value!r}; expected a string")
        return value
    if origin is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
        if not isinstance(value, list):
            raise TaskError(f"{key}: got {value!r}; expected an array of tables ([[{key}]])")
        return tuple(_build(get_args(hint)[0], v, f"{key}[{i}]") for i, v in enumerate(value))
    if origin is tuple:
        if not isinstance(value, list):
            raise TaskError(f"{key}: got {value!r}; expected a list of numbers")
        return tuple(_convert(f"{key}[{i}]", v, get_args(hint)[0]) for i, v in enumerate(value))
    raise TypeError(f"unsupported field type {hint!r}")  # a bug in this module


def _moved_keys(data: dict, prefix: str) -> dict:
    """``data`` with the keys of ``_MOVED`` under ``prefix`` put where they live now."""
    for (table, old), (sub, new) in _MOVED.items():
        if table != prefix or old not in data:
            continue
        data = dict(data)
        value = data.pop(old)
        inner = data.get(sub, {})
        if isinstance(inner, dict):
            if new in inner:
                raise TaskError(
                    f"{prefix}.{old}: given with {prefix}.{sub}.{new}; expected only "
                    f"[{prefix}.{sub}] {new} (the key's place since the engine seam)"
                )
            data[sub] = {**inner, new: value}
        log.warning("planboot: task key %s.%s is deprecated: write it as [%s.%s] %s", prefix, old, prefix, sub, new)
    return data


def _moved_tables(data: dict, warn: bool = True) -> dict:
    """``data`` (a whole task) with the keys of ``_MOVED_TABLE`` put in the tables they live in now."""
    for (table, key), dest in _MOVED_TABLE.items():
        old = data.get(table)
        if not isinstance(old, dict) or key not in old:
            continue
        inner = data.get(dest, {})
        if not isinstance(inner, dict):
            continue  # reported as "expected a table" by _build
        if key in inner:
            raise TaskError(
                f"{table}.{key}: given with {dest}.{key}; expected only [{dest}] {key} (its place "
                "since the search split)"
            )
        data = {**data, table: {k: v for k, v in old.items() if k != key}, dest: {**inner, key: old[key]}}
        if warn:
            log.warning("planboot: task key %s.%s is deprecated: write it as [%s] %s", table, key, dest, key)
    return data


def upgrade_task_dict(d: dict) -> dict:
    """A stored task dict (a run directory's config.json) with moved keys where they live now, and
    the tables of a newer version filled with their defaults: what ``TaskSpec.to_dict()`` of the
    same task gives today, so that an old run directory still resumes. Silent."""
    if not isinstance(d, dict):
        return d
    d = _moved_tables(d, warn=False)
    if isinstance(d.get("search"), dict) and "pi2cma" in d and "algorithm" not in d["search"]:
        d = {**d, "search": {**d["search"], "algorithm": ""}}
    suite = d.get("suite")
    if isinstance(suite, dict) and suite.get("name", "") == "" and set(suite) > {"name"}:
        d = {**d, "suite": _own_suite_table(suite)}
    if "safety" not in d and "robot" in d:  # [safety] (0.3): no workspace box, as before
        d = {**d, "safety": dataclasses.asdict(SafetySpec())}
    if isinstance(d.get("safety"), dict) and "learning" not in d["safety"]:  # (issue 36) limits not learned in
        d = {**d, "safety": {**d["safety"], "learning": False}}
    sim = d.get("sim")
    if (
        isinstance(sim, dict)
        and isinstance(sim.get("bullet"), dict)
        and "solver_residual_threshold" not in sim["bullet"]
    ):
        # (0.3) PyBullet's own threshold, which every run before the key existed used
        d = {**d, "sim": {**sim, "bullet": {**sim["bullet"], "solver_residual_threshold": 1e-7}}}
    obj = d.get("object")
    if isinstance(obj, dict) and "grasp_point" not in obj:
        # (issue 33) every run before the key existed aimed at the grasp link's origin; a free object's
        # contact point was (and is) on its surface
        d = {**d, "object": {**obj, "grasp_point": "surface" if obj.get("kind") == "free" else "origin"}}
    robot = d.get("robot")
    if isinstance(robot, dict) and "action" not in robot:  # (issue 35) every robot before it was joint-commanded
        d = {**d, "robot": {**robot, "action": "joint_velocity"}}
    planning = d.get("planning")
    if isinstance(planning, dict) and "gripper" not in planning:  # (issue 35) no gripper planned: open, as before
        d = {**d, "planning": {**planning, "gripper": "open"}}
    demos = d.get("demos")
    if isinstance(demos, dict) and "contexts" not in demos:  # (issue 34) one scene planned, as before
        d = {**d, "demos": {**demos, "contexts": 0}}
    if "variation" not in d and "robot" in d:  # (issue 34) no [variation]: one scene, as before
        d = {**d, "variation": json.loads(json.dumps(dataclasses.asdict(VariationSpec())))}
    here = _builtin_path(d.get("path"))
    if here is not None:  # a built-in task stored from another checkout or install: this one's file
        d = {**d, "path": here}
    return d


def _builtin_path(path) -> str | None:
    """``.../planboot/tasks/NAME.toml`` (a built-in task file, wherever planboot was installed when it
    was stored) as this installation's path of that file; None for any other path."""
    if not isinstance(path, str):
        return None
    p = PurePath(path)
    if p.suffix != ".toml" or p.parent.name != "tasks" or p.parent.parent.name != "planboot":
        return None
    mine = TASK_DIR / p.name
    return str(mine) if mine.is_file() else None


def _extension_tables(data: dict, policy: Any, algorithm: Any) -> tuple[tuple[str, Any], ...]:
    """The registered learners' and searches' ``[name]`` tables of a task (built and validated like
    the task's own), the active ones filled with their defaults when the file has none."""
    tables = plugin_tables()
    out = []
    active = {n for n in (policy, algorithm) if isinstance(n, str) and n in tables}  # (else: _build reports it)
    for name in sorted(set(data) & set(tables) | active):
        out.append((name, _build(tables[name], data.get(name, {}), name)))
    return tuple(out)


def _build(cls: type, data: Any, prefix: str, warn: bool = True) -> Any:
    if not isinstance(data, dict):
        raise TaskError(f"{prefix}: got {data!r}; expected a table")
    data = _moved_keys(data, prefix)
    kwargs = {}
    if cls is TaskSpec:
        data = _moved_tables(dict(data), warn)
        kwargs["path"] = data.pop("path")
        if "extensions" in data:
            raise TaskError(
                "extensions: unknown key; a registered learner's or search's settings are its own [name] table"
            )
        search = data.get("search")
        ext = _extension_tables(data, data.get("policy"), search.get("algorithm") if isinstance(search, dict) else None)
        data = {k: v for k, v in data.items() if k not in dict(ext)}
        kwargs["extensions"] = ext
        if "suite" in data:
            kwargs["suite"] = _build_suite(data.pop("suite"))
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.name not in ("path", "extensions")}
    names = set(fields)
    unknown = sorted(set(data) - names)
    if unknown:
        name = unknown[0] if unknown[0].isprintable() else repr(unknown[0])  # a quoted key may hold a newline
        key = f"{prefix}.{name}" if prefix else name
        plugin = (
            f"; or the [{name}] table of a registered learner or search, and none is named {name!r}"
            if cls is TaskSpec and isinstance(data[unknown[0]], dict)
            else ""
        )
        raise TaskError(f"{key}: unknown key; accepted keys are {', '.join(sorted(names))}{plugin}")
    for name, value in data.items():
        key = f"{prefix}.{name}" if prefix else name
        hint = hints[name]
        if dataclasses.is_dataclass(hint):
            kwargs[name] = _build(hint, value, key)
            continue
        v = _convert(key, value, hint)
        _check_field(key, fields[name], v)
        kwargs[name] = v
    return cls(**kwargs)


# the [suite] table every task's config.json held before the suite seam (the kitchen's keys, at
# their defaults, in a task of no suite): read as no table
_OWN_SUITE_BEFORE = {"env": "", "task": "", "grasp_rpy": [0.0, 0.0, 0.0], "gripper": "open", "seed": 0}


def _own_suite_table(table: dict) -> dict:
    """A no-suite ``[suite]`` table without the keys a config.json of before the suite seam gave it."""
    old = {k: v for k, v in table.items() if k != "name"}
    if all(
        k in _OWN_SUITE_BEFORE and v == _OWN_SUITE_BEFORE[k]
        for k, v in ((k, list(v) if isinstance(v, tuple) else v) for k, v in old.items())
    ):
        return {k: v for k, v in table.items() if k == "name"}
    return table


def _build_suite(data: Any) -> SuiteSpec:
    """``[suite]``: ``name``, and the named suite's own keys built as its settings dataclass (as a
    plugin's table is; ``registry.suite``)."""
    if not isinstance(data, dict):
        raise TaskError(f"suite: got {data!r}; expected a table")
    data = _own_suite_table(data)
    name = data.get("name", "")
    if not isinstance(name, str):
        raise TaskError(f"suite.name: got {name!r}; expected a string")
    rest = {k: v for k, v in data.items() if k != "name"}
    cls = registry.suite(name).settings
    if cls is None:
        if rest:
            key = sorted(rest)[0]
            raise TaskError(
                f"suite.{key if key.isprintable() else repr(key)}: unknown key; "
                + (
                    f"suite {name!r} has no settings (accepted: name)"
                    if name
                    else "a task of no suite has none but name (accepted: name)"
                )
            )
        return SuiteSpec(name)
    return SuiteSpec(name, _build(cls, rest, "suite"))


def _show(v) -> str:
    return repr(list(v)) if isinstance(v, tuple) else repr(v)


def builtin_tasks() -> dict[str, Path]:
    """Names of the shipped tasks and their files."""
    return {p.stem: p for p in sorted(TASK_DIR.glob("*.toml"))}


def load_task(name_or_path: str | Path, overrides: Mapping[str, Any] | Sequence[str] = ()) -> TaskSpec:
    """Load and validate a task by built-in name (``"drawer"``) or by path to a TOML file.

    ``overrides`` (``--set``): ``"section.key=value"`` strings (or a mapping key -> value) set in the
    file's tables before they are validated, as if the file said so (``apply_overrides``); an error
    they cause is the file's message with ``(from --set ...)`` after it."""
    tasks = builtin_tasks()
    if str(name_or_path) in tasks:
        path = tasks[str(name_or_path)]
    else:
        path = Path(name_or_path)
        if path.suffix != ".toml":
            raise TaskError(
                f"task: got {str(name_or_path)!r}; expected one of {', '.join(tasks)} or a path to a .toml file"
            )
        if not path.is_file():
            what = "is not a file" if path.exists() else "does not exist"
            raise TaskError(f"task: {str(path)!r} {what}; expected a task .toml file")
    try:
        data = tomllib.loads(path.read_text())
    except (ValueError, RecursionError) as e:  # TOMLDecodeError, UnicodeDecodeError, an integer of > 4300
        # digits (int's conversion limit), arrays or inline tables nested too deeply for the parser
        raise TaskError(f"task file {str(path)!r}: malformed TOML: {e}") from None
    data.setdefault("name", path.stem)
    if "path" in data:
        raise TaskError("path: unknown key; the task's path is where its file is")
    given = override_texts(overrides)
    data = apply_overrides(data, given)
    data["path"] = path.resolve()
    with blamed_on_overrides(given, lambda: load_task(name_or_path)):
        data = _suite_of(data).complete(data)  # what the suite decides: the robot, the scene, the rates
        spec = _build(TaskSpec, data, "")
        validate_task(spec)
        return with_robot_defaults(spec)


def _suite_of(data: dict):
    """The suite a task file's ``[suite]`` table names (``registry.suite``: its settings, its
    ``complete``, ``check_engine`` and ``validate``); planboot's own (``""``) without one."""
    table = data.get("suite", {})
    if not isinstance(table, dict):
        raise TaskError(f"suite: got {table!r}; expected a table")
    name = table.get("name", "")
    if not isinstance(name, str):
        raise TaskError(f"suite.name: got {name!r}; expected a string")
    return registry.suite(name)


DEFAULT_ACCELERATION = 5.0  # rad/s² per joint when the task file gives none


def with_robot_defaults(spec: TaskSpec) -> TaskSpec:
    """Fill the optional robot keys from the URDF: ``home`` = zero clipped to each joint's limits,
    ``velocity_limits`` = the URDF's ``<limit velocity>``, ``acceleration_limits`` = 5 rad/s²,
    ``effort_limits`` = the URDF's ``<limit effort>``."""
    r = spec.robot
    if r.home and r.velocity_limits and r.acceleration_limits and r.effort_limits:
        return spec  # (a suite task's are the suite's, filled in by its Suite.complete when it was loaded)
    urdf = parse_urdf(spec.robot_urdf())
    joints = [urdf.joints[j] for j in urdf.chain_joints(r.ee_link)]
    home = r.home or tuple(float(min(max(0.0, j.lower), j.upper)) for j in joints)
    vel = r.velocity_limits or tuple(float(j.velocity) for j in joints)
    acc = r.acceleration_limits or (DEFAULT_ACCELERATION,) * len(joints)
    effort = r.effort_limits or tuple(float(j.effort) for j in joints)
    return dataclasses.replace(
        spec,
        robot=dataclasses.replace(r, home=home, velocity_limits=vel, acceleration_limits=acc, effort_limits=effort),
    )


def task_from_mapping(d: Mapping[str, Any], overrides: Mapping[str, Any] | Sequence[str] = ()) -> TaskSpec:
    """A task from a mapping of the task file's tables (``planboot.load_task`` of a dict), with
    ``overrides`` (as in ``load_task``) set in it. Its relative paths are relative to ``d["path"]``'s
    directory when it has one (a ``to_dict()``), else to the working directory; its name defaults
    to ``"task"``."""

    def plain(v):  # a to_dict()'s tuples and nested mappings as TOML gives them: lists and dicts
        if isinstance(v, Mapping):
            return {k: plain(x) for k, x in v.items()}
        return [plain(x) for x in v] if isinstance(v, (list, tuple)) else v

    if not isinstance(d, Mapping):
        raise TaskError(f"task: got {type(d).__name__}; expected a mapping of the task file's tables")
    given = override_texts(overrides)
    with blamed_on_overrides(given, lambda: task_from_mapping(d)):
        data = apply_overrides(plain(d), given)
        data.setdefault("name", "task")
        if not isinstance(data["name"], str):
            raise TaskError(f"name: got {data['name']!r}; expected a string")
        data["path"] = Path(data["path"]) if "path" in data else Path.cwd() / f"{data['name']}.toml"
        data = _suite_of(data).complete(data)
        spec = _build(TaskSpec, data, "")
        validate_task(spec)
        return with_robot_defaults(spec)


def task_from_dict(d: dict[str, Any], overrides: Mapping[str, Any] | Sequence[str] = ()) -> TaskSpec:
    """The spec of ``TaskSpec.to_dict()`` (e.g. a run directory's config.json), validated again, with
    ``overrides`` (as in ``load_task``) set in it. Keys that moved since it was written are read
    where they live now, silently, and a built-in task's file is this installation's (``upgrade_task_dict``)."""
    d = upgrade_task_dict(d)
    given = override_texts(overrides)
    with blamed_on_overrides(given, lambda: task_from_dict(d)):
        spec = _build(TaskSpec, {**apply_overrides(d, given), "path": Path(d["path"])}, "", warn=False)
        validate_task(spec)
        return with_robot_defaults(spec)


def with_engine(spec: TaskSpec, engine: str | None) -> TaskSpec:
    """``spec`` simulated by ``engine`` (``--engine``, a gymnasium kwarg) instead of its ``[sim]
    engine``; ``None`` leaves it. A different engine is a different configuration (the run
    directory's config.json records it)."""
    if engine is None or engine == spec.sim.engine:
        return spec
    if engine not in ENGINES:
        raise TaskError(f"engine: got {engine!r}; expected one of {', '.join(ENGINES)}")
    registry.suite(spec.suite.name).check_engine(spec, engine)
    return dataclasses.replace(spec, sim=dataclasses.replace(spec.sim, engine=engine))


def validate_horizon(spec: TaskSpec) -> None:
    """The horizon is a whole number of control steps, at least one (every suite's check)."""
    steps = spec.horizon / spec.control_dt
    if not math.isfinite(steps) or round(steps) < 1:
        raise TaskError(
            f"horizon: got {spec.horizon!r}; expected a finite number of control steps, at least one "
            f"(control_dt = {spec.control_dt!r} s)"
        )


def validate_task(spec: TaskSpec) -> None:
    """The checks of a built task that its keys' own (``FIELD_CHECKS``, made as it was read) cannot
    make: the learner and search exist (plugins loaded), each table's ``check``, and the assets:
    files exist, joints and links exist, limits hold."""
    load_plugins()
    if spec.policy not in POLICIES:
        raise TaskError(
            f"policy: got {spec.policy!r}; expected one of {', '.join(map(repr, POLICIES))} (or a "
            "learner added with planboot.register_learner)"
        )
    algorithm = spec.search.algorithm
    if algorithm and not POLICIES[spec.policy].searches:
        raise TaskError(
            f"search.algorithm: got {algorithm!r}; policy {spec.policy!r} has its own search "
            f'({POLICIES[spec.policy].search}), expected none ("")'
        )
    if algorithm and algorithm not in SEARCHES:
        raise TaskError(
            f"search.algorithm: got {algorithm!r}; expected one of {', '.join(map(repr, SEARCHES))} "
            "(or a search added with planboot.register_search)"
        )
    spec.mlp.check("mlp")
    spec.pi2cma.check("pi2cma")
    spec.safety.check("safety")
    if spec.variation.suite and not registry.suite(spec.suite.name).draws_scenes:
        raise TaskError(
            f"variation.suite: got true; task {spec.name!r}'s suite draws no scenes of its own (Meta-World's "
            "does); expected false, or planboot's ranges (object_position, object_yaw, robot_home, object_start)"
        )
    spec.variation.check("variation", spec)
    registry.suite(spec.suite.name).validate(spec)  # the scene's checks: its suite's (own: validate_urdf_task)


def validate_urdf_task(spec: TaskSpec) -> None:
    """The checks of a task of planboot's own (URDF files; ``suites.own.OwnSuite.validate``): the
    simulator's rates, the horizon, and the assets (:func:`check_assets`)."""
    spec.sim.check("sim")
    validate_horizon(spec)
    check_assets(spec)


def check_assets(spec: TaskSpec) -> None:
    """Every URDF the task names exists and parses; the arm (with its tool) and the object match them."""
    files = [("robot.urdf", spec.robot.urdf), ("object.urdf", spec.object.urdf)]
    if spec.robot.tool:
        files.append(("robot.tool", spec.robot.tool))
    files += [(f"fixtures[{i}].urdf", f.urdf) for i, f in enumerate(spec.fixtures)]
    parsed = {}
    for key, rel in files:
        if not rel:
            raise TaskError(f"{key}: missing; expected a path to a URDF file")
        try:
            found = spec.resolve(rel).is_file()
        except (OSError, ValueError):  # a name too long for the file system, a NUL character
            found = False
        if not found:
            raise TaskError(f"{key}: file {rel!r} not found (relative to the task file or pybullet_data)")
        try:
            parsed[key] = parse_urdf(spec.resolve(rel))
        except UrdfError as e:
            raise TaskError(f"{key}: {e}") from None
    robot = parsed["robot.urdf"]
    if spec.robot.tool:
        if spec.robot.tool_parent not in robot.links:
            raise TaskError(
                f"robot.tool_parent: got {spec.robot.tool_parent!r}; expected a link of "
                f"{spec.robot.urdf}: {', '.join(robot.links)}"
            )
        try:
            robot = parse_urdf(spec.robot_urdf())
        except UrdfError as e:
            raise TaskError(f"robot.tool: {e}") from None
    elif spec.robot.tool_parent:
        raise TaskError(f"robot.tool_parent: got {spec.robot.tool_parent!r} but robot.tool is not set")
    spec.robot.check("robot", robot)
    spec.object.check("object", parsed["object.urdf"])


# --------------------------------------------------------------------------------------------
# Overrides: ``planboot run TASK --set section.key=value``
# --------------------------------------------------------------------------------------------

OVERRIDE_FORM = "SECTION.KEY=VALUE, e.g. search.rollouts=3 or sim.mujoco.collision=primitive"


def override_texts(overrides: Mapping[str, Any] | Sequence[str] | str = ()) -> tuple[str, ...]:
    """The overrides as ``"key=value"`` strings, in order: a sequence of them as given, or a mapping
    key -> value (a string value is read as on the command line, any other as its JSON text)."""
    if isinstance(overrides, str):
        return (overrides,)
    if isinstance(overrides, Mapping):
        return tuple(f"{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in overrides.items())
    return tuple(overrides)


def parse_override(text: str) -> tuple[str, Any]:
    """``"section.key=value"`` -> ``("section.key", value)``.

    The value is read as a TOML value (``3``, ``0.1``, ``true``, ``[64, 64]``, ``"a string"``), and
    as the bare string when it is none (``mujoco``, ``mlp``), so words need no quotes. Raises
    :class:`TaskError` naming ``--set`` for text of another form, and for a table as the value.
    """
    if not isinstance(text, str) or "=" not in text:
        raise TaskError(f"--set: got {text!r}; expected {OVERRIDE_FORM}")
    key, raw = text.split("=", 1)
    parts = [p.strip() for p in key.split(".")]
    if not all(parts) or not all(p.isprintable() for p in parts):
        raise TaskError(f"--set: got {text!r}; expected {OVERRIDE_FORM}")
    try:
        parsed = tomllib.loads(f"v = {raw}")
    except (ValueError, RecursionError):
        parsed = {}
    # one TOML value, or else the text itself ("1\nname = x" is not one value but two keys)
    value = parsed["v"] if set(parsed) == {"v"} else raw.strip()
    if isinstance(value, dict):
        raise TaskError(
            f"--set: got {text!r}; expected a value, not a table (set its keys one at a time, "
            f"{'.'.join(parts)}.KEY=VALUE)"
        )
    return ".".join(parts), value


def apply_overrides(data: dict[str, Any], overrides: Mapping[str, Any] | Sequence[str] = ()) -> dict[str, Any]:
    """``data`` (a task file's tables, as TOML reads them) with each override set in it, in order
    (a later one of the same key wins); ``data`` itself is not changed. A key may name a key of any
    table, nested ones too (``sim.mujoco.collision``); whether it exists and its value is right is
    checked afterwards, as the task file's keys are (``load_task``). An array of tables
    (``[[fixtures]]``) cannot be set: its entries have no names to set them by."""
    for text in override_texts(overrides):
        key, value = parse_override(text)
        parts = key.split(".")
        if parts[0] == "path":
            raise TaskError(f"path: unknown key; the task's path is where its file is (from --set {_shown(text)})")
        cls: Any = TaskSpec
        for depth, part in enumerate(parts):
            hint = get_type_hints(cls).get(part) if cls is not None else None
            where = ".".join(parts[: depth + 1])
            if get_origin(hint) is tuple and dataclasses.is_dataclass(get_args(hint)[0]):
                raise TaskError(
                    f"--set: got {text!r}; {where} is an array of tables ([[{where}]]), which --set "
                    "cannot change (edit the task file)"
                )
            if hint is not None and not dataclasses.is_dataclass(hint) and depth < len(parts) - 1:
                raise TaskError(f"--set: got {text!r}; {where} is a value, not a table (expected {where}=VALUE)")
            cls = hint if dataclasses.is_dataclass(hint) else None  # unknown keys: _build names them
        data = _set_nested(data, parts, value)
    return data


def _set_nested(table: Any, parts: list[str], value: Any) -> dict:
    table = dict(table) if isinstance(table, dict) else {}  # a non-table in the way: the override's table wins
    table[parts[0]] = value if len(parts) == 1 else _set_nested(table.get(parts[0]), parts[1:], value)
    return table


@contextlib.contextmanager
def blamed_on_overrides(overrides: tuple[str, ...], without: Callable[[], Any]):
    """Re-raise a :class:`TaskError` of the block with the override that caused it: the same line,
    then ``(from --set KEY=VALUE)``. An error of another key than the overrides' (a cross-field
    check such as ``physics_hz / control_hz``) names them all when ``without()``, the same load
    without overrides, succeeds; otherwise the error is the task's own and is left as it is."""
    try:
        yield
    except TaskError as e:
        if not overrides:
            raise
        msg = str(e)
        field = msg.split(":", 1)[0]
        for text in reversed(overrides):  # the last override of a key is the one that holds
            key = text.split("=", 1)[0].replace(" ", "")
            if field == key or field.startswith((key + ".", key + "[")) or key.startswith(field + "."):
                raise TaskError(f"{msg} (from --set {_shown(text)})") from None
        try:
            without()
        except TaskError:
            raise e from None
        raise TaskError(f"{msg} (with --set {', '.join(map(_shown, overrides))})") from None


def _shown(text: str) -> str:
    return text if text.isprintable() else repr(text)  # one line, whatever the override held

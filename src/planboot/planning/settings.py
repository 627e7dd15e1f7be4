"""The planner's settings: the ``[planning]``, ``[demos]`` and ``[noise]`` tables of a task file, and
the names of the planners ``[planning] planner`` may choose.

Low on purpose (it imports nothing of planboot): the task spec (``planboot.tasks.spec``) assembles
these tables, and the planner (``planning.robot_path``) reads the same names. A field's
``metadata`` declares its simple checks (``"positive"``, ``"non_negative"``, ``"at_most"``,
``"one_of"``; ``tasks.spec.FIELD_CHECKS``), which the task file's loading applies and the task-file
reference states.
"""

from __future__ import annotations

from dataclasses import dataclass, field

# [planning] planner -> the OMPL planner of the robot's approach (planning.robot_path.plan_robot_path)
PLANNERS = ("rrtconnect", "rrtstar")


# planning.gripper -> the gripper in a hand-commanded robot's plan (planning.hand_path; a joint-commanded
# arm's fingers are its suite's: the kitchen's suite.gripper)
GRIPPER_PLANS = {
    "open": "open all along (a handle between the fingers is hooked or pushed)",
    "closed": "closed all along (a blunt pusher)",
    "grasp": "open on the approach, closed at the grasp and along the grasp path",
}


@dataclass(frozen=True)
class PlanningSpec:
    """Budgets and tolerances of Algorithm 2.

    ``planner`` is the OMPL planner of the robot's approach: ``"rrtconnect"`` (default: stops at its
    first solution) or ``"rrtstar"`` (the paper's RRT*, through MoveIt on its hardware: keeps
    shortening its path until ``rrtstar_iterations`` iterations, or ``time_limit`` seconds, whichever
    comes first; the iteration cap makes it reproducible, the time limit does not).

    ``seed`` is the planning seed of run seed 0. Unless ``demos.shared`` is set, run seed s plans its
    own demonstrations with planning seed ``seed + 1000 s`` (demo k of it uses that + k), so the
    planner's own randomness (OMPL's sampling, IK restarts, the demo perturbations) is part of the
    spread over seeds.
    """

    seed: int = field(default=0, metadata={"non_negative": True})
    object_resolution: float = field(default=0.005, metadata={"positive": True})
    approach_distance: float = field(default=0.10, metadata={"non_negative": True})
    collision_margin: float = field(default=0.01, metadata={"non_negative": True})
    time_limit: float = field(default=10.0, metadata={"positive": True})
    velocity_scale: float = field(default=0.5, metadata={"positive": True})
    ik_restarts: int = field(default=10, metadata={"non_negative": True, "at_most": 1_000})
    planner: str = field(default="rrtconnect", metadata={"one_of": PLANNERS})
    rrtstar_iterations: int = field(default=500, metadata={"positive": True, "at_most": 10_000_000})
    gripper: str = field(default="open", metadata={"one_of": GRIPPER_PLANS})


@dataclass(frozen=True)
class DemoSpec:
    """How many planner demos Algorithm 1 starts from, and the noise that makes them differ.

    Demo 0 is always the noise-free plan. Demos 1..n-1 each perturb the start state (the robot's home
    configuration, ``start_std`` rad per joint) and the kinematic plan (the grasp point in the
    object's link frame, ``grasp_std`` m per axis, and the planning seed), as in the paper's
    microwave experiment. A demo whose execution in the simulator moves the object less than
    ``min_progress`` of what its plan expected is reported and dropped.

    ``shared = false`` (default): every run seed plans its own set (see ``PlanningSpec``), so the
    planner's randomness shows in the error bars. ``shared = true``: one set, planned once with
    ``planning.seed``, for every seed (only the search's randomness differs between seeds).

    ``contexts = M`` (a task with ``[variation]``): Algorithm 2 runs on M training scenes, ``n``
    demos each, on the planner's model moved to each: the task file's own scene first, then M - 1
    contexts drawn from the planning seed (``experiments.ppb.training_contexts``). 0 (default):
    the task file's scene only.
    """

    n: int = field(default=1, metadata={"positive": True, "at_most": 1_000})
    start_std: float = field(default=0.0, metadata={"non_negative": True})
    grasp_std: float = field(default=0.0, metadata={"non_negative": True})
    min_progress: float = field(default=0.5, metadata={"non_negative": True})
    shared: bool = False
    contexts: int = field(default=0, metadata={"non_negative": True, "at_most": 1_000})


@dataclass(frozen=True)
class NoiseSpec:
    """Gaussian noise on the planner's *estimated* kinematic model of the object (the simulator keeps
    the truth), drawn once per task from a generator keyed by ``seed``:

    ``axis_std`` (rad): the joint axis is turned by a rotation whose rotation vector has this std per
    component (an angular error of about ``axis_std``·√2 for small values);
    ``origin_std`` (m): added to each coordinate of the joint frame's origin;
    ``grasp_std`` (m): added to each coordinate of the grasp point, in the moving link's frame;
    ``limits_std`` (the joint's units): added to each joint limit. The object's start and goal are
    clipped into the estimated limits (the planner cannot plan past what it believes possible).
    """

    axis_std: float = field(default=0.0, metadata={"non_negative": True})
    origin_std: float = field(default=0.0, metadata={"non_negative": True})
    grasp_std: float = field(default=0.0, metadata={"non_negative": True})
    limits_std: float = field(default=0.0, metadata={"non_negative": True})
    seed: int = field(default=0, metadata={"non_negative": True})

"""Stage 1 of Algorithm 2: a path through the object's configuration space C_O.

``MotionPlanner(C_O, q_O*)``: OMPL plans from the object's start to its goal in the (estimated) joint
range, and the path is interpolated at a fixed resolution. For a one-joint object the space is an
interval, so the planner's answer is the straight segment; it is planned all the same so that the
stage is the paper's, and so that objects whose C_O has invalid regions (a validity function) work
unchanged.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planboot.errors import PlanningError
from planboot.kinematics.object_model import ObjectModel
from planboot.planning.ompl_planner import PlannerSettings, plan_joint_path


def object_plan(
    model: ObjectModel,
    *,
    resolution: float,
    seed: int,
    time_limit: float = 5.0,
    is_valid: Callable[[np.ndarray], bool] | None = None,
) -> np.ndarray:
    """Plan q_O from ``model.start`` to ``model.goal``; returns (n,) values at most ``resolution`` apart.

    Raises
    ------
    PlanningError
        ``stage="object_plan"`` if start or goal is outside the model's joint limits or no path is found.
    """
    for name, q in (("start", model.start), ("goal", model.goal)):
        if not model.in_limits(q):
            raise PlanningError(
                "object_plan",
                f"object {name} {q!r} is outside the estimated joint limits [{model.lower}, {model.upper}]",
            )
    lo = np.array([model.lower])
    hi = np.array([model.upper])
    valid = (lambda q: bool(model.in_limits(float(q[0])))) if is_valid is None else is_valid
    settings = PlannerSettings(
        time_limit=time_limit, max_segment=resolution, try_straight_line=False
    )  # plan with OMPL even where the segment is obviously free
    plan = plan_joint_path(
        valid,
        np.array([model.start]),
        [np.array([model.goal])],
        lo,
        hi,
        seed=seed,
        settings=settings,
        stage="object_plan",
    )
    return plan.path[:, 0]

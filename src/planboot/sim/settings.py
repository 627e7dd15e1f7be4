"""The simulator's settings: the ``[sim]`` table of a task file (with its engines' ``[sim.bullet]``
and ``[sim.mujoco]``) and ``[reward]``, and the names ``[sim.mujoco] collision`` may choose.

Low on purpose (it imports only the registry's engine names): the task spec (``planboot.tasks.spec``)
assembles these tables, and the engines (``sim.mujoco.scene``) read the same names. A field's
``metadata`` declares its simple checks (``tasks.spec.FIELD_CHECKS``); ``check(prefix)`` does the
rest, each error one line naming the dotted key, the value and what is accepted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType

from planboot.errors import TaskError
from planboot.registry import DEFAULT_ENGINE, ENGINES

# [sim.mujoco] collision -> what the arm collides with (sim.mujoco.scene)
COLLISIONS = MappingProxyType({"mesh": "the URDF's collision meshes", "primitive": "capsules fitted to them"})


@dataclass(frozen=True)
class RewardSpec:
    """r_t = -c ||q_O* - q_O||^2 - a_t^T R a_t with R = action_weight * I (paper, eq. 2)."""

    c: float = field(default=60.0, metadata={"non_negative": True})
    action_weight: float = field(default=0.001, metadata={"non_negative": True})


@dataclass(frozen=True)
class BulletSimSpec:
    """``[sim.bullet]``: settings of the PyBullet engine only.

    ``joint_erp`` is Bullet's error-reduction parameter for joint limits and other non-contact
    constraints (PyBullet's ``erp``, default 0.2). At the default a joint that hits its limit fast
    is pushed back out with more energy than it came in with: a door slammed at 5 rad/s rebounds
    1 rad. A small value (0.01) lets it stop dead against the limit, as a door against its frame.

    ``solver_residual_threshold``: the constraint solver stops iterating once its residual is below
    this (PyBullet's ``solverResidualThreshold``; default PyBullet's own, 1e-7). Stopping early makes
    an episode depend a little on what the world ran before it: the drawer's demo executed twice in
    one world differs by 1.9e-6 rad from the second step on (measured; a fresh world repeats the
    first). ``0`` runs all of the solver's iterations every step: every episode is then a function of
    its start and its actions alone, at about 1.3× the time per step (the drawer's demo).
    """

    joint_erp: float = 0.2
    solver_residual_threshold: float = 1e-7

    def check(self, prefix: str) -> None:
        if not 0 < self.joint_erp <= 1:
            raise TaskError(f"{prefix}.joint_erp: got {self.joint_erp!r}; expected a value in (0, 1]")
        if not 0 <= self.solver_residual_threshold < 1:
            raise TaskError(
                f"{prefix}.solver_residual_threshold: got {self.solver_residual_threshold!r}; "
                "expected a value in [0, 1) (0: every solver iteration, exactly repeatable episodes)"
            )


@dataclass(frozen=True)
class MujocoSimSpec:
    """``[sim.mujoco]``: what the MuJoCo engine (``planboot.sim.mujoco``) needs beyond the URDFs and
    ``[sim]``. The PyBullet engine ignores this table.

    ``collision``: the arm's collision geometry. ``"mesh"`` (default): the URDF's collision meshes
    (MuJoCo collides their convex hulls, as PyBullet does). ``"primitive"``: one capsule (or, for a
    squat link such as the flange, a cylinder) fitted to each mesh's bounding box; the meshes are still
    rendered. Cheaper contacts, a slightly fatter arm.

    ``contact_timeconst`` (s): the time constant of the object's contacts (MuJoCo's ``solref``; at
    least two physics steps, MuJoCo's lower bound; default MuJoCo's own 0.02). MuJoCo has no
    restitution coefficient: each contact gets the damping ratio at which MuJoCo rebounds a simulated
    impact at the URDFs' combined restitution (Bullet's product; 0 aims at a rebound of 0.01). A
    shorter time constant is a stiffer contact and narrows the restitutions MuJoCo can give (about
    0 to 0.6 at the default and 240 Hz).

    ``motor_impedance``: how stiff the arm's velocity motors are (MuJoCo's ``solimp`` of their
    constraints, in [0.0001, 0.9999]; ``sim.mujoco.scene``). Each step a motor leaves about
    (1 − d) of the velocity error the load would cause, so a held arm creeps: at the default 0.999,
    2.5e-3 rad in 5 s, as PyBullet's motors (2.3e-3); at 0.9999 (MuJoCo's stiffest) 5e-4, and MuJoCo
    steps the t-ball 1.27× slower (the drawer 1.1×; ``planboot bench``).
    """

    collision: str = field(default="mesh", metadata={"one_of": COLLISIONS})
    contact_timeconst: float = field(default=0.02, metadata={"positive": True})
    motor_impedance: float = 0.999

    def check(self, prefix: str, physics_hz: float) -> None:
        """The checks that need the physics rate (``[sim] physics_hz``) or a range of MuJoCo's."""
        if self.contact_timeconst < 2 / physics_hz:
            raise TaskError(
                f"{prefix}.contact_timeconst: got {self.contact_timeconst!r}; expected at "
                f"least two physics steps ({2 / physics_hz:.4g} s), MuJoCo's lower bound"
            )
        if not 0.0001 <= self.motor_impedance <= 0.9999:
            raise TaskError(
                f"{prefix}.motor_impedance: got {self.motor_impedance!r}; expected a value in "
                "[0.0001, 0.9999], MuJoCo's range of constraint impedance"
            )


@dataclass(frozen=True)
class SimSpec:
    """Physics at ``physics_hz``; one action every ``physics_hz / control_hz`` physics steps.

    ``engine`` is the physics engine holding the ground truth: ``"bullet"`` (PyBullet, default) or
    ``"mujoco"`` (``pip install -c constraints.txt -e ".[mujoco]"``); ``planboot.registry.ENGINES``.
    Each engine's own settings are in its table, ``[sim.bullet]`` and ``[sim.mujoco]``; the other
    engine's table is allowed (one task file serves both) and unused.
    """

    physics_hz: float = field(default=240.0, metadata={"positive": True})
    control_hz: float = field(default=60.0, metadata={"positive": True})
    tracking_gain: float = field(default=10.0, metadata={"non_negative": True})
    engine: str = field(default=DEFAULT_ENGINE, metadata={"one_of": tuple(ENGINES)})
    bullet: BulletSimSpec = field(default_factory=BulletSimSpec)
    mujoco: MujocoSimSpec = field(default_factory=MujocoSimSpec)

    def check(self, prefix: str) -> None:
        """Each engine's table, and a whole number of physics steps per control step."""
        self.bullet.check(f"{prefix}.bullet")
        self.mujoco.check(f"{prefix}.mujoco", self.physics_hz)
        ratio = self.physics_hz / self.control_hz
        if not math.isfinite(ratio) or abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise TaskError(
                f"{prefix}.control_hz: got {self.control_hz!r}; expected physics_hz / control_hz to be "
                "a whole number >= 1"
            )

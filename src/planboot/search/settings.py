"""The searches' settings: the ``[npg]`` (NPG and DAPG) and ``[pi2cma]`` tables of a task file, and
the names of DAPG's demo-term weightings (``search.dapg``).

Low and light on purpose (no torch): the task spec (``planboot.tasks.spec``) assembles these
tables, and the searches read the same names. A field's ``metadata`` declares its simple checks
(``tasks.spec.FIELD_CHECKS``); ``check(prefix)`` does the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planboot.errors import TaskError

# [npg] dapg_weighting -> DAPG's demo-term weight w_k (search.dapg.demo_weight)
WEIGHTINGS = ("paper", "mjrl")


@dataclass(frozen=True)
class NPGSpec:
    """NPG / DAPG settings (``search.npg``, ``search.dapg``); rollouts per update are
    ``search.rollouts``. ``dapg_weighting``: ``"paper"`` (w_k = λ0 λ1^k max A) or ``"mjrl"``."""

    step_size: float = field(default=0.05, metadata={"positive": True})
    gamma: float = field(default=0.995, metadata={"positive": True, "at_most": 1.0})
    gae_lambda: float = field(default=0.97, metadata={"non_negative": True, "at_most": 1.0})
    dapg_lambda0: float = field(default=0.01, metadata={"non_negative": True})
    dapg_lambda1: float = field(default=0.95, metadata={"positive": True, "at_most": 1.0})
    dapg_weighting: str = field(default="paper", metadata={"one_of": WEIGHTINGS})


@dataclass(frozen=True)
class PI2CMASpec:
    """``[pi2cma]``: PI²-CMA's eliteness, covariance bounds and initial exploration (see
    ``planboot.search.pi2cma``).

    ``weight_std`` is relative to the forcing scale alpha_z*beta_z; it is divided by the basis
    functions' mean phase-weighted activation so that late basis functions explore as much as early
    ones (NOTES: the phase multiplies f). ``random_weight_std`` is the same for the random arm's
    search (tuned separately: docs/concepts.md, "The random baselines").

    The covariance follows PI²-CMA's update, bounded in the initially whitened coordinates by
    ``covariance_floor`` and ``covariance_ceiling`` (fractions of the initial covariance). The
    ceiling's default, 0, means none: exploration may grow without bound, as in Stulp & Sigaud.

    (Until version 0.2 these keys were in ``[search]``; they are still read there, with a warning.)
    """

    eliteness: float = field(default=10.0, metadata={"positive": True})
    weight_std: float = field(default=0.02, metadata={"non_negative": True})
    goal_std: float = field(default=0.05, metadata={"non_negative": True})
    tau_std: float = field(default=0.1, metadata={"non_negative": True})
    covariance_floor: float = field(default=0.05, metadata={"non_negative": True})
    covariance_ceiling: float = field(default=0.0, metadata={"non_negative": True})
    random_weight_std: float = field(default=0.2, metadata={"non_negative": True})

    def check(self, prefix: str) -> None:
        if 0 < self.covariance_ceiling < self.covariance_floor:
            raise TaskError(
                f"{prefix}.covariance_ceiling: got {self.covariance_ceiling!r}; expected 0 (none) or "
                f"a value >= {prefix}.covariance_floor ({self.covariance_floor!r})"
            )

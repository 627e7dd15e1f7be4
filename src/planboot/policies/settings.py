"""The policy classes' settings: the ``[dmp]`` and ``[mlp]`` tables of a task file, and the names
their keys may choose: the DMP's fits (``policies.dmp.fit_weights``) and behaviour cloning's losses
(``policies.mlp``).

Low and light on purpose (no torch, no numpy): the task spec (``planboot.tasks.spec``) assembles
these tables, and the policies read the same names. A field's ``metadata`` declares its simple
checks (``tasks.spec.FIELD_CHECKS``); ``check(prefix)`` does the rest.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from planboot.errors import TaskError

# [dmp] fit: how the forcing term's weights are fitted to a demo (policies.dmp.fit_weights)
FIT_METHODS = ("lwr", "ridge")
# [mlp] bc_loss: behaviour cloning's loss (policies.mlp.behaviour_clone)
BC_LOSSES = ("mle", "mse")


@dataclass(frozen=True)
class DMPSpec:
    """DMP policy: ``n_basis`` basis functions per joint, fitted to the first demo by ``fit``.

    ``fit = "lwr"`` (default, the paper's): locally weighted regression (Schaal & Atkeson), one
    weighted least-squares problem per kernel. ``fit = "ridge"``: one regularised least-squares
    problem per joint over all kernels together (reproduces the demo more closely; not the paper's).

    The random arm's DMP starts at home with goal home + N(0, ``random_goal_std``²) per joint,
    duration ``random_tau`` and weights N(0, ``random_weight_std``²). The defaults were the best of a
    sweep on the drawer before toppra's retiming; today's sweep (docs/random_baselines.md) has a goal
    std of 0.2 ahead of them, not significant at its 2 seeds, and on the t-ball no setting touched the ball.
    """

    n_basis: int = field(default=32, metadata={"positive": True, "at_most": 1_000})
    fit: str = field(default="lwr", metadata={"one_of": FIT_METHODS})
    random_weight_std: float = field(default=400.0, metadata={"non_negative": True})
    random_goal_std: float = field(default=0.5, metadata={"non_negative": True})
    random_tau: float = field(default=3.0, metadata={"positive": True})


@dataclass(frozen=True)
class MLPSpec:
    """Gaussian MLP policy and its behaviour cloning (``policies.mlp``).

    ``bc_loss`` is ``"mle"`` (the paper: maximise the demo actions' likelihood, log-std trained) or
    ``"mse"`` (the authors' code: MSE on normalised actions, log-std set to the demo actions' std).
    A random policy normalises observations around the start state (unit scale) and actions by
    ``random_action_scale`` × the velocity limits, with log-std ``random_init_log_std`` (the random
    NPG arm's initial exploration, tuned separately: docs/concepts.md, "The random baselines").
    """

    hidden: tuple[int, ...] = (32, 32)
    bc_loss: str = field(default="mle", metadata={"one_of": BC_LOSSES})
    bc_epochs: int = field(default=10, metadata={"positive": True, "at_most": 100_000})
    bc_lr: float = field(default=1e-3, metadata={"positive": True})
    bc_batch_size: int = field(default=64, metadata={"positive": True})
    init_log_std: float = 0.0
    min_log_std: float = -3.0
    random_action_scale: float = field(default=0.25, metadata={"positive": True})
    random_init_log_std: float = 0.5

    def check(self, prefix: str) -> None:
        if not self.hidden or min(self.hidden) < 1:
            raise TaskError(f"{prefix}.hidden: got {list(self.hidden)!r}; expected positive layer sizes")

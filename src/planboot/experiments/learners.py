"""Policy classes wired to their search algorithms, behind one small interface.

A learner owns a policy and the search that improves it; ``experiments.ppb.run_ppb`` drives it
through Algorithm 1 without knowing which it is. The interface is :class:`Learner`:

``init_policy(init, demos, seed)``
    FitPolicy (``init="planner"``: from the planner's demos) or a random policy (``"random"``).
``evaluate()``
    One noise-free episode of the current policy (:class:`~planboot.experiments.rollouts.Rollouts`).
``update(seed, init, iteration)``
    Rollout + UpdatePolicy: exploration episodes, then one step of the search.
``state_dict()`` / ``load_state_dict()``
    Everything the next update depends on, as plain numpy arrays (npz checkpoints).

Which learner a task's ``policy`` names, and the labels of each arm, are in ``planboot.registry``;
``planboot.register_learner`` adds one from user code, ``planboot.register_search`` a parameter
search for the DMP (:class:`ParameterSearch`, chosen by ``[search] algorithm``).

``DMPLearner``: one DMP per joint (fitted by the task's ``dmp.fit``, LWR by default), a parameter
search over weights, goals and τ (PI²-CMA by default); the same search from a random DMP, with its
own initial exploration. ``MLPLearner``: a Gaussian MLP, behaviour-cloned on the demos' (state,
action) pairs and improved by DAPG; NPG from a random MLP.

With ``[safety] learning = true`` both learn within the hardware's limits (``docs/robot.md``,
"Learning within the limits"): the DMP's rollouts are τ-stretched to pass ``[safety]``
(:meth:`DMPLearner.within_limits`; the stretched τ is written back into what the search is told),
the simulator rate-limits every command (``sim.limits``), and an executed motion that breaks the
limits is stopped by :func:`reflex`; each update's statistics count them (``safety_*``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np

from planboot._threads import one_blas_thread, one_torch_thread
from planboot.errors import ConfigError
from planboot.experiments.rollouts import (
    CONTEXTS,
    EXPLORATION,
    POLICY_INIT,
    TORCH_INIT,
    Rollouts,
    generator,
    task_for_seed,
)
from planboot.policies.contextual import ContextMap
from planboot.policies.dmp import DMP, DMPConfig
from planboot.registry import (  # noqa: F401 (labels: re-exported)
    DEFAULT_SEARCH,
    FITTED,
    POLICIES,
    SB3_INITS,
    SB3_LEARNER,
    SEARCHES,
    VARIED_ONLY,
    learner_class,
    load,
    method_label,
    method_labels,
    resolve,
)
from planboot.robot.export import executed_violations
from planboot.robot.feedback import MLPFeedback, run_feedback
from planboot.robot.safety import HEADROOM, SafetyLimits, accelerations, stretch
from planboot.search.contextual import ContextualPI2CMA
from planboot.search.pi2cma import PI2CMA, Block, PI2CMAConfig
from planboot.sim.env import PlanbootEnv, is_success
from planboot.sim.episode import EpisodicEnv, FaultPenalty, Trajectory
from planboot.tasks import variation
from planboot.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from planboot.planning.demo import DemoSet


@runtime_checkable
class Learner(Protocol):
    """A policy class and its search, as Algorithm 1 drives it (``experiments.ppb.run_ppb``).

    A learner is constructed as ``Learner(task, env)`` (a :class:`~planboot.tasks.spec.TaskSpec`
    and a :class:`~planboot.sim.env.PlanbootEnv`, whose actions are joint velocities in rad/s; a
    learner of whole trajectories, as the DMP's, also runs on any
    :class:`~planboot.sim.episode.EpisodicEnv`, a robot's) and
    registered with ``planboot.register_learner``. Every random draw must come from
    ``experiments.rollouts.generator(seed, init, purpose, iteration)`` so that a run resumed from a
    checkpoint continues exactly as an uninterrupted one.

    Attributes
    ----------
    rollouts_per_update : int
        Exploration episodes per update (the ``episodes`` column counts them).
    """

    rollouts_per_update: int

    def init_policy(self, init: str, demos: DemoSet | None, seed: int) -> None:
        """FitPolicy from ``demos`` (``init`` in ``registry.FITTED``) or a random policy."""

    def evaluate(self, on_step: Callable[[int], None] | None = None, contexts: list | None = None) -> Rollouts:
        """One noise-free episode of the current policy (its ``success``: the episode's
        ``Trajectory.success``, what the ``success`` column records); with ``contexts`` (a varied
        task's, ``tasks.variation``), one in each of those scenes."""

    def update(self, seed: int, init: str, iteration: int) -> dict:
        """Rollout + UpdatePolicy; returns the search's statistics (scalars go to updates/*.jsonl)."""

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything the next update depends on, as numpy arrays."""

    def load_state_dict(self, d: Mapping[str, np.ndarray]) -> None:
        """Restore :meth:`state_dict`."""


@runtime_checkable
class ParameterSearch(Protocol):
    """An ask/tell search over a policy's parameter vector θ (PI²-CMA; a plugin's CEM, ...).

    ``mean`` is the current θ (what is evaluated); ``ask(rng)`` draws the (K, P) parameter vectors
    of one update's exploration episodes; ``tell(thetas, costs)`` takes their (K, T) per-step
    costs (the negated rewards) and moves the distribution, returning its statistics.
    """

    mean: np.ndarray

    def ask(self, rng: np.random.Generator) -> np.ndarray: ...

    def tell(self, thetas: np.ndarray, costs: np.ndarray) -> dict: ...

    def state_dict(self) -> dict[str, np.ndarray]: ...

    def load_state_dict(self, d: Mapping[str, np.ndarray]) -> None: ...


@dataclass(frozen=True)
class SearchContext:
    """What a parameter search's factory is told (``registry.register_search``).

    ``rollouts``: exploration episodes per update; ``fitted``: whether θ0 was fitted to
    demonstrations (else it is a random policy's); ``settings``: the search's ``[name]`` table (its
    dataclass; None for a search without one); ``task``: the whole task; ``exploration(std)``: the
    initial per-block covariances the DMP learner gives PI²-CMA for a relative weight std (see
    :meth:`DMPLearner.exploration`), for a search that wants the same scaling."""

    rollouts: int
    fitted: bool
    settings: Any
    task: TaskSpec
    exploration: Callable[[float], tuple[list[Block], list[np.ndarray]]]


def pi2cma_search(theta0: np.ndarray, blocks: Mapping[str, slice], context: SearchContext) -> PI2CMA:
    """The built-in search: PI²-CMA with block-diagonal initial exploration (``[pi2cma]``)."""
    s = context.task.pi2cma
    blocks_, covs = context.exploration(s.weight_std if context.fitted else s.random_weight_std)
    cfg = PI2CMAConfig(
        n_rollouts=context.rollouts,
        eliteness=s.eliteness,
        covariance_floor=s.covariance_floor,
        covariance_ceiling=s.covariance_ceiling or math.inf,
    )  # 0: no ceiling
    return PI2CMA(theta0, covs, blocks_, cfg)


def reflex(tr: Trajectory, limits: SafetyLimits, task: TaskSpec, penalty: FaultPenalty) -> bool:
    """``[safety] learning``'s rule for the **executed** motion, a robot's reflex: where the arm's
    measured motion (``tr``'s ``q_R`` before each step and after the last, as ``planboot export``
    makes it a trajectory that ends at rest: ``robot.export.executed_violations``) first breaks
    ``limits`` at point ``p`` (a contact that stops the arm at once, an end still moving), the
    episode stops there: step ``min(p, N - 1)`` and every one after it score
    ``penalty`` (``sim.episode.FaultPenalty``), the object stays where it was, ``fault`` says why.
    An episode that failed already is left as it is. Returns whether the reflex fired (``tr``
    changed in place)."""
    if tr.fault is not None or tr.obs is None:
        return False
    n, d = len(tr.rewards), limits.lower.shape[0]
    final = tr.obs[-1, :d] if tr.q_robot_final is None else tr.q_robot_final
    found = executed_violations(limits, np.vstack([tr.obs[:, :d], final[None, :]]), task.control_dt)
    if not found:
        return False
    first = min(found, key=lambda v: (v.step, v.joint))
    m = min(first.step + 1, n)  # steps up to the one that made the point, which scores the penalty
    penalty.score(tr.rewards, m)
    tr.q_object[m:] = tr.q_object[m - 1]
    tr.fault, tr.n_valid = f"step {m - 1}: the reflex: {first}", m
    tr.success = bool(is_success(float(tr.q_object[-1]), task))
    return True


def dmp_config(task: TaskSpec) -> DMPConfig:
    """The DMP of a task's ``[dmp]`` table (its basis count and fit): what every learner that fits one uses."""
    return DMPConfig(n_basis=task.dmp.n_basis, fit_method=task.dmp.fit)


class DMPLearner:
    """A DMP policy improved by a parameter search (PI²-CMA by default) over its weights, goals and τ."""

    def __init__(self, task: TaskSpec, env: EpisodicEnv):
        self.task = task
        self.env = env
        self.config = dmp_config(task)
        self.dt = task.control_dt
        self.n_steps = task.n_steps
        self.gain = task.sim.tracking_gain
        self.rollouts_per_update = task.search.rollouts
        self.dmp: DMP | None = None
        self.search: PI2CMA | None = None
        # [safety] learning: the limits every rollout's stream is made to pass (within_limits)
        self.limits = SafetyLimits.from_task(task) if task.safety.learning else None

    # ---------------------------------------------------------------- FitPolicy
    def fit_policy(self, demos: DemoSet) -> DMP:
        """One DMP per joint fitted to the first demonstration (the paper: LWR, a single demo; of a
        varied task's, the task file's own scene's)."""
        if not demos.demos:
            raise ConfigError("demos", 0, "at least one demonstration")
        demo = demos.demos[0]
        if demo.report.get("context_index", 0) != 0:
            raise ConfigError("demos", "no demonstration of the task file's own scene", "the nominal scene's demo")
        return DMP.fit(demo.t - demo.t[0], demo.q, self.config)

    def random_policy(self, rng: np.random.Generator) -> DMP:
        """A random DMP: start at home, goal = home + N(0, σ_g²), weights ~ N(0, σ_w²), unit amplitude."""
        s = self.task.dmp
        home = np.asarray(self.task.robot.home, dtype=float)
        d = len(home)
        lo, hi = self.env.world_limits()
        goal = np.clip(home + rng.normal(0.0, s.random_goal_std, d), lo, hi)
        dmp = DMP.zeros(home, goal, s.random_tau, self.config)
        w = rng.normal(0.0, s.random_weight_std, (d, self.config.n_basis))
        theta = dmp.get_params()
        theta[: w.size] = w.ravel()
        return dmp.with_params(theta)

    def init_policy(self, init: str, demos: DemoSet | None, seed: int) -> None:
        one_blas_thread()  # PI²-CMA's matrices are 32 x 32: a second BLAS thread only waits (planboot._threads)
        if init in FITTED:
            self.dmp = self.fit_policy(demos)
        else:
            self.dmp = self.random_policy(generator(seed, init, POLICY_INIT))
        self.search = self.make_search(self.dmp, init in FITTED)

    def make_search(self, dmp: DMP, fitted: bool):
        """The task's ``[search] algorithm`` (PI²-CMA by default) over the DMP's parameters."""
        name = self.task.search.algorithm or DEFAULT_SEARCH
        entry = SEARCHES[name]
        settings = self.task.table(name) if entry.settings is not None else None
        context = SearchContext(
            self.task.search.rollouts, fitted, settings, self.task, lambda std: self.exploration(dmp, std)
        )
        return resolve(entry.factory)(dmp.get_params(), dmp.param_blocks(), context)

    def exploration(self, dmp: DMP, weight_std: float) -> tuple[list[Block], list[np.ndarray]]:
        """Block-diagonal initial exploration (weights per joint, goal, τ): the blocks and their covariances.

        Weight noise is ``weight_std · α_z β_z`` divided by each kernel's mean phase-weighted
        activation over the movement (normalised to 1 for the most active kernel), so that every
        kernel moves the trajectory by a similar amount; the goal's is ``[pi2cma] goal_std``, τ's
        ``tau_std`` × τ.
        """
        s = self.task.pi2cma
        blocks, covs = [], []
        n_move = max(2, int(round(dmp.tau / self.dt)))
        act = dmp.basis_activation_over_time(self.dt, n_move).mean(axis=0)
        scale = act.max() / np.maximum(act, 1e-6 * act.max())
        sig_w = weight_std * self.config.alpha_z * self.config.beta_z * scale
        for name, sl in dmp.param_blocks().items():
            if name.startswith("weights"):
                blocks.append(Block(name, sl, per_step=True))
                covs.append(np.diag(sig_w**2))
            elif name == "goal":
                blocks.append(Block(name, sl, per_step=False))
                covs.append(np.eye(sl.stop - sl.start) * s.goal_std**2)
            elif name == "tau":
                blocks.append(Block(name, sl, per_step=False))
                covs.append(np.eye(1) * (s.tau_std * dmp.tau) ** 2)
        return blocks, covs

    # ---------------------------------------------------------------- Rollout / UpdatePolicy
    def rollout(self, thetas: np.ndarray, on_step=None, contexts: list | None = None) -> Rollouts:
        """Execute K parameter vectors (K, P) in the env, one after the other (``env.run_trajectory``),
        each in its scene of ``contexts`` (K of them; None: the task file's own scene); with
        ``[safety] learning`` each as :meth:`within_limits` makes it."""
        return self._run(thetas, on_step, contexts)[0]

    def within_limits(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray, list]:
        """``[safety] learning``'s rule for a DMP, the **τ stretch**: each parameter vector of
        ``thetas`` (K, P) with its duration τ (clipped up to ``tau_min``, as every rollout clips it)
        multiplied by the smallest factor ``s >= 1`` whose stream (the desired positions and
        velocities over the horizon) passes the task's ``[safety]`` limits, its velocity and
        acceleration limits times ``HEADROOM`` (0.9, the rate limiter's: ``sim.limits``)
        (``robot.safety.stretch``); the shape is kept. Returns the executed vectors, the factors (K,)
        and, per vector, the violations left when no factor up to ``robot.safety.MAX_STRETCH``
        passes (then it is refused: not executed, scored by ``FaultPenalty`` from its first step).

        **Written back**: :meth:`update` tells the search the executed vectors (stretched τ), not
        the ones it drew, so its mean's τ moves to where the movements are feasible; the mean is
        executed through the same rule (:meth:`evaluate`, :meth:`current_policy`: what is exported)."""
        thetas = np.array(np.atleast_2d(thetas), dtype=float)
        k = len(thetas)
        scales, left = np.ones(k), [[] for _ in range(k)]
        if self.limits is None:
            return thetas, scales, left
        thetas[:, -1] = np.maximum(thetas[:, -1], self.config.tau_min)
        for i in range(k):

            def stream(factors, theta=thetas[i]):
                batch = np.repeat(theta[None, :], len(factors), axis=0)
                batch[:, -1] = theta[-1] * factors
                y, yd, _ = self.dmp.rollout_params(batch, self.dt, self.n_steps)
                return y, yd

            scales[i], left[i] = stretch(self.limits.scaled(HEADROOM), stream)
            thetas[i, -1] *= scales[i]
        return thetas, scales, left

    def _run(self, thetas: np.ndarray, on_step=None, contexts: list | None = None) -> tuple[Rollouts, np.ndarray, dict]:
        """:meth:`rollout`, with the vectors executed and, with ``[safety] learning``, the
        statistics of the rule (``safety_*``: rollouts stretched and refused, the largest factor,
        the streams' peak velocity and acceleration over their limits)."""
        thetas, scales, left = self.within_limits(thetas)
        y, yd, _ = self.dmp.rollout_params(thetas, self.dt, self.n_steps)
        k = len(thetas)
        costs = np.empty((k, self.n_steps))
        finals = np.empty(k)
        left_rest, success, faults, reflexes = [], [], 0, 0
        for i in range(k):
            if left[i]:  # refused: nothing executed, the idle reward throughout (as a robot refuses it)
                rewards = np.empty(self.n_steps)
                FaultPenalty(self.env.idle_reward).score(rewards, 0)
                start = float(self.task.object.start)
                tr = Trajectory(None, None, rewards, np.full(self.n_steps, start), None, str(left[i][0]), 0)
                tr.success = bool(is_success(start, self.task))
            else:
                start = None if contexts is None else {"context": contexts[i]}
                tr = self.env.run_trajectory(y[i], yd[i], self.gain, start, on_step=on_step)
                faults += tr.fault is not None
                if self.limits is not None:
                    reflexes += reflex(tr, self.limits, self.task, FaultPenalty(self.env.idle_reward))
            costs[i] = -tr.rewards
            finals[i] = tr.q_object[-1]
            left_rest.append(tr.left_rest)
            success.append(tr.success)
        stats = {}
        if self.limits is not None:
            limiter = self.env.limiter  # the simulator's (a robot limits on its side: None)
            stats = limiter.take_counts() if limiter is not None else {}
            lim = self.limits
            times = np.arange(self.n_steps) * self.dt
            stats |= {
                "safety_scaled": int(np.sum(scales > 1.0)),
                "safety_refused": int(sum(bool(f) for f in left)),
                "safety_reflex": reflexes,
                "safety_scale_max": float(scales.max()),
                "safety_peak_velocity": float(max(np.max(np.abs(v) / lim.velocity) for v in yd)),
                "safety_peak_acceleration": float(
                    max(np.max(np.abs(accelerations(v, times)) / lim.acceleration) for v in yd)
                ),
            }
        return Rollouts(costs, -costs.sum(axis=1), finals, left_rest, success, faults), thetas, stats

    def current_policy(self) -> DMP:
        """The policy being evaluated: the DMP with the search's mean parameters (with ``[safety]
        learning``, as executed: its τ stretched, :meth:`within_limits`)."""
        return self.dmp.with_params(self.within_limits(self.search.mean)[0][0])

    def evaluate(self, on_step=None, contexts: list | None = None) -> Rollouts:
        """One noise-free episode of the search mean (in each of ``contexts``); ``on_step(step)``
        after each step."""
        if contexts is None:
            return self.rollout(self.search.mean[None, :], on_step)
        return self.rollout(np.repeat(self.search.mean[None, :], len(contexts), axis=0), on_step, contexts)

    def update(self, seed: int, init: str, iteration: int) -> dict:
        thetas = self.search.ask(generator(seed, init, EXPLORATION, iteration))
        ro, executed, safety = self._run(thetas)
        stats = self.search.tell(executed, ro.costs)
        stats["faults"] = ro.faults
        stats.update(safety)
        return stats

    # ---------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, np.ndarray]:
        return dict(self.search.state_dict())

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        self.search.load_state_dict(d)


class ContextualDMPLearner(DMPLearner):
    """A DMP whose parameters are a linear map of the scene's context (``policies.contextual``),
    improved by contextual PI²-CMA (``search.contextual``), each exploration rollout in a fresh
    context: the learner of a varied task's ``planner`` and ``random`` arms (``policy = "dmp"``).

    FitPolicy fits one DMP per kept demonstration (one per planned scene), all with the first's
    forcing amplitudes (so that a weight means the same in each), and regresses their parameters on
    the scenes' features; the random arm's map starts as one random DMP with zero slopes."""

    def init_policy(self, init: str, demos: DemoSet | None, seed: int) -> None:
        one_blas_thread()
        v = self.task.variation
        slots = variation.feature_slots(v)
        low, high = np.array([s[2] for s in slots]), np.array([s[3] for s in slots])
        if init in FITTED:
            if not demos.demos:
                raise ConfigError("demos", 0, "at least one demonstration")
            fits = [DMP.fit(d.t - d.t[0], d.q, self.config) for d in demos.demos]
            base = fits[0]
            thetas = np.array([self._in_amplitude(f, base.amplitude).get_params() for f in fits])
            feats = np.array([variation.features(v, d.report.get("context") or {}) for d in demos.demos])
            cmap = ContextMap.for_ranges(base.get_params(), low, high).fit(thetas, feats)
        else:
            base = self.random_policy(generator(seed, init, POLICY_INIT))
            cmap = ContextMap.for_ranges(base.get_params(), low, high)
        self.dmp = base
        inner = self.make_search(base, init in FITTED)
        if not isinstance(inner, PI2CMA):
            raise ConfigError(
                "search.algorithm", self.task.search.algorithm, "pi2cma (a varied task's DMP: contextual PI²-CMA)"
            )
        self.search = ContextualPI2CMA(cmap, inner)

    @staticmethod
    def _in_amplitude(dmp: DMP, amplitude: np.ndarray) -> DMP:
        """The same DMP with forcing amplitudes ``amplitude`` (its weights rescaled: the same forcing term)."""
        w = dmp.weights * (dmp.amplitude / amplitude)[:, None]
        return DMP(dmp.config, dmp.y0, dmp.goal, dmp.tau, w, amplitude)

    def context_features(self, contexts: list) -> np.ndarray:
        """(K, n) the features of K contexts (``tasks.variation.features``)."""
        return np.array([variation.features(self.task.variation, c) for c in contexts])

    def current_policy(self) -> DMP:
        """The DMP of the task file's own scene."""
        nominal = variation.nominal(self.task.variation, self.task)
        return self.dmp.with_params(self.search.map.params(self.context_features([nominal]))[0])

    def evaluate(self, on_step=None, contexts: list | None = None) -> Rollouts:
        """One noise-free episode of θ(c) in each of ``contexts`` (default: the task file's scene)."""
        contexts = [variation.nominal(self.task.variation, self.task)] if contexts is None else contexts
        return self.rollout(self.search.map.params(self.context_features(contexts)), on_step, contexts)

    def update(self, seed: int, init: str, iteration: int) -> dict:
        """Rollout in K fresh contexts (drawn from the run seed) + contextual PI²-CMA's update."""
        k = self.search.n_rollouts
        contexts = variation.draw_many(self.task.variation, generator(seed, init, CONTEXTS, iteration), k)
        phi = self.search.map.features(self.context_features(contexts))
        thetas = self.search.ask(generator(seed, init, EXPLORATION, iteration), phi)
        # what ran (with [safety] learning: τ stretched, DMPLearner.within_limits) is what the search is told
        ro, executed, safety = self._run(thetas, contexts=contexts)
        stats = self.search.tell(executed, phi, ro.costs)
        stats["faults"] = ro.faults
        stats.update(safety)
        return stats


class MLPLearner:
    """A Gaussian MLP: BC on the demos then DAPG (planner init), or NPG from random (random init).

    On a varied task (``tasks.variation``) the scene's features end the observation, and each
    exploration episode runs in a fresh scene drawn from the run seed (``varied_rollouts``; the
    ``planner-fixed`` arm, the paper's method on the task file's scene, stays in that scene)."""

    varied_rollouts = False  # exploration episodes each in a fresh scene (set by init_policy)

    limits: SafetyLimits | None = None  # [safety] learning's limits (the reflex); None: not learned within them

    def __init__(self, task: TaskSpec, env: PlanbootEnv):
        self.task = task
        self.env = env
        self.rollouts_per_update = task.search.rollouts
        self.policy = None
        self.search = None
        self.bc_report: dict = {}
        # [safety] learning: the executed motion's reflex (reflex); the env rate-limits the commands
        self.limits = SafetyLimits.from_task(task) if task.safety.learning else None

    def _torch_generator(self, seed: int, init: str, which: int):
        import torch

        g = torch.Generator()
        g.manual_seed(int(generator(seed, init, TORCH_INIT, which).integers(2**62)))
        return g

    def init_policy(self, init: str, demos: DemoSet | None, seed: int) -> None:
        from planboot.policies.mlp import GaussianMLP  # heavy: torch
        from planboot.search.dapg import DAPG, DAPGConfig  # heavy: torch
        from planboot.search.npg import NPG, NPGConfig  # heavy: torch

        # The networks are tiny: one thread is faster than several, and it keeps every reduction in
        # one order, so the numbers do not depend on how many cores the machine (or worker) has.
        one_torch_thread()
        one_blas_thread()  # numpy's too (planboot._threads)
        m, n = self.task.mlp, self.task.npg
        self.varied_rollouts = self.task.variation.varied and init != "planner-fixed"
        obs_dim = self.env.observation_space.shape[0]
        common = dict(step_size=n.step_size, gamma=n.gamma, gae_lambda=n.gae_lambda, min_log_std=m.min_log_std)
        value_gen = self._torch_generator(seed, init, 1)
        if init in FITTED:
            self.policy, self.bc_report = self.behaviour_cloned(demos, seed, init)
            cfg = DAPGConfig(**common, lam0=n.dapg_lambda0, lam1=n.dapg_lambda1, weighting=n.dapg_weighting)
            self.search = DAPG(self.policy, demos.obs, demos.actions, cfg, value_generator=value_gen)
        else:
            self.policy = GaussianMLP(
                obs_dim,
                self.env.n_joints,
                m.hidden,
                init_log_std=m.random_init_log_std,
                min_log_std=m.min_log_std,
                generator=self._torch_generator(seed, init, 0),
            )
            # a varied task's context features: centred and scaled by their ranges (tasks.variation)
            slots = variation.feature_slots(self.task.variation)
            centre = [0.5 * (lo + hi) for _, _, lo, hi in slots]
            half = [max(0.5 * (hi - lo), 1e-9) for _, _, lo, hi in slots]
            start = np.r_[np.asarray(self.task.robot.home, dtype=float), self.task.object.start, centre]
            std = np.r_[np.ones(obs_dim - len(slots)), half]
            act_std = m.random_action_scale * self.env.velocity_limits
            self.policy.set_normalization(start, std, np.zeros(self.env.n_joints), act_std)
            self.search = NPG(self.policy, NPGConfig(**common), value_generator=value_gen)

    def behaviour_cloned(self, demos: DemoSet | None, seed: int, init: str = "planner"):
        """FitPolicy: a Gaussian MLP behaviour-cloned on the demos' (state, action) pairs, from
        ``init``'s generators (the clone of the planner arm is the same whoever asks: DAPG's arm, or
        ``planner → BC → SB3 PPO``); returns it and BC's report."""
        from planboot.policies.mlp import GaussianMLP, behaviour_clone  # heavy: torch

        one_torch_thread()  # (see init_policy)
        if demos is None or len(demos.obs) == 0:
            raise ConfigError("demos", 0, f"demonstration (state, action) pairs for init {init!r}")
        m = self.task.mlp
        policy = GaussianMLP(
            self.env.observation_space.shape[0],
            self.env.n_joints,
            m.hidden,
            init_log_std=m.init_log_std,
            min_log_std=m.min_log_std,
            generator=self._torch_generator(seed, init, 0),
        )
        report = behaviour_clone(
            policy,
            demos.obs,
            demos.actions,
            epochs=m.bc_epochs,
            batch_size=m.bc_batch_size,
            lr=m.bc_lr,
            loss=m.bc_loss,
            generator=self._torch_generator(seed, init, 2),
        )
        return policy, report

    def current_policy(self):
        """The Gaussian MLP being improved (``policies.mlp.GaussianMLP``)."""
        return self.policy

    def feedback_policy(self):
        """The policy as it is now, for an env to run (``robot.feedback``: on a robot, exported)."""
        return MLPFeedback(self.policy)

    def evaluate(self, on_step=None, contexts: list | None = None) -> Rollouts:
        """One episode of the policy's mean action (in each of ``contexts``, a varied task's scenes:
        their features end the observation); ``on_step(step)`` after each step."""
        starts = [None] if contexts is None else [{"context": c} for c in contexts]
        trs = []
        for st in starts:
            tr = run_feedback(self.env, self.feedback_policy(), on_step=on_step, start=st)
            if self.limits is not None:
                reflex(tr, self.limits, self.task, self.env.penalty)
            trs.append(tr)
        return Rollouts(
            np.array([-tr.rewards for tr in trs]),
            np.array([tr.rewards.sum() for tr in trs]),
            np.array([tr.q_object[-1] for tr in trs]),
            [tr.left_rest for tr in trs],
            [tr.success for tr in trs],
        )

    def update(self, seed: int, init: str, iteration: int) -> dict:
        rng = generator(seed, init, EXPLORATION, iteration)
        contexts = (
            variation.draw_many(
                self.task.variation, generator(seed, init, CONTEXTS, iteration), self.rollouts_per_update
            )
            if self.varied_rollouts
            else [None] * self.rollouts_per_update
        )
        paths, faults, reflexes = [], 0, 0
        limiter = self.env.limiter  # [safety] learning's rate limiter (sim.limits), or None
        if limiter is not None:
            limiter.take_counts()  # count this update's episodes only
        for ctx in contexts:
            # every episode runs the whole horizon, so NPG's default time feature t / T is exact.
            # The actor is the policy's forward pass for one observation without the module's
            # per-call overhead (the same numbers); asked for per episode, it is the cached one
            # while the parameters are unchanged and a fresh one after they changed.
            # (a robot runs the exported policy on the noise drawn from rng: robot.feedback.run_feedback)
            start = None if ctx is None else {"context": ctx}
            tr = run_feedback(self.env, self.feedback_policy(), rng, start=start)
            faults += tr.fault is not None
            if self.limits is not None:
                reflexes += reflex(tr, self.limits, self.task, self.env.penalty)
            m = tr.n_valid
            if m == len(tr.rewards):
                paths.append({"observations": tr.obs, "actions": tr.actions, "rewards": tr.rewards})
            else:  # a failed simulation: the path ends there, its last reward carrying the penalty
                paths.append(
                    {
                        "observations": tr.obs[:m],
                        "actions": tr.actions[:m],
                        "rewards": FaultPenalty.fold(tr.rewards, m),
                        "t_frac": np.arange(m) / len(tr.rewards),
                    }
                )
        stats = self.search.update(paths)
        stats["faults"] = faults
        if limiter is not None:
            stats.update(limiter.take_counts())
            stats["safety_reflex"] = reflexes
        return stats

    def state_dict(self) -> dict[str, np.ndarray]:
        return {k: v.detach().cpu().numpy() for k, v in self.search.state_dict().items()}

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        import torch

        self.search.load_state_dict({k: torch.as_tensor(v) for k, v in d.items()})


class ReplanLearner:
    """The planner alone (the ``replan`` arm of a varied task): no learning. Every evaluation scene
    is planned anew (Algorithm 2 on the planner's model moved there, the run seed's planning seed)
    and its first demo executed: as a DMP fitted to it (``policy = "dmp"``: what the planner arm
    starts from) or, for another policy class, tracked by the tracking controller (what BC clones).
    A scene that cannot be planned is an episode of standing still. The planning time of each
    episode is in its ``Rollouts.planning_seconds``."""

    rollouts_per_update = 0

    def __init__(self, task: TaskSpec, env: EpisodicEnv):
        self.task = task
        self.env = env
        self.seed = 0

    def init_policy(self, init: str, demos: DemoSet | None, seed: int) -> None:
        one_blas_thread()
        self.seed = seed

    def episode(self, ctx: dict, on_step=None):
        """(trajectory, planning seconds) of one scene."""
        import time

        from planboot import suites
        from planboot.errors import PlanningError
        from planboot.experiments.rollouts import demo_transitions
        from planboot.planning.demos import initial_mp_demos

        seeded = task_for_seed(self.task, self.seed)  # the run seed's planning seed, as the planner arm's
        t0 = time.perf_counter()
        try:
            demos, _ = initial_mp_demos(
                variation.task_at(dataclasses.replace(seeded, demos=dataclasses.replace(seeded.demos, n=1)), ctx),
                log=None,
                world=suites.of(self.task),
            )
        except PlanningError:
            demos = []
        seconds = time.perf_counter() - t0
        start = {"context": ctx}
        if not demos:
            return self.env.run_velocities(np.zeros((self.env.max_steps, self.env.n_joints)), start, on_step), seconds
        demo = demos[0]
        if self.task.policy == "dmp":
            dmp = DMP.fit(demo.t - demo.t[0], demo.q, dmp_config(self.task))
            y, yd, _ = dmp.rollout_params(dmp.get_params()[None, :], self.task.control_dt, self.task.n_steps)
            return self.env.run_trajectory(y[0], yd[0], self.task.sim.tracking_gain, start, on_step), seconds
        demo.report["context"] = ctx
        return demo_transitions(self.env, demo, self.task.sim.tracking_gain, on_step), seconds

    def evaluate(self, on_step=None, contexts: list | None = None) -> Rollouts:
        """One planned episode in each of ``contexts`` (default: the task file's scene)."""
        contexts = [variation.nominal(self.task.variation, self.task)] if contexts is None else contexts
        trs, seconds = zip(*(self.episode(c, on_step) for c in contexts))
        return Rollouts(
            np.array([-t.rewards for t in trs]),
            np.array([t.rewards.sum() for t in trs]),
            np.array([t.q_object[-1] for t in trs]),
            [t.left_rest for t in trs],
            [t.success for t in trs],
            sum(t.fault is not None for t in trs),
            list(seconds),
        )

    def update(self, seed: int, init: str, iteration: int) -> dict:
        raise ConfigError("replan", "an update", "no updates: the replan arm plans every scene and does not learn")

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"seed": np.array(self.seed)}

    def load_state_dict(self, d) -> None:
        self.seed = int(np.asarray(d["seed"]))


def make_learner(task: TaskSpec, env: PlanbootEnv, init: str | None = None, settings: dict | None = None):
    """The learner of arm ``init``: an SB3 baseline's (``registry.SB3_INITS``; ``settings``: its
    hyperparameters as the run's config.json records them); a varied task's (``tasks.variation``)
    ``replan`` arm's; else the task's policy class's (``registry.POLICIES``: its ``contextual``
    learner for a varied task's planner and random arms, where it has one)."""
    if init in SB3_INITS:
        return load(SB3_LEARNER)(task, env, init, settings)
    if init in VARIED_ONLY and not task.variation.varied:
        raise ConfigError("init", init, "an arm of a task with [variation] (a task of one scene has planner, random)")
    if init == "replan":
        return ReplanLearner(task, env)
    entry = POLICIES.get(task.policy)
    if task.variation.varied and init != "planner-fixed" and entry is not None and entry.contextual is not None:
        learner = resolve(entry.contextual)(task, env)
    else:
        learner = learner_class(task.policy)(task, env)
    if not isinstance(learner, Learner):
        missing = [
            m
            for m in ("rollouts_per_update", "init_policy", "evaluate", "update", "state_dict", "load_state_dict")
            if not hasattr(learner, m)
        ]
        raise ConfigError(
            f"learner {task.policy!r}",
            type(learner).__name__,
            f"a class with the Learner protocol (missing: {', '.join(missing)})",
        )
    return learner

"""Algorithm 1 of the paper, PPB (Planning for Policy Bootstrapping), for DMP policies and PI²-CMA.

    D <- InitialMPDemos(C_R, f_R⁻¹, C_O, f_O, q_O*)        (planning.demos, done once per task)
    θ <- FitPolicy(D)                                     (LWR fit of a DMP; or a random DMP)
    for e in 0..E:
        T_1..T_K <- Rollout(π, θ + ε_k)                   (K exploration rollouts in the env)
        θ <- UpdatePolicy(T_1..T_K, θ)                    (PI²-CMA)

This module wires a policy class that knows nothing of PyBullet (``policies.dmp``) to a search that
knows nothing of robots (``search.pi2cma``) through the env. A DMP sample is executed as joint
velocity commands with a tracking term on the DMP's position: a_t = ẏ_dmp(t) + k (y_dmp(t) − q_R(t)).

Every random draw comes from a generator derived from (run seed, init, purpose, iteration), so a run
resumed from a checkpoint at iteration i continues exactly as an uninterrupted one would, whatever
the executor or worker count.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from planboot.errors import ConfigError
from planboot.policies.dmp import DMP, DMPConfig
from planboot.search.pi2cma import PI2CMA, Block, PI2CMAConfig
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from planboot.planning.demos import Demo

INITS = ("planner", "random")
_INIT_IDS = {"planner": 0, "random": 1}


def generator(seed: int, init: str, purpose: int, iteration: int = 0) -> np.random.Generator:
    """The one way this module makes randomness: a Generator keyed by what it is for."""
    return np.random.default_rng([int(seed), _INIT_IDS[init], purpose, int(iteration)])


@dataclass
class Rollouts:
    """Results of executing K parameter vectors."""

    costs: np.ndarray  # (K, N) per-step costs = -r_t
    returns: np.ndarray  # (K,)
    object_final: np.ndarray  # (K,)


@dataclass
class Trajectory:
    """What one episode recorded: obs[i] is seen before actions[i]; rewards[i], q_object[i] after."""

    obs: np.ndarray  # (N, n_obs)
    actions: np.ndarray  # (N, d), the clipped actions the robot was sent
    rewards: np.ndarray  # (N,)
    q_object: np.ndarray  # (N,)


def track(env: PlanbootEnv, y: np.ndarray, yd: np.ndarray, gain: float, start: dict | None = None) -> Trajectory:
    """Track one desired joint trajectory (N, d) in ``env``: a_t = ẏ(t) + k (y(t) − q_R(t)).

    ``start`` are reset options (``q_robot``, ``q_object``) for an episode that does not begin at
    the task's start state (a demo planned from a perturbed start).
    """
    obs, _ = env.reset(options=start)
    d = env.n_joints
    n = len(y)
    out = Trajectory(np.empty((n, len(obs))), np.empty((n, d)), np.empty(n), np.empty(n))
    lim = env.velocity_limits
    for i in range(n):
        out.obs[i] = obs
        a = np.clip(yd[i] + gain * (y[i] - obs[:d]), -lim, lim)
        obs, out.rewards[i], _, _, _ = env.step(a)
        out.actions[i] = a
        out.q_object[i] = obs[d]
    return out


def execute(env: PlanbootEnv, y: np.ndarray, yd: np.ndarray, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """Track ``y`` from the task's start; per-step rewards (N,) and object values (N,)."""
    tr = track(env, y, yd, gain)
    return tr.rewards, tr.q_object


def demo_transitions(env: PlanbootEnv, demo: "Demo", gain: float) -> Trajectory:
    """Execute a demo in the simulator from its own start state and record (state, action) pairs.

    The demo is sampled at the control rate over the env's horizon and tracked with the same
    controller the DMP policies use; what the robot was actually sent is the demo's action.
    """
    times = np.arange(env.max_steps) * env.dt
    y, yd = demo.sample(times)
    return track(env, y, yd, gain, start={"q_robot": demo.q[0]})


def idle_return(env: PlanbootEnv) -> float:
    """R_idle: return of the zero-velocity policy from the start (the normaliser)."""
    env.reset()
    zero = np.zeros(env.n_joints)
    total = 0.0
    for _ in range(env.max_steps):
        total += env.step(zero)[1]
    return total


def normalized_return(ret: float, r_idle: float) -> float:
    """1 − R / R_idle: 0 = no better than standing still, 1 = at the goal at once with no effort."""
    return 1.0 - ret / r_idle


def is_success(q_final: float, task: TaskSpec) -> bool:
    """The object ended within 10 % of the start-to-goal distance of its goal."""
    o = task.object
    return abs(o.goal - q_final) <= 0.1 * abs(o.goal - o.start)


class DMPLearner:
    """A DMP policy improved by PI²-CMA over its weights, goals and duration τ."""

    def __init__(self, task: TaskSpec, env: PlanbootEnv):
        self.task = task
        self.env = env
        self.config = DMPConfig(n_basis=task.dmp.n_basis)
        self.dt = task.control_dt
        self.n_steps = task.n_steps
        self.gain = task.sim.tracking_gain

    # ---------------------------------------------------------------- FitPolicy
    def fit_policy(self, demos: list[Demo]) -> DMP:
        """LWR fit of one DMP per joint to the (first) demonstration (paper: a single demo)."""
        if not demos:
            raise ConfigError("demos", demos, "at least one demonstration")
        demo = demos[0]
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

    # ---------------------------------------------------------------- search
    def make_search(self, dmp: DMP) -> PI2CMA:
        """PI²-CMA with block-diagonal initial exploration (weights per joint, goal, τ).

        Weight noise is ``weight_std · α_z β_z`` divided by each kernel's mean phase-weighted
        activation over the movement (normalised to 1 for the most active kernel), so that every
        kernel moves the trajectory by a similar amount.
        """
        s = self.task.search
        blocks = []
        covs = []
        n_move = max(2, int(round(dmp.tau / self.dt)))
        act = dmp.basis_activation_over_time(self.dt, n_move).mean(axis=0)
        scale = act.max() / np.maximum(act, 1e-6 * act.max())
        sig_w = s.weight_std * self.config.alpha_z * self.config.beta_z * scale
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
        cfg = PI2CMAConfig(n_rollouts=s.rollouts, eliteness=s.eliteness, covariance_floor=s.covariance_floor)
        return PI2CMA(dmp.get_params(), covs, blocks, cfg)

    # ---------------------------------------------------------------- Rollout
    def rollout(self, dmp: DMP, thetas: np.ndarray) -> Rollouts:
        """Execute K parameter vectors (K, P) in the env, one after the other."""
        thetas = np.atleast_2d(thetas)
        y, yd, _ = dmp.rollout_params(thetas, self.dt, self.n_steps)
        k = len(thetas)
        costs = np.empty((k, self.n_steps))
        finals = np.empty(k)
        for i in range(k):
            rewards, q_object = execute(self.env, y[i], yd[i], self.gain)
            costs[i] = -rewards
            finals[i] = q_object[-1]
        return Rollouts(costs, -costs.sum(axis=1), finals)


@dataclass
class IterationResult:
    iteration: int
    episodes: int
    ret: float
    normalized_return: float
    success: bool
    object_final: float


def run_ppb(
    task: TaskSpec,
    init: str,
    seed: int,
    iterations: int,
    demos: list[Demo] | None,
    *,
    env: PlanbootEnv | None = None,
    resume: Callable[[], tuple[int, dict] | None] | None = None,
    on_iteration: Callable[[IterationResult, dict], None] | None = None,
) -> list[IterationResult]:
    """Algorithm 1 for one (init, seed): evaluate, then update, ``iterations`` times.

    ``on_iteration(result, checkpoint)`` is called after each evaluation with the search state to
    store. ``resume()`` may return ``(iteration, checkpoint)`` of the last stored iteration: the run
    then continues after it without redoing anything.
    """
    if init not in INITS:
        raise ConfigError("init", init, f"one of {', '.join(INITS)}")
    own_env = env is None
    env = PlanbootEnv(task) if env is None else env
    try:
        learner = DMPLearner(task, env)
        r_idle = idle_return(env)
        if init == "planner":
            if not demos:
                raise ConfigError("demos", demos, "a planner demonstration for init 'planner'")
            dmp = learner.fit_policy(demos)
        else:
            dmp = learner.random_policy(generator(seed, init, purpose=0))
        search = learner.make_search(dmp)
        k = task.search.rollouts
        start = 0
        results: list[IterationResult] = []
        state = resume() if resume is not None else None
        if state is not None:
            last, ckpt = state
            search.load_state_dict({k_[7:]: v for k_, v in ckpt.items() if k_.startswith("search_")})
            start = last + 1
            # replay the update that followed the stored evaluation
            _update(learner, dmp, search, seed, init, last)
        for it in range(start, iterations + 1):
            ev = learner.rollout(dmp, search.mean[None, :])
            res = IterationResult(
                iteration=it,
                episodes=it * (k + 1) + 1,
                ret=float(ev.returns[0]),
                normalized_return=normalized_return(float(ev.returns[0]), r_idle),
                success=is_success(float(ev.object_final[0]), task),
                object_final=float(ev.object_final[0]),
            )
            results.append(res)
            if on_iteration is not None:
                on_iteration(res, {f"search_{k_}": v for k_, v in search.state_dict().items()})
            if it == iterations:
                break
            _update(learner, dmp, search, seed, init, it)
        return results
    finally:
        if own_env:
            env.close()


def _update(learner: DMPLearner, dmp: DMP, search: PI2CMA, seed: int, init: str, iteration: int) -> dict:
    """UpdatePolicy: K exploration rollouts around the mean, then the PI²-CMA update."""
    thetas = search.ask(generator(seed, init, purpose=1, iteration=iteration))
    ro = learner.rollout(dmp, thetas)
    return search.tell(thetas, ro.costs)


def replay_demo(task: TaskSpec, demo: "Demo", gui: bool = False) -> dict:
    """Execute a demo in the simulator with the env's tracking controller, by contact alone.

    The demo is sampled at the control rate and tracked as a_t = q̇_demo(t) + k (q_demo(t) − q_R(t))
    for the whole horizon (the robot holds the demo's last configuration afterwards).
    """
    env = PlanbootEnv(task, gui=gui)
    try:
        r_idle = idle_return(env)
        times = np.arange(task.n_steps) * task.control_dt
        y, yd = demo.sample(times)
        rewards, q_obj = execute(env, y, yd, task.sim.tracking_gain)
        total = float(rewards.sum())
        o = task.object
        span = o.goal - o.start
        return {
            "object_final": float(q_obj[-1]),
            "fraction_of_goal": float((q_obj[-1] - o.start) / span),
            "object_max_fraction": float(np.max((q_obj - o.start) / span)),
            "return": total,
            "normalized_return": normalized_return(total, r_idle),
            "object_trajectory": q_obj,
        }
    finally:
        env.close()

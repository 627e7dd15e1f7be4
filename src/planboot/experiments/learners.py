"""Policy classes wired to their search algorithms, behind one small interface.

A learner owns a policy and the search that improves it; ``experiments.ppb.run_ppb`` drives it
through Algorithm 1 without knowing which it is:

``init_policy(init, demos, seed)``
    FitPolicy (``init="planner"``: from the planner's demos) or a random policy (``"random"``).
``evaluate()``
    One noise-free episode of the current policy (:class:`~planboot.experiments.rollouts.Rollouts`).
``update(seed, init, iteration)``
    Rollout + UpdatePolicy: exploration episodes, then one step of the search.
``state_dict()`` / ``load_state_dict()``
    Everything the next update depends on, as plain numpy arrays (npz checkpoints).

Which learner a task's ``policy`` names, and the labels of each arm, are in ``planboot.registry``.

``DMPLearner``: one DMP per joint (fitted by the task's ``dmp.fit``, LWR by default), PI²-CMA over
weights, goals and τ; the same search from a random DMP, with its own initial exploration. ``MLPLearner``: a Gaussian MLP, behaviour-cloned on the demos' (state, action) pairs and
improved by DAPG; NPG from a random MLP.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from planboot._threads import one_blas_thread
from planboot.errors import ConfigError
from planboot.experiments.rollouts import (
    EXPLORATION, POLICY_INIT, TORCH_INIT, Rollouts, generator, run_policy, track,
)
from planboot.policies.dmp import DMP, DMPConfig
from planboot.registry import FITTED, learner_class, method_label, method_labels  # noqa: F401 (labels: re-exported)
from planboot.search.pi2cma import PI2CMA, Block, PI2CMAConfig
from planboot.sim.env import PlanbootEnv
from planboot.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from planboot.planning.demos import DemoSet


class DMPLearner:
    """A DMP policy improved by PI²-CMA over its weights, goals and duration τ."""

    def __init__(self, task: TaskSpec, env: PlanbootEnv):
        self.task = task
        self.env = env
        self.config = DMPConfig(n_basis=task.dmp.n_basis, fit_method=task.dmp.fit)
        self.dt = task.control_dt
        self.n_steps = task.n_steps
        self.gain = task.sim.tracking_gain
        self.rollouts_per_update = task.search.rollouts
        self.dmp: DMP | None = None
        self.search: PI2CMA | None = None

    # ---------------------------------------------------------------- FitPolicy
    def fit_policy(self, demos: "DemoSet") -> DMP:
        """One DMP per joint fitted to the first demonstration (the paper: LWR, a single demo)."""
        if not demos.demos:
            raise ConfigError("demos", 0, "at least one demonstration")
        demo = demos.demos[0]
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

    def init_policy(self, init: str, demos: "DemoSet | None", seed: int) -> None:
        one_blas_thread()  # PI²-CMA's matrices are 32 x 32: a second BLAS thread only waits (planboot._threads)
        if init in FITTED:
            self.dmp = self.fit_policy(demos)
        else:
            self.dmp = self.random_policy(generator(seed, init, POLICY_INIT))
        s = self.task.search
        self.search = self.make_search(self.dmp, s.weight_std if init in FITTED else s.random_weight_std)

    def make_search(self, dmp: DMP, weight_std: float) -> PI2CMA:
        """PI²-CMA with block-diagonal initial exploration (weights per joint, goal, τ).

        Weight noise is ``weight_std · α_z β_z`` divided by each kernel's mean phase-weighted
        activation over the movement (normalised to 1 for the most active kernel), so that every
        kernel moves the trajectory by a similar amount.
        """
        s = self.task.search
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
        cfg = PI2CMAConfig(n_rollouts=s.rollouts, eliteness=s.eliteness, covariance_floor=s.covariance_floor,
                           covariance_ceiling=s.covariance_ceiling or math.inf)  # 0: no ceiling
        return PI2CMA(dmp.get_params(), covs, blocks, cfg)

    # ---------------------------------------------------------------- Rollout / UpdatePolicy
    def rollout(self, thetas: np.ndarray, on_step=None) -> Rollouts:
        """Execute K parameter vectors (K, P) in the env, one after the other."""
        thetas = np.atleast_2d(thetas)
        y, yd, _ = self.dmp.rollout_params(thetas, self.dt, self.n_steps)
        k = len(thetas)
        costs = np.empty((k, self.n_steps))
        finals = np.empty(k)
        left, faults = [], 0
        for i in range(k):
            tr = track(self.env, y[i], yd[i], self.gain, on_step=on_step)
            costs[i] = -tr.rewards
            finals[i] = tr.q_object[-1]
            left.append(tr.left_rest)
            faults += tr.fault is not None
        return Rollouts(costs, -costs.sum(axis=1), finals, left, faults)

    def evaluate(self, on_step=None) -> Rollouts:
        """One noise-free episode of the search mean; ``on_step(step)`` after each step."""
        return self.rollout(self.search.mean[None, :], on_step)

    def update(self, seed: int, init: str, iteration: int) -> dict:
        thetas = self.search.ask(generator(seed, init, EXPLORATION, iteration))
        ro = self.rollout(thetas)
        stats = self.search.tell(thetas, ro.costs)
        stats["faults"] = ro.faults
        return stats

    # ---------------------------------------------------------------- checkpoints
    def state_dict(self) -> dict[str, np.ndarray]:
        return dict(self.search.state_dict())

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        self.search.load_state_dict(d)


class MLPLearner:
    """A Gaussian MLP: BC on the demos then DAPG (planner init), or NPG from random (random init)."""

    def __init__(self, task: TaskSpec, env: PlanbootEnv):
        self.task = task
        self.env = env
        self.rollouts_per_update = task.search.rollouts
        self.policy = None
        self.search = None
        self.bc_report: dict = {}

    def _torch_generator(self, seed: int, init: str, which: int):
        import torch

        g = torch.Generator()
        g.manual_seed(int(generator(seed, init, TORCH_INIT, which).integers(2**62)))
        return g

    def init_policy(self, init: str, demos: "DemoSet | None", seed: int) -> None:
        from planboot.policies.mlp import GaussianMLP, behaviour_clone
        from planboot.search.dapg import DAPG, DAPGConfig
        from planboot.search.npg import NPG, NPGConfig

        import torch

        # The networks are tiny: one thread is faster than several, and it keeps every reduction in
        # one order, so the numbers do not depend on how many cores the machine (or worker) has.
        torch.set_num_threads(1)
        one_blas_thread()  # numpy's too (planboot._threads)
        m, n = self.task.mlp, self.task.npg
        obs_dim = self.env.observation_space.shape[0]
        log_std = m.init_log_std if init in FITTED else m.random_init_log_std
        self.policy = GaussianMLP(obs_dim, self.env.n_joints, m.hidden, init_log_std=log_std,
                                  min_log_std=m.min_log_std, generator=self._torch_generator(seed, init, 0))
        common = dict(step_size=n.step_size, gamma=n.gamma, gae_lambda=n.gae_lambda, min_log_std=m.min_log_std)
        value_gen = self._torch_generator(seed, init, 1)
        if init in FITTED:
            if demos is None or len(demos.obs) == 0:
                raise ConfigError("demos", 0, f"demonstration (state, action) pairs for init {init!r}")
            self.bc_report = behaviour_clone(
                self.policy, demos.obs, demos.actions, epochs=m.bc_epochs, batch_size=m.bc_batch_size,
                lr=m.bc_lr, loss=m.bc_loss, generator=self._torch_generator(seed, init, 2),
            )
            cfg = DAPGConfig(**common, lam0=n.dapg_lambda0, lam1=n.dapg_lambda1, weighting=n.dapg_weighting)
            self.search = DAPG(self.policy, demos.obs, demos.actions, cfg, value_generator=value_gen)
        else:
            start = np.r_[np.asarray(self.task.robot.home, dtype=float), self.task.object.start]
            act_std = m.random_action_scale * self.env.velocity_limits
            self.policy.set_normalization(start, np.ones(obs_dim), np.zeros(self.env.n_joints), act_std)
            self.search = NPG(self.policy, NPGConfig(**common), value_generator=value_gen)

    def evaluate(self, on_step=None) -> Rollouts:
        """One episode of the policy's mean action; ``on_step(step)`` after each step."""
        actor = self.policy.rollout_actor()
        tr = run_policy(self.env, lambda obs, i: actor.mean_action(obs), on_step=on_step)
        return Rollouts(-tr.rewards[None, :], np.array([tr.rewards.sum()]), np.array([tr.q_object[-1]]),
                        [tr.left_rest])

    def update(self, seed: int, init: str, iteration: int) -> dict:
        rng = generator(seed, init, EXPLORATION, iteration)
        paths, faults = [], 0
        for _ in range(self.rollouts_per_update):
            # every episode runs the whole horizon, so NPG's default time feature t / T is exact.
            # The actor is the policy's forward pass for one observation without the module's
            # per-call overhead (the same numbers); asked for per episode, it is the cached one
            # while the parameters are unchanged and a fresh one after they changed.
            sample = self.policy.rollout_actor().sample
            tr = run_policy(self.env, lambda obs, i: sample(obs, rng))
            m = tr.n_valid
            if m == len(tr.rewards):
                paths.append({"observations": tr.obs, "actions": tr.actions, "rewards": tr.rewards})
            else:  # a failed simulation: the path ends there, its last reward carrying the penalty
                rewards = tr.rewards[:m].copy()
                rewards[-1] += tr.rewards[m:].sum()
                paths.append({"observations": tr.obs[:m], "actions": tr.actions[:m], "rewards": rewards,
                              "t_frac": np.arange(m) / len(tr.rewards)})
            faults += tr.fault is not None
        stats = self.search.update(paths)
        stats["faults"] = faults
        return stats

    def state_dict(self) -> dict[str, np.ndarray]:
        return {k: v.detach().cpu().numpy() for k, v in self.search.state_dict().items()}

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        import torch

        self.search.load_state_dict({k: torch.as_tensor(v) for k, v in d.items()})


def make_learner(task: TaskSpec, env: PlanbootEnv, init: str | None = None, settings: dict | None = None):
    """The learner of arm ``init``: an SB3 baseline's (``registry.SB3_INITS``; ``settings``: its
    hyperparameters as the run's config.json records them), else the task's policy class's
    (``registry.POLICIES``)."""
    from planboot.registry import SB3_INITS, SB3_LEARNER, load

    if init in SB3_INITS:
        return load(SB3_LEARNER)(task, env, init, settings)
    return learner_class(task.policy)(task, env)

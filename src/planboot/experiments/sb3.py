"""Stable-Baselines3 baselines as learners: PPO and SAC from scratch, and planner → BC → PPO.

What a researcher would otherwise run, on the same MDP (the registered env's conventions,
``sim.env.StandardEnv``: actions in [−1, 1] × the velocity limits, the paper's reward, the same
horizon) and at the same sample budget as the planner arm, so that a row of ``results.csv`` at
iteration ``i`` compares arms at equal ``episodes``:

* the planner arm has spent ``E(i) = B + i (K + V) + V`` episodes at row ``i`` (``B`` demos executed,
  ``K`` exploration episodes and ``V`` evaluation episodes per update: one, or a varied task's
  ``[variation] curve_contexts``, ``experiments.ppb.run_ppb``'s count);
* ``ppo`` and ``sac`` have trained on at most ``E(i) × T`` environment steps there (``T`` the steps
  of an episode; ``B`` is the task's nominal ``demos.n`` in each of its training scenes, ``[demos]
  contexts`` of a varied task, which the planner arm reaches when every demo is planned), ``bc-ppo``
  on at most ``(E(i) − B) × T``, its demos' execution being its bootstrap (the planner arm's own
  demos of the same seed, and the same BC fit: its row 0 is the planner arm's clone);
* each row is one deterministic episode (the policy's mean action) in the paper's units, scored as
  every arm is (``sim.episode.run_policy``, or on a robot ``robot.feedback.run_feedback``), in a
  separate env: evaluation never trains; a varied task's row is one such episode in each of its
  curve scenes (reset options ``{"context": c}``). With ``--robot`` only these evaluation episodes
  run on the robot: SB3 trains in its own simulated env (its algorithms step an env themselves).

On a varied task (``tasks.variation``) the training env (``sim.env.StandardEnv``) draws each
episode's scene from its own ``np_random``, which SB3 seeds at its first reset from the arm's seed
(derived from the run seed: never OS entropy); the scene's features end every observation the policy
trains on. A checkpoint holds that generator's state and the scene of the episode under way.

Every episode of training is exactly ``T`` steps long: a failed simulation step
(``PlanbootEnv``'s fault) leaves the state frozen with the idle reward to the horizon, the penalty
the other arms get (``sim.episode.FaultPenalty``, step by step: :class:`FixedLength`). So rows
fall on episode boundaries, and a checkpoint (the model's and optimisers' tensors, the replay buffer, VecNormalize's statistics, the global
random states SB3 draws from, the counters) resumes a killed run exactly where an uninterrupted one
would be: same seed, same numbers. PPO learns in rollouts of ``n_steps``: it is rounded to whole
episodes (the steps of a rollout then end with an episode), and a row's policy is the last one
whose rollouts fit in the row's budget (the unused steps are spent in the next row).

Hyperparameters are SB3's defaults with the RL Zoo's MuJoCo settings (:data:`HYPERPARAMETERS`;
recorded in every run's ``config.json``).
"""

from __future__ import annotations

import io
import json
import random
import warnings
from typing import TYPE_CHECKING

import gymnasium as gym
import numpy as np

from planboot import suites
from planboot._threads import one_blas_thread, one_torch_thread
from planboot.errors import ConfigError
from planboot.experiments.learners import MLPLearner
from planboot.experiments.rollouts import POLICY_INIT, Rollouts, generator
from planboot.registry import SB3_INITS
from planboot.robot.feedback import SB3Feedback, run_feedback
from planboot.sim.env import PlanbootEnv, StandardEnv
from planboot.sim.episode import FaultPenalty
from planboot.tasks.spec import TaskSpec

if TYPE_CHECKING:
    from planboot.planning.demo import DemoSet

# RL Zoo (rl-baselines3-zoo hyperparams/*.yml, the MuJoCo entries): PPO normalises observations and
# rewards (VecNormalize) on SB3's defaults; SAC starts learning after 10 000 random steps on SB3's
# defaults. The values below are what SB3 2.x defaults to, written out so that config.json says
# exactly what ran. ``n_steps_target``: PPO's n_steps before rounding to whole episodes.
HYPERPARAMETERS = {
    "ppo": {
        "policy": "MlpPolicy",
        "normalize": True,
        "n_steps_target": 2048,
        "batch_size": 64,
        "n_epochs": 10,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "vf_coef": 0.5,
        "max_grad_norm": 0.5,
        "net_arch": {"pi": [64, 64], "vf": [64, 64]},
        "activation": "tanh",
        "log_std_init": 0.0,
    },
    "sac": {
        "policy": "MlpPolicy",
        "normalize": False,
        "learning_starts": 10000,
        "buffer_size": 1_000_000,
        "batch_size": 256,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "tau": 0.005,
        "train_freq": 1,
        "gradient_steps": 1,
        "ent_coef": "auto",
        "net_arch": [256, 256],
        "activation": "relu",
    },
    # planner → BC → PPO: PPO's settings, its actor the task's cloned MLP ([mlp] hidden, tanh, the
    # clone's log std); observations are not normalised by VecNormalize (the clone has its own
    # normalisation, folded into its first layer); rewards are, as for PPO
    "bc-ppo": {
        "policy": "MlpPolicy",
        "normalize": "reward",
        "n_steps_target": 2048,
        "batch_size": 64,
        "n_epochs": 10,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip_range": 0.2,
        "ent_coef": 0.0,
        "vf_coef": 0.5,
        "max_grad_norm": 0.5,
        "net_arch": {"pi": "[mlp] hidden", "vf": [64, 64]},
        "activation": "tanh",
        "log_std_init": "the clone's",
    },
}
SB3_EXTRA = 'pip install -c constraints.txt -e ".[sb3]"'


def require_sb3(init: str) -> None:
    """A one-line :class:`ConfigError` naming the extra when Stable-Baselines3 is missing."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise ConfigError(
            "--init", init, f"an init whose library is installed: {init} needs Stable-Baselines3 ({SB3_EXTRA})"
        ) from None


def hyperparameters(task: TaskSpec, init: str) -> dict:
    """What ``init`` runs with on ``task`` (PPO's n_steps rounded to whole episodes)."""
    hp = dict(HYPERPARAMETERS[init])
    if "n_steps_target" in hp:
        hp["n_steps"] = ppo_n_steps(task, hp["n_steps_target"])
    if init == "bc-ppo":
        hp["net_arch"] = {"pi": list(task.mlp.hidden), "vf": [64, 64]}
    return hp


def ppo_n_steps(task: TaskSpec, target: int = 2048) -> int:
    """PPO's rollout length: ``target`` rounded to a whole number (≥ 1) of the task's episodes."""
    return max(1, round(target / task.n_steps)) * task.n_steps


class FixedLength(gym.Wrapper):
    """Every episode exactly ``n_steps`` long: after a failed simulation step (``terminated`` with
    ``info["fault"]``), the observation stays the last sane one and every remaining step gets
    ``penalty.step_reward`` (:class:`~planboot.sim.episode.FaultPenalty`: the failed step got it from
    the env), without stepping the simulation, until the horizon truncates the episode: the rewards
    of a whole episode scored by ``penalty.score``, step by step."""

    def __init__(self, env: gym.Env, n_steps: int, penalty: FaultPenalty):
        super().__init__(env)
        self.n_steps, self.penalty = int(n_steps), penalty
        self._t, self._frozen = 0, None

    def reset(self, **kwargs):
        self._t, self._frozen = 0, None
        return self.env.reset(**kwargs)

    def step(self, action):
        self._t += 1
        end = self._t >= self.n_steps
        if self._frozen is not None:
            return (
                self._frozen,
                self.penalty.step_reward,
                False,
                end,
                {"success": False, "is_success": False, "padded": True},
            )
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated and "fault" in info:
            self._frozen = obs
            terminated = False
        return obs, reward, terminated, end or truncated, info


# ------------------------------------------------------------------------------------------------
# Checkpoint packing: tensors through torch.save / torch.load(weights_only=True) (no arbitrary
# unpickling), everything else as JSON
# ------------------------------------------------------------------------------------------------


def _pack(obj) -> np.ndarray:
    import torch

    buf = io.BytesIO()
    torch.save(obj, buf)
    return np.frombuffer(buf.getvalue(), dtype=np.uint8).copy()


def _unpack(arr: np.ndarray):
    import torch

    return torch.load(io.BytesIO(np.asarray(arr, dtype=np.uint8).tobytes()), weights_only=True)


def _json(obj) -> np.ndarray:
    return np.array(json.dumps(obj))


def _unjson(arr: np.ndarray):
    return json.loads(str(arr))


def _global_random_state() -> dict:
    """The global random states SB3 draws from (torch's, numpy's legacy one, Python's)."""
    import torch

    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": {"keys": keys.tolist(), "pos": int(pos), "has_gauss": int(has_gauss), "gauss": float(gauss)},
        "python": [random.getstate()[0], list(random.getstate()[1]), random.getstate()[2]],
    }


def _set_global_random_state(state: dict) -> None:
    import torch

    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(("MT19937", np.array(n["keys"], dtype=np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    v, internal, gauss = state["python"]
    random.setstate((v, tuple(internal), gauss))


class SB3Learner:
    """An SB3 algorithm behind the learner interface of ``experiments.learners`` (see the module
    docstring for the budget grid). ``env`` is the evaluation env (paper units)."""

    def __init__(self, task: TaskSpec, env: PlanbootEnv, init: str, settings: dict | None = None):
        if init not in SB3_INITS:
            raise ConfigError("init", init, f"one of {', '.join(SB3_INITS)}")
        require_sb3(init)
        self.task, self.env, self.init = task, env, init
        self.algo, self.from_demos = SB3_INITS[init]
        self.rollouts_per_update = task.search.rollouts
        # evaluation episodes per row: run_ppb's (one, or a varied task's curve scenes)
        from planboot.experiments.ppb import curve_contexts  # heavy: pybullet (the planner; api imports sb3)

        curve = curve_contexts(task)
        self.evaluations_per_row = 1 if curve is None else len(curve)
        # what the run directory's config.json says this arm runs with (else today's defaults)
        self.hp = dict(settings) if settings is not None else hyperparameters(task, init)
        self.model = None
        self.venv = None
        self._row = 0
        self._boot = 0
        self._random_state: dict | None = None

    # ---------------------------------------------------------------- the budget grid
    def bootstrap_episodes(self, demos: DemoSet | None) -> int:
        """The episodes counted before the first update: the planner arm's (its demos executed; from
        scratch, every demo it plans: ``demos.n`` in each training scene)."""
        from planboot.experiments.ppb import bootstrap_episodes, training_contexts  # heavy: pybullet

        if self.from_demos:
            return bootstrap_episodes(demos)
        return int(self.task.demos.n) * len(training_contexts(self.task) or [None])

    def budget(self, row: int) -> int:
        """Environment steps the policy of row ``row`` may have trained on."""
        v = self.evaluations_per_row
        episodes = self._boot + row * (self.rollouts_per_update + v) + v
        if self.from_demos:
            episodes -= self._boot
        steps = episodes * self.task.n_steps
        if self.algo == "PPO":
            steps -= steps % self.hp["n_steps"]
        return steps

    # ---------------------------------------------------------------- FitPolicy
    def init_policy(self, init: str, demos: DemoSet | None, seed: int) -> None:
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        one_torch_thread()  # tiny networks: one thread, one order of every reduction
        one_blas_thread()
        if self.from_demos and (demos is None or len(demos.obs) == 0):
            raise ConfigError("demos", 0, f"demonstration (state, action) pairs for init {init!r}")
        self._boot = self.bootstrap_episodes(demos)
        task = self.task

        def make():
            inner = suites.make_env(task)
            return Monitor(FixedLength(StandardEnv(inner), task.n_steps, inner.penalty))

        venv = DummyVecEnv([make])
        hp = self.hp
        if hp["normalize"]:
            venv = VecNormalize(venv, norm_obs=hp["normalize"] is True, norm_reward=True, gamma=hp["gamma"])
        self.venv = venv
        sb3_seed = int(generator(seed, init, POLICY_INIT).integers(2**31 - 1))
        with warnings.catch_warnings():  # PPO: "mini-batch truncated" when batch_size does not divide n_steps
            warnings.simplefilter("ignore", UserWarning)
            self.model = self._build(venv, sb3_seed)
        if self.from_demos:
            self._load_clone(demos, seed)
        self._random_state = _global_random_state()
        self._row = 0

    def _build(self, venv, seed: int):
        import torch
        from stable_baselines3 import PPO, SAC

        hp = self.hp
        act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[hp["activation"]]
        if self.algo == "SAC":
            return SAC(
                hp["policy"],
                venv,
                learning_rate=hp["learning_rate"],
                buffer_size=hp["buffer_size"],
                learning_starts=hp["learning_starts"],
                batch_size=hp["batch_size"],
                tau=hp["tau"],
                gamma=hp["gamma"],
                train_freq=hp["train_freq"],
                gradient_steps=hp["gradient_steps"],
                ent_coef=hp["ent_coef"],
                policy_kwargs={"net_arch": hp["net_arch"], "activation_fn": act},
                seed=seed,
                device="cpu",
                verbose=0,
            )
        log_std = hp["log_std_init"] if isinstance(hp["log_std_init"], float) else 0.0
        return PPO(
            hp["policy"],
            venv,
            learning_rate=hp["learning_rate"],
            n_steps=hp["n_steps"],
            batch_size=hp["batch_size"],
            n_epochs=hp["n_epochs"],
            gamma=hp["gamma"],
            gae_lambda=hp["gae_lambda"],
            clip_range=hp["clip_range"],
            ent_coef=hp["ent_coef"],
            vf_coef=hp["vf_coef"],
            max_grad_norm=hp["max_grad_norm"],
            policy_kwargs={"net_arch": hp["net_arch"], "activation_fn": act, "log_std_init": log_std},
            seed=seed,
            device="cpu",
            verbose=0,
        )

    def _load_clone(self, demos: DemoSet, seed: int) -> None:
        """BC as the planner arm's MLP does it (the same generators: the same clone), then its
        weights into PPO's actor: the clone's observation normalisation folded into the first layer,
        its output scaled to normalised actions (a / velocity limit), its log std likewise."""
        import torch

        mlp, self.bc_report = MLPLearner(self.task, self.env).behaviour_cloned(demos, seed, "planner")
        vlim = torch.as_tensor(self.env.velocity_limits, dtype=torch.float64)
        pol = self.model.policy
        linears = [m for m in pol.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)] + [pol.action_net]
        if len(linears) != len(mlp.weights):
            raise ConfigError("mlp.hidden", list(self.task.mlp.hidden), "the clone's layers in PPO's actor")
        with torch.no_grad():
            for k, (lin, w, b) in enumerate(zip(linears, mlp.weights, mlp.biases)):
                w, b = w.detach().double(), b.detach().double()
                if k == 0:  # W (x - m) / s + b
                    b = b - (w / mlp.obs_std) @ mlp.obs_mean
                    w = w / mlp.obs_std
                if k == len(linears) - 1:  # (m_a + c_a ⊙ (W h + b)) / v
                    scale = (mlp.act_scale / vlim)[:, None]
                    w, b = w * scale, (mlp.act_mean + mlp.act_scale * b) / vlim
                lin.weight.copy_(w.to(lin.weight.dtype))
                lin.bias.copy_(b.to(lin.bias.dtype))
            pol.log_std.copy_((mlp.clamped_log_std().detach().double() - torch.log(vlim)).to(pol.log_std.dtype))

    # ---------------------------------------------------------------- Rollout + UpdatePolicy
    def _train_to(self, row: int) -> dict:
        target = self.budget(row)
        todo = target - self.model.num_timesteps
        if todo > 0:
            _set_global_random_state(self._random_state)  # whatever ran in this process meanwhile
            self.model.learn(total_timesteps=todo, reset_num_timesteps=False, progress_bar=False)
            self._random_state = _global_random_state()
        # (no wall time: an update's record is the same numbers in a resumed run)
        return {
            "timesteps": int(self.model.num_timesteps),
            "budget": int(target),
            "trained": max(int(todo), 0),
            "sb3_updates": int(getattr(self.model, "_n_updates", 0)),
        }

    def evaluate(self, on_step=None, contexts: list | None = None) -> Rollouts:
        """The row's policy (trained to its budget first), one episode of its mean action (in each
        of ``contexts``, a varied task's scenes; default the task file's own)."""
        self._train_to(self._row)
        starts = [None] if contexts is None else [{"context": c} for c in contexts]
        trs = [run_feedback(self.env, self.feedback_policy(), on_step=on_step, start=st) for st in starts]
        return Rollouts(
            np.array([-tr.rewards for tr in trs]),
            np.array([tr.rewards.sum() for tr in trs]),
            np.array([tr.q_object[-1] for tr in trs]),
            [tr.left_rest for tr in trs],
            [tr.success for tr in trs],
        )

    def feedback_policy(self) -> SB3Feedback:
        """The row's actor as the evaluation runs it (``robot.feedback.SB3Feedback``: on a robot, exported)."""
        return SB3Feedback(self.model, self.venv if self.hp["normalize"] is True else None, self.env.velocity_limits)

    def update(self, seed: int, init: str, iteration: int) -> dict:
        self._row = iteration + 1
        return self._train_to(self._row)

    # ---------------------------------------------------------------- checkpoints
    def training_env(self) -> StandardEnv:
        """The training env under SB3's wrappers (VecNormalize, DummyVecEnv, Monitor, FixedLength)."""
        venv = self.venv
        while hasattr(venv, "venv"):
            venv = venv.venv
        return venv.envs[0].unwrapped

    def state_dict(self) -> dict[str, np.ndarray]:
        m = self.model
        d = {
            "params": _pack(m.get_parameters()),
            "random_state": _pack(self._random_state),
            "counters": _json(
                {
                    "num_timesteps": int(m.num_timesteps),
                    "n_updates": int(m._n_updates),
                    "episode_num": int(m._episode_num),
                    "row": self._row,
                    "action_space_rng": m.action_space.np_random.bit_generator.state,
                }
            ),
        }
        if m._last_obs is not None:  # None before the first learn() (a row-0 budget of no whole rollout)
            d["last_obs"] = np.asarray(m._last_obs)
            d["last_episode_starts"] = np.asarray(m._last_episode_starts)
            env = self.training_env()
            if env.env.n_context:  # a varied task: the scene of the episode under way, and the scenes' generator
                d["train_env"] = _json({"context": env.env.context, "np_random": env.np_random.bit_generator.state})
        if self.algo == "SAC":
            d["log_ent_coef"] = _pack(m.log_ent_coef.detach().clone())
            rb = m.replay_buffer
            n = rb.buffer_size if rb.full else rb.pos
            for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
                d[f"rb_{k}"] = getattr(rb, k)[:n]
            d["rb_pos_full"] = np.array([rb.pos, int(rb.full)])
        if self.hp["normalize"]:
            v = self.venv
            d["vn_returns"] = v.returns
            for k, rms in (("ret", v.ret_rms), *((("obs", v.obs_rms),) if v.norm_obs else ())):
                d[f"vn_{k}"] = np.concatenate([np.ravel(rms.mean), np.ravel(rms.var), [rms.count]])
            if getattr(self.model, "_last_original_obs", None) is not None:
                d["last_original_obs"] = np.asarray(self.model._last_original_obs)
        return d

    def load_state_dict(self, d: dict[str, np.ndarray]) -> None:
        import torch

        m = self.model
        env_state = _unjson(d["train_env"]) if "train_env" in d else None
        if env_state is not None:  # the episode under way in its scene (not one drawn anew)
            self.venv.set_options({"context": env_state["context"]})
        obs = self.venv.reset()  # the env at an episode's start, where every checkpoint is
        if env_state is not None:  # the next episodes' scenes, as the uninterrupted run draws them
            self.training_env().np_random.bit_generator.state = env_state["np_random"]
        elif "last_obs" not in d:  # learn()'s first reset is then the seeded one, as in the uninterrupted run
            self.venv.seed(m.seed)
        if "last_obs" in d and not self.hp["normalize"] and not np.array_equal(obs, np.asarray(d["last_obs"])):
            raise ConfigError("checkpoint", "last_obs", "the env's start state (a checkpoint at an episode boundary)")
        m.set_parameters(_unpack(d["params"]), exact_match=True, device="cpu")
        c = _unjson(d["counters"])
        m.num_timesteps, m._n_updates, m._episode_num, self._row = (
            c["num_timesteps"],
            c["n_updates"],
            c["episode_num"],
            c["row"],
        )
        m.action_space.np_random.bit_generator.state = c["action_space_rng"]
        if "last_obs" in d:
            m._last_obs = np.asarray(d["last_obs"]).copy()
            m._last_episode_starts = np.asarray(d["last_episode_starts"]).copy()
        else:  # learn() resets the env first, as in the uninterrupted run
            m._last_obs = None
        self._random_state = _unpack(d["random_state"])
        if self.algo == "SAC":
            with torch.no_grad():
                m.log_ent_coef.copy_(_unpack(d["log_ent_coef"]))
            rb = m.replay_buffer
            pos, full = (int(x) for x in d["rb_pos_full"])
            for k in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
                arr = d[f"rb_{k}"]
                getattr(rb, k)[: len(arr)] = arr
            rb.pos, rb.full = pos, bool(full)
        if self.hp["normalize"]:
            v = self.venv
            v.returns = np.asarray(d["vn_returns"]).copy()
            for k, rms in (("ret", v.ret_rms), *((("obs", v.obs_rms),) if v.norm_obs else ())):
                flat = np.asarray(d[f"vn_{k}"], dtype=np.float64)
                size = int(np.prod(np.shape(rms.mean)))
                rms.mean = flat[:size].reshape(np.shape(rms.mean)).copy()
                rms.var = flat[size : 2 * size].reshape(np.shape(rms.var)).copy()
                rms.count = float(flat[-1])
            if "last_original_obs" in d:
                m._last_original_obs = np.asarray(d["last_original_obs"]).copy()

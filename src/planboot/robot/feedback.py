"""Feedback policies on a robot: a learned policy as an ONNX file, and the control loop that runs it.

A feedback policy (the MLP arms, an SB3 arm's actor) reads the state at every control step, so a
robot cannot be sent its commands in advance as it is sent a DMP's trajectory. It is sent the
policy instead, once (an :class:`ExportedPolicy`: the ONNX graph and its JSON document), and runs
it in its own control loop (``robot.interface.SimRobot.run_feedback``; ``planboot robot-server``
runs it against its stand-in robot).

**The graph** maps a batch of observations ``obs`` (B, d + 1) float64, ``[q_R (rad), q_O]`` as
the env observes them, to the policy's mean action ``action`` (B, d) float64, joint velocities in
rad/s: the observation normalisation and the action mapping are inside it (the MLP's
``m_a + c_a ⊙ f((s − m_s) ⊘ c_s)``; an SB3 actor's VecNormalize statistics, its [−1, 1] clip and
the scaling by the velocity limits). It is made by ``torch.onnx.export`` (the torch.export-based
exporter, which needs ``onnx`` and ``onnxscript``) and run by ``onnxruntime``: both are in the
``robot`` extra.

**The document** (:func:`policy_document`, ``FORMAT``) says what a controller needs beside the
graph: the joint and observation order, the control rate, the exploration noise of a Gaussian
policy (``a_t = mean(obs_t) + std ⊙ z_t``, only while learning), the clip to the velocity limits
that the env applies to every action, and the rate limiter's limits (``[safety]``
``velocity_limits`` and ``acceleration_limits``, as ``robot.safety.SafetyLimits.from_task`` reads
them) that a robot's controller clamps its commands to.

**Learning through a robot** (:func:`run_feedback`): each episode is one request, with the
policy's digest and, for a stochastic rollout, the episode's standard-normal noise ``z`` (N, d),
drawn by the learner from its own generator as it draws it in simulation: the robot computes
``mean + std ⊙ z_t`` (the Gaussian's sample, with the document's ``std``), so the same seed gives
the same rows through any robot. After an episode that failed at step ``m`` the generator is set to
where drawing ``m`` steps' noise leaves it, as a stepped simulation would.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

from planboot import suites
from planboot.errors import ConfigError
from planboot.robot.interface import task_digest
from planboot.robot.onnx_policy import FORMAT, INPUT, OUTPUT, VERSION, ExportedPolicy, OnnxActor
from planboot.robot.safety import SafetyLimits
from planboot.sim.episode import Trajectory, run_policy

__all__ = [
    "FORMAT",
    "VERSION",
    "ExportedPolicy",
    "FeedbackPolicy",
    "MLPFeedback",
    "OnnxActor",
    "SB3Feedback",
    "draw_noise",
    "export_policy",
    "policy_document",
    "run_feedback",
    "used_noise",
]

_EXPORTED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()  # env: (policy key, ExportedPolicy) sent last


@runtime_checkable
class FeedbackPolicy(Protocol):
    """A policy that acts on the observation ``[q_R, q_O]`` at every control step, as a learner
    hands it to an env (:func:`run_feedback`).

    ``kind``: ``"mlp"``, ``"ppo"`` or ``"sac"``; ``std`` (d,): the exploration standard deviation in
    rad/s of a Gaussian policy (None: it explores by no noise of its own here).
    :meth:`act` is the local policy for a stepped env (its own numbers, bit for bit);
    :meth:`module` the torch module ONNX is exported from; :meth:`key` is equal while the policy is
    unchanged; :meth:`describe` the normalisation and action mapping for the document."""

    kind: str

    @property
    def std(self) -> np.ndarray | None: ...

    def act(self, rng: np.random.Generator | None) -> Callable[[np.ndarray, int], np.ndarray]: ...

    def module(self): ...

    def key(self) -> object: ...

    def describe(self) -> dict: ...


# ------------------------------------------------------------------------------------------------
# The policies
# ------------------------------------------------------------------------------------------------


class MLPFeedback:
    """A :class:`~planboot.policies.mlp.GaussianMLP` as a feedback policy: the mean
    ``m_a + c_a ⊙ f((s − m_s) ⊘ c_s)`` and ``std = exp(max(log_std, min_log_std))``."""

    kind = "mlp"

    def __init__(self, policy):
        self.policy = policy
        self.actor = policy.rollout_actor()  # a snapshot: the policy as it is now

    @property
    def std(self) -> np.ndarray:
        return self.actor.std

    def act(self, rng):
        actor = self.actor
        if rng is None:
            return lambda obs, i: actor.mean_action(obs)
        sample = actor.sample
        return lambda obs, i: sample(obs, rng)

    def key(self):
        return self.actor

    def module(self):
        import torch

        policy = self.policy

        class Mean(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.policy = policy

            def forward(self, obs):
                p = self.policy
                return p.act_mean + p.act_scale * p.normalized_mean(obs)

        return Mean()

    def describe(self) -> dict:
        p = self.policy
        return {
            "law": "action = act_mean + act_scale * f((obs - obs_mean) / obs_scale), f an MLP of tanh hidden layers",
            "hidden": list(p.hidden),
            "obs_mean": p.obs_mean.tolist(),
            "obs_scale": p.obs_std.tolist(),
            "act_mean": p.act_mean.tolist(),
            "act_scale": p.act_scale.tolist(),
        }


class SB3Feedback:
    """An SB3 model's deterministic actor as a feedback policy, exactly as
    ``experiments.sb3.SB3Learner.evaluate`` acts: the observation as float32, normalised by
    VecNormalize's statistics (``norm``, None without), the actor's mean action (PPO) or its tanh
    (SAC), clipped to [−1, 1] and multiplied by the velocity limits ``vlim`` (rad/s)."""

    def __init__(self, model, norm, vlim: np.ndarray):
        self.model, self.norm, self.vlim = model, norm, np.asarray(vlim, float)
        self.kind = type(model).__name__.lower()
        if self.kind not in ("ppo", "sac"):
            raise ConfigError("SB3 algorithm", type(model).__name__, "PPO or SAC")

    std = None

    def act(self, rng):
        model, vlim, norm = self.model, self.vlim, self.norm

        def act(obs, i):
            o = obs.astype(np.float32)
            if norm is not None:
                o = norm.normalize_obs(o)
            a, _ = model.predict(o, deterministic=True)
            return np.clip(np.asarray(a, dtype=float), -1.0, 1.0) * vlim

        return act

    def key(self):
        return (id(self.model), int(self.model.num_timesteps))  # it learns in place: the steps say how far

    def module(self):
        import torch

        model, norm, kind = self.model, self.norm, self.kind
        policy = model.policy
        stats = None
        if norm is not None:
            rms = norm.obs_rms
            stats = (
                torch.as_tensor(rms.mean, dtype=torch.float64),
                torch.as_tensor(np.sqrt(rms.var + norm.epsilon), dtype=torch.float64),
                float(norm.clip_obs),
            )
        space = model.action_space
        low = torch.as_tensor(space.low, dtype=torch.float32)
        high = torch.as_tensor(space.high, dtype=torch.float32)
        vlim = torch.as_tensor(self.vlim, dtype=torch.float64)

        class Actor(torch.nn.Module):
            def __init__(self):
                super().__init__()
                self.policy = policy

            def forward(self, obs):
                x = obs.to(torch.float32)
                if stats is not None:  # VecNormalize: clip((o - mean) / sqrt(var + eps)), in float64, to float32
                    mean, scale, clip = stats
                    x = torch.clamp((x.to(torch.float64) - mean) / scale, -clip, clip).to(torch.float32)
                p = self.policy
                if kind == "ppo":
                    a = p.action_net(p.mlp_extractor.forward_actor(p.extract_features(x, p.pi_features_extractor)))
                    a = torch.minimum(torch.maximum(a, low), high)  # predict() clips to the action space
                else:
                    mu, _, _ = p.actor.get_action_dist_params(x)
                    a = low + 0.5 * (torch.tanh(mu) + 1.0) * (high - low)  # predict() unscales the squashed action
                return torch.clamp(a.to(torch.float64), -1.0, 1.0) * vlim

        return Actor()

    def describe(self) -> dict:
        out = {
            "law": "action = clip(actor(normalise(float32(obs))), -1, 1) * velocity_limits",
            "algorithm": self.kind,
            "actor": "the mean action" if self.kind == "ppo" else "tanh of the mean action",
        }
        if self.norm is not None:
            rms = self.norm.obs_rms
            out["obs_normalisation"] = {
                "law": "clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)",
                "mean": np.asarray(rms.mean, float).tolist(),
                "var": np.asarray(rms.var, float).tolist(),
                "epsilon": float(self.norm.epsilon),
                "clip_obs": float(self.norm.clip_obs),
            }
        return out


# ------------------------------------------------------------------------------------------------
# Export
# ------------------------------------------------------------------------------------------------


def _require(module: str) -> None:
    try:
        __import__(module)
    except ImportError:
        raise ConfigError(
            "--format", "onnx", f"the robot extra installed ({module} is missing: pip install 'planboot[robot]')"
        ) from None


def onnx_bytes(policy: FeedbackPolicy, obs_dim: int) -> bytes:
    """The ONNX graph of ``policy``'s mean action (``torch.onnx.export``, a dynamic batch)."""
    import logging
    import warnings

    import torch

    for m in ("onnx", "onnxscript"):
        _require(m)
    module = policy.module().eval()
    example = torch.zeros((1, obs_dim), dtype=torch.float64)
    quiet = ("torch.onnx", "torch.export", "torch._export", "onnxscript")
    levels = {name: logging.getLogger(name).level for name in quiet}
    try:
        for name in quiet:
            logging.getLogger(name).setLevel(logging.ERROR)
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")
            program = torch.onnx.export(
                module,
                (example,),
                input_names=[INPUT],
                output_names=[OUTPUT],
                dynamo=True,
                dynamic_shapes=({0: torch.export.Dim("batch")},),
                verbose=False,
            )
    finally:
        for name, level in levels.items():
            logging.getLogger(name).setLevel(level)
    proto = program.model_proto
    # the exporter annotates each node with where it came from (stack traces: this checkout's paths
    # and line numbers); the graph a robot runs is the same without them, and its bytes then depend
    # on the policy alone
    for graph in (proto.graph, *(f for f in proto.functions)):
        for node in graph.node:
            node.doc_string = ""
            del node.metadata_props[:]
    return proto.SerializeToString()


def policy_document(policy: FeedbackPolicy, task, source: dict | None = None) -> dict:
    """The JSON document beside the graph (see the module docstring)."""
    names, _, _ = suites.of(task).arm_joints(task)
    limits = SafetyLimits.from_task(task)
    std = policy.std
    dt = float(task.control_dt)
    return {
        "format": FORMAT,
        "version": VERSION,
        "policy": policy.kind,
        "task": task.name,
        "task_digest": task_digest(task),
        "graph": {
            "input": INPUT,
            "output": OUTPUT,
            "dtype": "float64",
            "shape": "input (batch, d + 1), output (batch, d)",
            "computes": "the policy's mean action (rad/s) from the raw observation: normalisation inside",
        },
        "observation": {
            "names": [*names, task.object.joint or "q_object"],
            "layout": "[q_R (d arm joints, rad), q_O (the object joint)], measured before the step",
        },
        "action": {
            "names": list(names),
            "units": "rad/s",
            "meaning": "the joint velocities commanded over the next control step",
        },
        "mapping": policy.describe(),
        "exploration": {
            "std": None if std is None else np.asarray(std, float).tolist(),
            "law": "while learning: action_t = mean(obs_t) + std * z_t, z_t ~ N(0, I) sent per episode; "
            "deployed: the mean",
        },
        "control": {"control_hz": float(task.sim.control_hz), "dt": dt, "steps": int(task.n_steps)},
        "velocity_clip": {
            "limits": [float(v) for v in task.robot.velocity_limits],
            "law": "every action is clipped to [-limits, limits] before it is applied (the env's, and the robot's)",
        },
        "rate_limiter": {
            "velocity_limits": limits.velocity.tolist(),
            "acceleration_limits": limits.acceleration.tolist(),
            "dt": dt,
            "law": "a controller clamps each command v_t to |v_t| <= velocity_limits and "
            "|v_t - v_(t-1)| <= acceleration_limits * dt, from rest (v_(-1) = 0)",
            "source": "[safety] velocity_limits and acceleration_limits (default: margin x the robot's limits)",
        },
        "source": source or {},
    }


def export_policy(policy: FeedbackPolicy, task, source: dict | None = None) -> ExportedPolicy:
    """``policy`` as a robot gets it (the graph and its document)."""
    names, _, _ = suites.of(task).arm_joints(task)
    return ExportedPolicy(onnx_bytes(policy, len(names) + 1), policy_document(policy, task, source))


# ------------------------------------------------------------------------------------------------
# Running it
# ------------------------------------------------------------------------------------------------


def draw_noise(rng: np.random.Generator, n: int, d: int) -> tuple[np.ndarray, dict]:
    """An episode's noise ``z`` (n, d), the draws a stepped episode makes one step after another
    (``rng.standard_normal(d)`` at each), and the generator's state before them (:func:`used_noise`)."""
    state = rng.bit_generator.state
    return rng.standard_normal((n, d)), state


def used_noise(rng: np.random.Generator, state: dict, steps: int, d: int) -> None:
    """Leave ``rng`` where a stepped episode of ``steps`` steps leaves it (one that failed early
    drew no noise for the steps it did not run)."""
    rng.bit_generator.state = state
    rng.standard_normal((steps, d))


def run_feedback(
    env, policy: FeedbackPolicy, rng: np.random.Generator | None = None, on_step=None, start: dict | None = None
) -> Trajectory:
    """One episode of the feedback policy ``policy`` in ``env`` from the task's start (or ``start``:
    reset options, a varied task's ``{"context": ...}``; the simulator's only): its mean action
    (``rng`` None) or the Gaussian's samples with noise from ``rng``.

    An env that runs an episode whole (a robot: ``robot.interface.RobotEnv.run_exported``) is sent
    the exported policy (exported again only when the policy changed: :meth:`FeedbackPolicy.key`)
    and the episode's noise (:func:`draw_noise`), and ``rng`` is left where a stepped episode
    leaves it (:func:`used_noise`); a stepped env (the simulator) is stepped with the policy's own
    actor (``sim.episode.run_policy``: the numbers of a run without a robot)."""
    run = getattr(env, "run_exported", None)
    if run is None:
        return run_policy(env, policy.act(rng), start, on_step=on_step)
    if start:
        raise ConfigError("start", sorted(start), "the task's start on a robot (varied scenes run in the simulator)")
    key, exported = _EXPORTED.get(env, (None, None))
    if key is None or key != policy.key():
        exported = export_policy(policy, env.task)
        _EXPORTED[env] = (policy.key(), exported)
    n, d = env.max_steps, env.n_joints
    noise = state = None
    if rng is not None:
        if policy.std is None:
            raise ConfigError("exploration", policy.kind, "a Gaussian policy (its std) to sample on a robot")
        noise, state = draw_noise(rng, n, d)
    tr = run(exported, noise)
    if state is not None and tr.n_valid < n:
        used_noise(rng, state, tr.n_valid, d)
    return tr

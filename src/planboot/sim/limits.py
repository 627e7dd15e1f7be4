"""The rate limiter a robot's controller puts on every command: ``[safety] learning = true``'s
filter for feedback policies (the MLP and SB3 arms), and for every command the simulator sends.

:class:`RateLimiter` bounds a stream of joint-velocity commands ``a_0, a_1, ...`` one command at a
time, as a controller that cannot see the future does: with ``p`` the command it sent last (0 after
:meth:`RateLimiter.reset`: the arm starts at rest),

    a' = clip(clip(a, p - A dt, p + A dt), -V, V)

per joint, ``V`` the velocity limits and ``A`` the acceleration limits (``[safety] velocity_limits``
/ ``acceleration_limits``: ``SafetySpec.joint_limits``), ``dt`` the control step. So every command
sent is within ``V`` and differs from the one before (from rest, for the first) by at most
``A dt``: the stream passes the velocity and the acceleration checks of
``robot.safety.SafetyLimits.violations`` (which computes the accelerations the same way), and a
stream that passes them already goes through unchanged (the limiter is then the identity).

With ``horizon`` (the episode's N steps), it also brings the arm to rest by the end, as a
controller that knows where its stream ends does (**the stop envelope**): command ``t`` (0-based) is
within ``(N - 1 - t) A dt`` as well, so the last is 0. The motion ``planboot export`` writes, whose
velocities are central differences (the mean of the commands on either side of a point) and which
ends at rest, then keeps the acceleration limit to its end. A stream that comes to rest at its last
command within the limits is within the envelope already.

``PlanbootEnv`` puts one in front of its engine when the task says ``[safety] learning = true``
(:func:`rate_limiter`), at ``HEADROOM`` times the ``[safety]`` limits: the commands keep 10 % below
the limits the executed motion is checked against (``experiments.learners.reflex``), which absorbs
what the arm adds to its commands (its motors' lag; a few tenths of a per cent where the commands
are at the limit). So what BC, NPG / DAPG and SB3 learn through is what runs; the
robot-server's feedback loop uses the same class (``planboot.robot.safety`` re-exports it). It
counts what it changed (:meth:`RateLimiter.take_counts`: the updates' ``safety_limited`` and
``safety_limited_steps``).

Low on purpose: it imports numpy only, so that the simulator and the robot bridge share it.
"""

from __future__ import annotations

import numpy as np

HEADROOM = 0.9  # the commands' limits, a fraction of [safety]'s (the DMP's τ stretch targets the same)


class RateLimiter:
    """Bounds joint-velocity commands to ``velocity`` (d,) rad/s and their change per control step
    ``dt`` (s) to ``acceleration`` (d,) rad/s² x ``dt`` (see the module docstring). Call it with
    each command in turn (it returns a new array); :meth:`reset` at the start of each episode."""

    def __init__(self, velocity, acceleration, dt: float, horizon: int | None = None):
        self.velocity = np.asarray(velocity, dtype=float)
        self.acceleration = np.asarray(acceleration, dtype=float)
        if self.velocity.shape != self.acceleration.shape or self.velocity.ndim != 1:
            raise ValueError(
                f"velocity {self.velocity.shape} and acceleration {self.acceleration.shape}: expected (d,) each"
            )
        if not (np.all(self.velocity > 0) and np.all(self.acceleration > 0) and dt > 0):
            raise ValueError("velocity and acceleration limits and dt must be positive")
        self.dt = float(dt)
        self.horizon = None if horizon is None else int(horizon)  # steps of an episode: the stop envelope
        self._step = self.acceleration * self.dt  # the largest change of a command in one step
        self._t = 0  # commands sent this episode
        self._neg_v = -self.velocity
        self._prev = np.zeros_like(self.velocity)
        self._changed = False  # this episode had a limited command
        self.steps_limited = 0  # commands changed since take_counts()
        self.episodes_limited = 0  # episodes with at least one, since take_counts()

    def reset(self) -> None:
        """A new episode: the arm at rest (the last command 0)."""
        self._prev = np.zeros_like(self.velocity)
        self._changed = False
        self._t = 0

    def __call__(self, action) -> np.ndarray:
        """The command sent for ``action`` (d,) rad/s."""
        a = np.asarray(action, dtype=float)
        out = np.minimum(np.maximum(a, self._prev - self._step), self._prev + self._step)
        np.minimum(np.maximum(out, self._neg_v, out=out), self.velocity, out=out)
        if self.horizon is not None:  # the stop envelope: at rest one step after the last command
            stop = max(self.horizon - 1 - self._t, 0) * self._step
            np.minimum(np.maximum(out, -stop, out=out), stop, out=out)
        self._t += 1
        if not np.array_equal(out, a):
            self.steps_limited += 1
            if not self._changed:
                self._changed = True
                self.episodes_limited += 1
        self._prev = out
        return out.copy()

    def take_counts(self) -> dict:
        """``{"safety_limited": episodes, "safety_limited_steps": commands}`` changed since the last
        call (an update's statistics), and start counting again."""
        out = {"safety_limited": self.episodes_limited, "safety_limited_steps": self.steps_limited}
        self.episodes_limited = self.steps_limited = 0
        self._changed = False
        return out


def rate_limiter(task) -> RateLimiter | None:
    """The task's limiter with ``[safety] learning = true`` (``HEADROOM`` times its ``[safety]``
    velocity and acceleration limits, the control step, the stop envelope over its horizon), else None."""
    s = task.safety
    if not s.learning:
        return None
    v, a = (s.joint_limits(key, getattr(task.robot, key)) for key in ("velocity_limits", "acceleration_limits"))
    return RateLimiter(
        HEADROOM * np.asarray(v, float), HEADROOM * np.asarray(a, float), float(task.control_dt), int(task.n_steps)
    )

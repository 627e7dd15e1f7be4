"""``planboot export``: one episode of a run directory out to a robot, as a joint trajectory.

The run-reading part of the export: find the episode in the run directory
(``experiments.render.stored_episode``), replay it in the simulator (``robot.export.replay``) and
write it with, for a DMP policy, its parameters (``robot.export.write_export``; the formats, the
limit check and the files are described in :mod:`planboot.robot.export`). ``--format onnx``
writes a feedback policy (an MLP arm's, an SB3 arm's actor) itself, as an ONNX graph and its JSON
document (:mod:`planboot.robot.feedback`).
"""

from __future__ import annotations

from pathlib import Path

from planboot.errors import ConfigError
from planboot.experiments.learners import DMPLearner
from planboot.experiments.render import stored_episode
from planboot.registry import SB3_INITS
from planboot.robot.export import TOPIC, check_request, replay, write_export, write_policy

__all__ = ["export_run"]


def export_run(
    run_dir: str | Path,
    *,
    fmt: str,
    out: str | Path,
    seed: int = 0,
    init: str = "planner",
    iteration: int | None = None,
    demo: bool = False,
    time_scale: float = 1.0,
    topic: str = TOPIC,
) -> tuple[list[Path], str]:
    """Write one episode of run directory ``run_dir`` (see :mod:`planboot.robot.export`) to ``out``
    in format ``fmt`` (``robot.export.FORMATS``), and for a DMP policy its parameters to
    ``robot.export.dmp_path(out)``. Returns the paths written and a sentence about them. Nothing is
    written if the trajectory fails ``robot.export.check_limits``; each file appears whole or not at all."""
    out = check_request(fmt, out, time_scale)
    if demo and iteration is not None:
        raise ConfigError(
            "--iteration", iteration, "no --iteration with --demo (the planner's demonstration is not a policy)"
        )
    if fmt == "onnx" and demo:
        raise ConfigError(
            "--demo",
            "set",
            "a learned feedback policy with --format onnx (a demonstration is a trajectory: bag, mcap, csv or json)",
        )
    stored = stored_episode(run_dir, seed=seed, init=init, iteration=iteration, demo=demo)
    if fmt == "onnx":
        return _export_onnx(run_dir, stored, out, init, seed)
    rep = replay(stored)
    dmp = source = None
    if not demo and isinstance(rep.learner, DMPLearner):
        task = stored.task
        dmp = rep.learner.current_policy()
        source = {
            "run_dir": str(Path(run_dir).resolve()),
            "task": task.name,
            "engine": task.sim.engine,
            "init": init,
            "seed": seed,
            "iteration": stored.iteration,
            "trajectory": out.name,
            "trajectory_format": fmt,
        }
    return write_export(rep, fmt=fmt, out=out, time_scale=time_scale, topic=topic, dmp=dmp, source=source)


def _export_onnx(run_dir, stored, out: Path, init: str, seed: int) -> tuple[list[Path], str]:
    """The stored feedback policy as ONNX (``robot.feedback.export_policy``): replayed first, as
    every export is (its evaluation episode, whose return the sentence gives)."""
    from planboot.robot.feedback import export_policy  # heavy: torch

    task = stored.task
    if task.policy == "dmp" and init not in SB3_INITS:
        raise ConfigError(
            "--format",
            "onnx",
            f"a feedback policy (an MLP or SB3 arm); {init} of {Path(run_dir).name} is a DMP: export its trajectory "
            "with --format bag, mcap, csv or json (its parameters go beside it)",
        )
    rep = replay(stored)
    make = getattr(rep.learner, "feedback_policy", None)
    if make is None:
        raise ConfigError(
            "--format", "onnx", f"a feedback policy; {init}'s learner {type(rep.learner).__name__} has none"
        )
    source = {
        "run_dir": str(Path(run_dir).resolve()),
        "task": task.name,
        "engine": task.sim.engine,
        "init": init,
        "seed": seed,
        "iteration": stored.iteration,
    }
    policy = make()
    exported = export_policy(policy, task, source)
    written = write_policy(exported, out)
    what = (
        f"{stored.what}: the {policy.kind} policy as ONNX ({len(exported.onnx)} bytes) and its document; "
        f"its evaluation episode's return {rep.rewards.sum():.6g}, object ended at {rep.q_object[-1]:.3f}"
    )
    return written, what

"""Videos of what a run did: the planner's demonstration or a learned policy, headless.

Frames come from the engine's ``camera_image`` (PyBullet: TinyRenderer, no screen, no GPU) at the
video's frame rate, and imageio writes them as .mp4 (ffmpeg, from the imageio-ffmpeg wheel) or .gif.
The run's task (its config.json) is simulated by the run's engine, or by another one (``engine``):
a policy learned on one engine, evaluated on another.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planboot import suites
from planboot.errors import ConfigError, RunDirectoryError
from planboot.experiments.learners import make_learner
from planboot.experiments.rollouts import demo_transitions
from planboot.experiments.runner import demo_dir, overrides_suffix
from planboot.experiments.store import RunStore
from planboot.io import atomic_path
from planboot.planning.demo import DemoSet
from planboot.registry import SB3_INITS
from planboot.tasks.spec import override_texts, task_from_dict, with_engine


def _writer_args(path: Path, fps: int) -> dict:
    if path.suffix == ".gif":
        return {"duration": 1000.0 / fps, "loop": 0}
    return {"fps": fps, "codec": "libx264", "macro_block_size": 2}  # frames are padded to even sizes


def write_video(frames: list[np.ndarray], path: str | Path, fps: int) -> Path:
    """Write RGB frames (H, W, 3) to ``path`` (.mp4 or .gif) atomically."""
    import imageio.v2 as imageio

    path = Path(path)
    if path.suffix not in (".mp4", ".gif"):
        raise ConfigError("--out", str(path), "a file name ending in .mp4 or .gif")
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".mp4":  # H.264 in yuv420p needs even sides: pad by one edge pixel if odd
        h, w = frames[0].shape[:2]
        frames = [np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge") for f in frames]
    with atomic_path(path) as tmp:
        imageio.mimwrite(tmp, frames, **_writer_args(path, fps))
    return path


# What --set may not change in render: the keys that decide the stored policy's shape and its demos.
RENDER_FIXED = ("name", "policy", "dmp", "mlp", "demos", "planning", "noise")


@dataclass(frozen=True)
class Executed:
    """What :meth:`StoredEpisode.execute` ran: the object's value at the end of the episode, and the
    learner whose policy ran (None for the planner's demonstration)."""

    object_final: float
    learner: Any = None


@dataclass(frozen=True)
class StoredEpisode:
    """One episode a run directory can replay: the planner's first demonstration of ``seed``
    (``demo``), or the noise-free evaluation episode of (``init``, ``seed``) after ``iteration``, as
    :func:`stored_episode` found it. ``task`` is the world it is executed in (the run's task, or
    another engine / ``--set``), ``run_task`` the run's own; ``what`` says it in words, ``stem`` is
    the default file name without suffix (``demo_0_seed0``, ``planner_seed0_iter3``, with
    ``_ENGINE`` / ``_set-HASH`` when the world differs)."""

    run_dir: Path
    task: Any
    run_task: Any
    demo: bool
    init: str
    seed: int
    iteration: int | None
    what: str
    stem: str
    demos_root: Path | None
    checkpoint: dict | None = None
    settings: dict | None = None

    def execute(self, env, on_step=None) -> Executed:
        """Run the episode in ``env`` (a :class:`~planboot.sim.env.PlanbootEnv` of ``task``), with
        ``on_step(step)`` after each control step: the demo tracked from its own start state by the
        tracking controller (``rollouts.demo_transitions``), or the stored policy's evaluation
        (``Learner.evaluate``) from the task's start, exactly as the run evaluated it."""
        if self.demo:
            ds = DemoSet.load(self.demos_root)
            tr = demo_transitions(env, ds.demos[0], self.task.sim.tracking_gain, on_step=on_step)
            return Executed(float(tr.q_object[-1]))
        learner = make_learner(self.task, env, self.init, self.settings)
        demos = DemoSet.load(self.demos_root) if self.demos_root is not None else None
        learner.init_policy(self.init, demos, self.seed)
        learner.load_state_dict(self.checkpoint)
        ev = learner.evaluate(on_step=on_step)
        return Executed(float(ev.object_final[0]), learner)


def stored_episode(
    run_dir: str | Path,
    *,
    seed: int = 0,
    init: str = "planner",
    iteration: int | None = None,
    demo: bool = False,
    engine: str | None = None,
    overrides=(),
    fixed: tuple[str, ...] = RENDER_FIXED,
) -> StoredEpisode:
    """Find in run directory ``run_dir`` the episode to replay: with ``demo`` the planner's first
    demonstration (of ``seed``, unless the demos are shared); else the policy of (``init``,
    ``seed``) after ``iteration`` (default: the newest stored iteration whose checkpoint is on disk),
    its checkpoint loaded. ``engine`` / ``overrides`` (``--set KEY=VALUE``) change the world it is
    executed in, not what was stored: a key whose top level is in ``fixed`` is refused. Anything
    missing is a :class:`~planboot.errors.PlanbootError` of one line saying what the run holds."""
    run_dir = Path(run_dir)
    cfg_path = run_dir / "config.json"
    if not cfg_path.is_file():
        raise RunDirectoryError(f"dir: {str(run_dir)!r} has no config.json; expected a run directory")
    try:
        exp = json.loads(cfg_path.read_text())["experiment"]
    except (OSError, ValueError, KeyError, TypeError):
        raise RunDirectoryError(
            f"dir: {str(cfg_path)!r} is not a run configuration; expected the config.json planboot run wrote"
        ) from None
    given = override_texts(overrides)
    for text in given:
        top = text.split("=", 1)[0].split(".")[0].strip()
        if top in fixed:
            raise ConfigError(
                "--set",
                text,
                f"a key of the world the policy is evaluated in, not of "
                f"{', '.join(fixed)} (those are the stored policy's and demonstrations')",
            )
    run_task = task_from_dict(exp["task"])
    # the run's files are found under its own spec (same name, same dirs): only the simulated world changes
    task = with_engine(task_from_dict(exp["task"], given) if given else run_task, engine)
    other = (f"_{task.sim.engine}" if task.sim.engine != run_task.sim.engine else "") + overrides_suffix(given)
    common = dict(run_dir=run_dir, task=task, run_task=run_task, demo=demo, init=init, seed=seed)
    if demo:
        demos_root = demo_dir(run_dir, run_task, "planner", seed)
        if not DemoSet.exists(demos_root):
            raise RunDirectoryError(
                f"--demo: {str(run_dir)!r} holds no planner demonstrations"
                + ("" if task.demos.shared else f" for seed {seed}")
            )
        what = f"planner demo 0 of seed {seed}" if not task.demos.shared else "planner demo 0"
        stem = (f"demo_0_seed{seed}" if not task.demos.shared else "demo_0") + other
        st = StoredEpisode(**common, iteration=None, what=what, stem=stem, demos_root=demos_root)
    else:
        seeds = list((exp.get("arm_seeds") or {}).get(init, exp["seeds"])) if init in exp["inits"] else []
        if init not in exp["inits"] or seed not in seeds:
            raise ConfigError(
                "--init/--seed",
                f"{init}/{seed}",
                f"an init of {exp['inits']} and a seed of "
                f"{seeds if init in exp['inits'] else exp['seeds']} (the run's)",
            )
        store = RunStore(run_dir)
        done = store.completed(run_task.name, init, seed)
        if not done:
            raise RunDirectoryError(f"--seed: {init} seed {seed} has no stored iteration in {str(run_dir)!r}")
        last = done[-1]["iteration"]
        kept = [r["iteration"] for r in done if store.checkpoint_path(init, seed, r["iteration"]).exists()]
        if iteration is None:
            iteration = kept[-1] if kept else last
        if not 0 <= iteration <= last:
            raise ConfigError(
                "--iteration",
                iteration,
                f"an iteration in 0..{last} (stored for {init} seed {seed}"
                + (f"; checkpoints of {_ranges(kept)})" if kept != list(range(last + 1)) else ")"),
            )
        ckpt = store.load_checkpoint(init, seed, iteration)
        if ckpt is None:
            have = f"checkpoints of iterations {_ranges(kept)}" if kept else "no checkpoint"
            why = (
                "; the run keeps only each run's newest checkpoint (--checkpoints last)" if store.keep == "last" else ""
            )
            raise RunDirectoryError(
                f"--iteration: the checkpoint of {init} seed {seed} iteration {iteration} is "
                f"missing; {init} seed {seed} has {have}{why}"
            )
        settings = (exp.get("sb3") or {}).get(init) if init in SB3_INITS else None
        st = StoredEpisode(
            **common,
            iteration=iteration,
            what=f"{init} seed {seed}, policy after iteration {iteration}",
            stem=f"{init}_seed{seed}_iter{iteration}{other}",
            demos_root=demo_dir(run_dir, run_task, init, seed),
            checkpoint=ckpt,
            settings=settings,
        )
    what = st.what
    if task.sim.engine != run_task.sim.engine:
        what += f", on {task.sim.engine} (the run's engine: {run_task.sim.engine})"
    if given:
        what += f", with --set {', '.join(given)}"
    return dataclasses.replace(st, what=what)


def _ranges(values: list[int]) -> str:
    """``[0, 1, 2, 5]`` as ``0..2, 5``."""
    out: list[str] = []
    prev = None
    for v in values:
        if prev is not None and v == prev + 1:
            out[-1] = f"{out[-1].split('..')[0]}..{v}"
        else:
            out.append(str(v))
        prev = v
    return ", ".join(out) or "none"


def render_run(
    run_dir: str | Path,
    *,
    seed: int = 0,
    init: str = "planner",
    iteration: int | None = None,
    demo: bool = False,
    out: str | Path | None = None,
    fps: int = 30,
    size: tuple[int, int] = (480, 360),
    engine: str | None = None,
    overrides=(),
) -> tuple[Path, str]:
    """Render one evaluation episode of (init, seed) after ``iteration`` (default: the newest stored
    iteration whose checkpoint is on disk, normally the last),
    or with ``demo`` the planner's first demonstration (of ``seed``, unless the demos are shared),
    from run directory ``run_dir``, on the run's engine or on ``engine`` (the default file name
    then ends in ``_ENGINE``). ``overrides`` (``--set KEY=VALUE``) are set in the run's task before
    ``engine`` (the default file name then ends in ``_set-HASH``): the stored policy evaluated in
    another world (a longer horizon, another contact model). They may not change what the stored
    policy and demonstrations are (``RENDER_FIXED``). The episode is found and executed by
    :func:`stored_episode` (``planboot export`` replays the same one)."""
    st = stored_episode(
        run_dir, seed=seed, init=init, iteration=iteration, demo=demo, engine=engine, overrides=overrides
    )
    task = st.task
    out = Path(out) if out is not None else st.run_dir / "videos" / f"{st.stem}.mp4"
    if out.suffix not in (".mp4", ".gif"):
        raise ConfigError("--out", str(out), "a file name ending in .mp4 or .gif")
    w, h = size
    frames: list[np.ndarray] = []
    with suites.make_env(task) as env:
        every = max(1, int(round(task.sim.control_hz / fps)))
        target = _target(task)
        reach = np.linalg.norm(np.subtract(_object_position(task), task.robot.base_position))
        distance = max(1.6, 1.0 + 1.2 * float(reach))
        fps_video = int(round(task.sim.control_hz / every))

        def grab(step: int) -> None:
            if step % every == 0:
                frames.append(env.engine.camera_image(w, h, target=target, distance=distance))

        q_final = st.execute(env, on_step=grab).object_final
    write_video(frames, out, fps_video)
    return out, f"{st.what}; {len(frames)} frames at {fps_video} fps; object ended at {q_final:.3f}"


def _object_position(task) -> np.ndarray:
    """Where the object is: its base, or for a suite's task (whose object is a joint of the suite's
    scene) its grasp point at the start (``Suite.object_position``)."""
    return suites.of(task).object_position(task)


def _target(task) -> list[float]:
    """Look between the robot's base and the object."""
    a = np.asarray(task.robot.base_position, dtype=float)
    b = _object_position(task)
    t = 0.4 * a + 0.6 * b
    t[2] = max(float(b[2]), 0.3)
    return t.tolist()

"""Watching runs in the tools people already use: TensorBoard and Weights & Biases (``--log``).

A run directory stays the record (results.csv, updates/*.jsonl); a tracker is a copy of the same
numbers, written as each row and each update is stored, by whatever process runs the (init, seed):

``tensorboard`` (the ``tensorboard`` extra)
    event files in ``RUN_DIR/logs/tensorboard/INIT_seedS/``: ``eval/normalized_return``,
    ``eval/return``, ``eval/success``, ``eval/object_final``, ``eval/episodes`` by iteration,
    ``samples/normalized_return`` by environment episodes (to compare arms at equal samples), and
    every scalar of the search's update statistics as ``search/NAME`` (what updates/*.jsonl holds).
    ``tensorboard --logdir RUN_DIR/logs/tensorboard`` shows every arm and seed.
``wandb`` (the ``wandb`` extra)
    the same numbers in one W&B run per (init, seed), grouped by task and arm, with the experiment's
    configuration. Offline unless ``WANDB_MODE`` says otherwise (no network needed; ``wandb sync
    RUN_DIR/logs/wandb/offline-run-*`` uploads later); ``WANDB_PROJECT`` names the project
    (default ``planboot``). A resumed run continues the same W&B run (its id is derived from the
    run directory, task, arm and seed).

Resuming loses nothing: a tracker that has no files yet for an (init, seed) whose rows already
exist (``--log`` added to an existing run directory) first copies the stored rows and updates. An
update redone on resume is not logged twice.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Sequence
from pathlib import Path

from planboot.errors import ConfigError

TRACKERS = ("tensorboard", "wandb")
ROW_KEYS = ("normalized_return", "return", "success", "object_final", "episodes")


def check_trackers(names: Sequence[str] | str | None) -> tuple[str, ...]:
    """The trackers ``names`` (a list or a comma-separated string), each installed; a one-line error
    naming the one that is unknown or whose extra is missing."""
    if names is None:
        return ()
    if isinstance(names, str):
        names = [n for n in names.split(",") if n.strip()]
    if list(names) == ["none"]:
        return ()
    out = []
    for n in names:
        n = n.strip()
        if n not in TRACKERS:
            raise ConfigError("--log", n, f"a comma-separated list of {', '.join(TRACKERS)}, or none")
        try:
            if n == "tensorboard":
                import tensorboard  # noqa: F401 (torch's SummaryWriter needs it)
            else:
                import wandb  # noqa: F401
        except ImportError:
            raise ConfigError("--log", n, f"an installed {n} (pip install -c constraints.txt -e '.[{n}]')") from None
        if n not in out:
            out.append(n)
    return tuple(out)


def _numbers(stats: dict, prefix: str) -> dict[str, float]:
    """The finite numbers of a statistics dict (and of dicts one level down), by tag."""
    out = {}
    for k, v in stats.items():
        if isinstance(v, dict):
            out.update(_numbers(v, f"{prefix}{k}/"))
        elif isinstance(v, bool):
            out[f"{prefix}{k}"] = float(v)
        elif isinstance(v, (int, float)) and math.isfinite(float(v)):
            out[f"{prefix}{k}"] = float(v)
        elif hasattr(v, "item") and getattr(v, "ndim", 1) == 0:  # a numpy scalar
            x = float(v.item())
            if math.isfinite(x):
                out[f"{prefix}{k}"] = x
    return out


def row_scalars(row: dict) -> dict[str, float]:
    """A results row's numbers as tracker tags."""
    return {f"eval/{k}": float(row[k]) for k in ROW_KEYS}


class _TensorBoard:
    def __init__(self, root: Path, init: str, seed: int):
        from torch.utils.tensorboard import SummaryWriter

        self.dir = root / "logs" / "tensorboard" / f"{init}_seed{seed}"
        self.new = not self.dir.exists()
        self.writer = SummaryWriter(log_dir=str(self.dir))

    def row(self, row: dict) -> None:
        it = int(row["iteration"])
        for tag, v in row_scalars(row).items():
            self.writer.add_scalar(tag, v, it)
        self.writer.add_scalar("samples/normalized_return", float(row["normalized_return"]), int(row["episodes"]))
        self.writer.flush()  # a killed worker loses nothing it stored

    def update(self, iteration: int, stats: dict) -> None:
        for tag, v in _numbers(stats, "search/").items():
            self.writer.add_scalar(tag, v, int(iteration))
        self.writer.flush()

    def close(self) -> None:
        self.writer.close()


class _Wandb:
    def __init__(self, root: Path, task: str, init: str, seed: int, config: dict):
        import wandb

        d = root / "logs"
        self.new = not (d / "wandb").exists() or not any((d / "wandb").glob(f"*{self._id(root, task, init, seed)}*"))
        d.mkdir(parents=True, exist_ok=True)
        self.run = wandb.init(
            project=os.environ.get("WANDB_PROJECT", "planboot"),
            group=f"{task}/{init}",
            name=f"{task}/{init}/seed {seed}",
            id=self._id(root, task, init, seed),
            resume="allow",
            dir=str(d),
            mode=os.environ.get("WANDB_MODE", "offline"),
            config={"task": task, "init": init, "seed": seed, "experiment": config},
            reinit="create_new",
            settings=wandb.Settings(silent=True, console="off"),
        )
        self.step = -1

    @staticmethod
    def _id(root: Path, task: str, init: str, seed: int) -> str:
        h = hashlib.sha256(str(root.resolve()).encode()).hexdigest()[:8]
        return f"{task}-{init}-seed{seed}-{h}".replace("/", "-")

    def row(self, row: dict) -> None:
        self.step = int(row["iteration"])
        self.run.log({**row_scalars(row), "iteration": self.step}, step=self.step)

    def update(self, iteration: int, stats: dict) -> None:
        if int(iteration) >= self.step:  # W&B's steps only go forward
            self.run.log(_numbers(stats, "search/"), step=int(iteration))

    def close(self) -> None:
        self.run.finish()


class RunTracker:
    """The trackers of one (init, seed) run: fed each stored row and update (``runner.run_one``)."""

    def __init__(self, names: Sequence[str], store, task: str, init: str, seed: int):
        self.backends = []
        self.logged_updates = {u["iteration"] for u in store.updates(init, seed)}
        config = store.config().get("experiment", {})
        for n in names:
            b = (
                _TensorBoard(store.root, init, seed)
                if n == "tensorboard"
                else _Wandb(store.root, task, init, seed, config)
            )
            if b.new:  # rows stored before this tracker existed: copied first (nothing is lost)
                updates = {u["iteration"]: u for u in store.updates(init, seed)}
                for row in store.completed(task, init, seed):
                    b.row(row)
                    if row["iteration"] in updates:
                        b.update(
                            row["iteration"], {k: v for k, v in updates[row["iteration"]].items() if k != "iteration"}
                        )
            self.backends.append(b)

    def row(self, row: dict) -> None:
        for b in self.backends:
            b.row(row)

    def update(self, iteration: int, stats: dict) -> None:
        if iteration in self.logged_updates:  # redone on resume: already logged
            return
        self.logged_updates.add(iteration)
        for b in self.backends:
            b.update(iteration, stats)

    def close(self) -> None:
        for b in self.backends:
            b.close()

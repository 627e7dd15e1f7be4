"""A demonstration as plain data (:class:`Demo`: time stamps, joint positions and velocities, the
object path it was planned for, the per-stage report) and the set an experiment starts from
(:class:`DemoSet`: the kept demos and the state-action pairs their execution recorded), each saved as
``.npz`` arrays plus a ``.json`` report. What Algorithm 2 returns (``planning.demos``) and what a
recorded demonstration becomes (``planning.demo_file``, ``robot.bags``); it imports nothing of the
planner.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planboot.io import atomic_write_json, load_npz, save_npz


@dataclass
class Demo:
    """A demonstration: joint trajectory sampled at ``t`` plus what it was planned for.

    Attributes
    ----------
    t:
        (m,) time stamps, s, from 0.
    q, qd:
        (m, d) joint positions (rad) and velocities (rad/s).
    object_q:
        (m,) object joint value the plan expects at each time stamp (start during the approach).
    object_plan:
        (n,) the object path T_O from stage 1.
    report:
        Per-stage report: seconds, sizes, how far the robot got and why it stopped.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    object_q: np.ndarray
    object_plan: np.ndarray
    report: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions and velocities at ``times`` (linear interpolation; held at the ends)."""
        q = np.stack([np.interp(times, self.t, self.q[:, j]) for j in range(self.q.shape[1])], axis=1)
        qd = np.stack(
            [np.interp(times, self.t, self.qd[:, j], left=0.0, right=0.0) for j in range(self.q.shape[1])], axis=1
        )
        return q, qd

    def save(self, stem: str | Path) -> None:
        stem = Path(stem)
        save_npz(
            stem.with_suffix(".npz"),
            {"t": self.t, "q": self.q, "qd": self.qd, "object_q": self.object_q, "object_plan": self.object_plan},
        )
        atomic_write_json(stem.with_suffix(".json"), self.report)

    @classmethod
    def load(cls, stem: str | Path) -> Demo:
        stem = Path(stem)
        a = load_npz(stem.with_suffix(".npz"))
        report = json.loads(stem.with_suffix(".json").read_text()) if stem.with_suffix(".json").exists() else {}
        return cls(a["t"], a["q"], a["qd"], a["object_q"], a["object_plan"], report)


@dataclass
class DemoSet:
    """The demonstrations an experiment starts from, and what executing them in the simulator gave.

    Attributes
    ----------
    demos:
        The kept demonstrations (a demo whose execution fell short is dropped, see ``report``).
    obs, actions:
        (M, n_obs) and (M, d) state-action pairs of all kept demos, recorded by executing each in
        the simulator with the env's tracking controller over the task's horizon.
    episode:
        (M,) index into ``demos`` of each pair.
    report:
        ``planned``, ``kept``, ``dropped`` (with reasons) and per-demo execution results.
    """

    demos: list[Demo]
    obs: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    report: dict

    def save(self, root: str | Path) -> None:
        root = Path(root)
        for i, d in enumerate(self.demos):
            d.save(root / f"demo_{i}")
        save_npz(root / "transitions.npz", {"obs": self.obs, "actions": self.actions, "episode": self.episode})
        atomic_write_json(root / "report.json", self.report)  # written last: marks the set complete

    @classmethod
    def load(cls, root: str | Path) -> DemoSet:
        root = Path(root)
        report = json.loads((root / "report.json").read_text())
        demos = [Demo.load(root / f"demo_{i}") for i in range(len(report["kept"]))]
        tr = load_npz(root / "transitions.npz")
        return cls(demos, tr["obs"], tr["actions"], tr["episode"], report)

    @staticmethod
    def exists(root: str | Path) -> bool:
        return (Path(root) / "report.json").exists()

    def in_context(self, index: int) -> DemoSet:
        """The demos planned in training scene ``index`` of a varied task (``report["context_index"]``;
        a demo of a task of one scene is in scene 0), their pairs, and the executions of that scene
        in ``report["executed"]`` (what the ``episodes`` column counts)."""
        keep = [k for k, d in enumerate(self.demos) if d.report.get("context_index", 0) == index]
        rows = np.isin(self.episode, keep)
        renumber = {k: i for i, k in enumerate(keep)}
        report = {
            **self.report,
            "kept": [self.report["kept"][k] for k in keep],
            "executed": [e for e in self.report.get("executed", []) if e.get("context_index", 0) == index],
        }
        return DemoSet(
            [self.demos[k] for k in keep],
            self.obs[rows],
            self.actions[rows],
            np.array([renumber[int(e)] for e in self.episode[rows]], dtype=self.episode.dtype),
            report,
        )


__all__ = ["Demo", "DemoSet"]

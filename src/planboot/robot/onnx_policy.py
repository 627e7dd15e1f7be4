"""A feedback policy as a robot gets it, and the robot's side of running it (``onnxruntime``).

:class:`ExportedPolicy` is what ``robot.feedback.export_policy`` makes and ``planboot export
--format onnx`` writes: the ONNX graph of the policy's mean action and its JSON document (format
:data:`FORMAT`, described in ``robot.feedback``). :class:`OnnxActor` runs it one observation at a
time, as a robot's control loop does (``robot.interface.SimRobot.run_feedback``).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from planboot.errors import PlanbootError

FORMAT = "planboot.onnx-policy"
VERSION = 1
INPUT, OUTPUT = "obs", "action"


@dataclass(frozen=True)
class ExportedPolicy:
    """A feedback policy as a robot gets it: ``onnx`` (the graph's bytes) and ``doc`` (its JSON
    document, :func:`policy_document`). ``digest``: SHA-256 of both (the bytes, then the document's
    canonical JSON), what a robot keeps it by."""

    onnx: bytes
    doc: dict

    @property
    def digest(self) -> str:
        h = hashlib.sha256(self.onnx)
        h.update(json.dumps(self.doc, sort_keys=True).encode())
        return h.hexdigest()

    def std(self) -> np.ndarray | None:
        s = self.doc.get("exploration", {}).get("std")
        return None if s is None else np.asarray(s, float)


class OnnxActor:
    """An exported policy run by ``onnxruntime`` (one thread), one observation at a time:
    :meth:`act` ``(obs, z)`` is ``mean(obs) + std ⊙ z`` (``z`` None: the mean)."""

    def __init__(self, policy: ExportedPolicy, obs_dim: int, act_dim: int):
        try:
            import onnxruntime as ort
        except ImportError:
            raise PlanbootError("robot: onnxruntime is not installed (pip install 'planboot[robot]')") from None
        doc = policy.doc
        if doc.get("format") != FORMAT or doc.get("version") != VERSION:
            raise PlanbootError(
                f"robot: a policy document of format {doc.get('format')!r} version {doc.get('version')!r}; "
                f"expected {FORMAT!r} version {VERSION}"
            )
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(policy.onnx, opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception kinds
            raise PlanbootError(f"robot: the policy's ONNX graph does not load ({str(e).splitlines()[0]})") from None
        self.std = policy.std()
        if self.std is not None and self.std.shape != (act_dim,):
            raise PlanbootError(f"robot: exploration std of shape {self.std.shape}; expected ({act_dim},)")
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self._x = np.zeros((1, obs_dim))
        out = self.mean(self._x[0])
        if out.shape != (act_dim,):
            raise PlanbootError(f"robot: the policy's action has shape {out.shape}; expected ({act_dim},)")

    def mean(self, obs: np.ndarray) -> np.ndarray:
        self._x[0] = obs
        return np.asarray(self.session.run(None, {INPUT: self._x})[0][0], dtype=float)

    def act(self, obs: np.ndarray, z: np.ndarray | None) -> np.ndarray:
        a = self.mean(obs)
        return a if z is None else a + self.std * z

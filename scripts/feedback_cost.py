"""What a feedback policy costs on a robot: the bytes sent per iteration and per episode, and the CPU time.

    python scripts/feedback_cost.py [--episodes 20] [--publish]

On the microwave's MLP (the task's (32, 32) Gaussian MLP, seed 0's random initialisation: the sizes
are the architecture's), through a ``planboot robot-server`` in a thread of this process
(``robot.network.RobotServer`` over TCP on 127.0.0.1, a ``SimRobot`` without added effects):

* per iteration: the ``policy`` request (the ONNX graph and its JSON document), and the client's
  CPU time to export the policy (``robot.feedback.export_policy``, after a first export has
  imported the exporter);
* per episode: the ``run_policy`` request (the episode's noise, 300 x 7 float64) and its reply (the
  measured q_R and q_O, the velocities sent and the policy's actions), and the CPU time the
  server's control loop takes for an episode (the simulator and ``onnxruntime``), beside the CPU
  time of the same episode stepped in this process with torch's actor (``sim.episode.run_policy``).

Bytes are the ZeroMQ frames' payloads. CPU times are ``time.thread_time`` of the thread that does
the work, so they do not count waiting for a loaded machine; the median over ``--episodes``.
``--publish`` stores the numbers in ``docs/runs/feedback-cost.json`` and writes the table between
``docs/robot.md``'s ``<!-- feedback-cost -->`` lines (:func:`block`), with the command, the commit
and the CPU kind; ``tests/robot/test_feedback_cost.py`` regenerates the table from the stored
numbers and checks the byte counts against today's code.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
STORED = REPO / "docs" / "runs" / "feedback-cost.json"
DOC = REPO / "docs" / "robot.md"
NAME = "feedback-cost"
COMMAND = "python scripts/feedback_cost.py --publish"


def microwave_policy():
    """The microwave's MLP as a feedback policy (seed 0, the random arm's initialisation), its task and env."""
    from planboot import suites
    from planboot.experiments.learners import MLPLearner
    from planboot.tasks.spec import load_task

    task = load_task("microwave")
    env = suites.make_env(task)
    learner = MLPLearner(task, env)
    learner.init_policy("random", None, 0)
    return learner.feedback_policy(), task, env


def message_bytes(exported, n: int, d: int) -> dict:
    """The payload bytes of the protocol's messages for ``exported`` and an episode of ``n`` steps."""
    from planboot.robot.network import _pack

    def size(frames):
        return sum(len(f) for f in frames)

    policy = size(
        _pack({"op": "policy", "digest": exported.digest, "doc": exported.doc, "attempt": 0}, {"onnx": exported.onnx})
    )
    z = np.zeros((n, d))
    request = size(_pack({"op": "run_policy", "id": "0" * 32, "policy": exported.digest, "attempt": 0}, {"noise": z}))
    meta = {"ok": True, "n_valid": n, "fault": None, "left_rest": None, "success": False, "seconds": 0.123456789}
    reply = size(
        _pack(
            meta,
            {
                "q_robot": np.zeros((n + 1, d)),
                "q_object": np.zeros(n + 1),
                "actions": z,
                "policy_actions": z,
            },
        )
    )
    return {
        "policy_message": policy,
        "onnx": len(exported.onnx),
        "document": len(json.dumps(exported.doc).encode()),
        "episode_request": request,
        "episode_reply": reply,
    }


def measure(episodes: int) -> dict:
    from planboot.robot.feedback import export_policy
    from planboot.robot.interface import SimRobot
    from planboot.robot.network import RemoteRobot, RobotServer
    from planboot.sim.episode import run_policy

    policy, task, env = microwave_policy()
    export_policy(policy, task)  # the first export imports the exporter
    t = time.thread_time()
    exported = export_policy(policy, task)
    export_cpu = time.thread_time() - t
    n, d = task.n_steps, env.n_joints

    robot = SimRobot(task)
    loop_cpu: list[float] = []
    real = robot.run_feedback

    def timed(*args, **kw):  # in the server's thread
        t0 = time.thread_time()
        ep = real(*args, **kw)
        loop_cpu.append(time.thread_time() - t0)
        return ep

    robot.run_feedback = timed
    server = RobotServer(robot, "tcp://127.0.0.1:0")
    endpoint = server.bind()
    stop = threading.Event()
    thread = threading.Thread(target=server.serve, args=(stop, 20), daemon=True)
    thread.start()
    remote = RemoteRobot(endpoint)
    local_cpu = []
    try:
        rng = np.random.default_rng(0)
        for _ in range(episodes):
            noise = rng.standard_normal((n, d))
            remote.run_feedback(exported, noise)
            sample_rng = np.random.default_rng(1)
            t0 = time.thread_time()
            run_policy(env, policy.act(sample_rng))
            local_cpu.append(time.thread_time() - t0)
    finally:
        remote.close()
        stop.set()
        thread.join(5)
        server.close()
        robot.close()
        env.close()
    return {
        "task": task.name,
        "steps": n,
        "joints": d,
        "hidden": list(task.mlp.hidden),
        "episodes": episodes,
        "bytes": message_bytes(exported, n, d),
        "export_cpu_s": export_cpu,
        "robot_loop_cpu_s": statistics.median(loop_cpu),
        "stepped_cpu_s": statistics.median(local_cpu),
    }


def block(m: dict) -> str:
    """The table of measurement ``m`` (what ``--publish`` stores), with its provenance line."""
    from planboot.cpu_kind import kind_label

    b = m["bytes"]
    per_step = m["robot_loop_cpu_s"] / m["steps"] * 1e6
    rows = [
        "| sent | when | bytes | CPU time |",
        "| --- | --- | ---: | ---: |",
        f"| the policy: ONNX graph ({b['onnx']:,} B) and its document ({b['document']:,} B) | once per "
        f"iteration (and to a restarted server) | {b['policy_message']:,} | export {m['export_cpu_s']:.2f} s (client) |",
        f"| an episode's request: its noise, {m['steps']} × {m['joints']} float64 | every episode | "
        f"{b['episode_request']:,} | |",
        f"| the episode's reply: q_R, q_O, velocities sent, policy actions | every episode | "
        f"{b['episode_reply']:,} | robot's loop {m['robot_loop_cpu_s'] * 1e3:.0f} ms ({per_step:.0f} µs a step) |",
        f"| (the same episode stepped in process, torch's actor) | | | {m['stepped_cpu_s'] * 1e3:.0f} ms |",
    ]
    prov = m["provenance"]
    commit = prov["git"]["commit"][:10] + (" (dirty)" if prov["git"]["dirty"] else "")
    rows.append("")
    rows.append(
        f"Command: `{COMMAND}` ({m['task']}'s MLP {tuple(m['hidden'])}, median of {m['episodes']} episodes; CPU "
        f"time of the working thread). Commit {commit}; CPU kind: {kind_label(prov['cpu'])}; stored in "
        "`docs/runs/feedback-cost.json`."
    )
    return "\n".join(rows) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--publish", action="store_true", help="store the numbers and write docs/robot.md's table")
    args = ap.parse_args()
    from planboot.cpu_kind import cpu_kind
    from planboot.experiments.run_config import git_state

    m = measure(args.episodes)
    m["provenance"] = {"git": git_state(), "cpu": cpu_kind()}
    if not args.publish:
        print(json.dumps(m, indent=2))
        print(block(m))
        return
    from publish_run import replace_block

    STORED.write_text(json.dumps(m, indent=2) + "\n")
    DOC.write_text(replace_block(DOC.read_text(), NAME, block(m)))
    print(f"wrote {STORED} and {DOC} ({NAME})")


if __name__ == "__main__":
    main()

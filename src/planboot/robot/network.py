"""The robot interface over the network, on ZeroMQ: ``planboot robot-server`` and its client.

**Transport.** ZeroMQ request-reply over TCP: the client's REQ socket, the server's ROUTER socket
(so that it can leave a request unanswered, as a lost reply would be). A message is a multipart
message: a UTF-8 JSON header, then one frame per array (float64, little-endian, C order; the header
lists each array's name and shape, and a third element ``"u1"`` for raw bytes). Requests:

``{"op": "info"}``
    the server's :class:`~planboot.robot.interface.RobotInfo`.
``{"op": "execute", "id": ID, "attempt": K, "gain": k, "arrays": [...]}`` + velocities [, positions] [, start]
    one episode (:class:`~planboot.robot.interface.Command`); the reply's arrays are ``q_robot``,
    ``q_object``, ``actions`` and its header ``n_valid``, ``fault``, ``left_rest``, ``success``, ``seconds``.

``{"op": "policy", "digest": D, "doc": {...}, "arrays": [["onnx", [n], "u1"]]}`` + the graph's bytes
    a feedback policy (``robot.onnx_policy.ExportedPolicy``: its ONNX graph and its JSON document);
    the server keeps the last ``POLICIES`` by digest (the SHA-256 it checks again).
``{"op": "run_policy", "id": ID, "attempt": K, "policy": D, "arrays": [...]}`` [+ noise (N, d)] [+ start (d,)]
    one episode of policy ``D`` in the robot's control loop (``run_feedback``); the reply is an
    episode's, with ``policy_actions`` too. A server that does not hold ``D`` (a restarted one)
    answers ``{"ok": true, "need": "policy"}``: the client sends the policy and asks again.

A reply is ``{"ok": true, ...}`` or ``{"ok": false, "error": "one line"}`` (a refused command: bad
shapes, non-finite values, a safety violation checked again on the robot's side).

**Two timeouts.** A client's first request waits for the connection's handshake (ZeroMQ's own,
which a server completes even while its robot runs an episode): ``handshake`` s (default 5), on a
new socket each of ``handshake_retries + 1`` attempts (default 2), then one line naming the address
and what to check (:meth:`RemoteRobot.connect`). Every request then waits for its reply as follows.

**Reliability** (the ZeroMQ guide's "lazy pirate" client): a request unanswered within the
client's timeout is sent again on a new socket (a REQ socket cannot send twice), up to ``retries``
times, then :class:`~planboot.robot.interface.RobotError`. The server keeps its last replies by
request id, so a retried episode that the robot already executed is answered from them and not run
twice; a restarted server runs it again. A reply never arrives half: ZeroMQ delivers whole
messages or none. The episode whose connection dropped is retried, never half-stored: the learner
sees only a whole episode or an error.
"""

from __future__ import annotations

import json
import logging
import time
import uuid
from collections import OrderedDict
from urllib.parse import parse_qs, urlsplit

import numpy as np

from planboot.errors import ConfigError, PlanbootError
from planboot.robot.interface import (
    Command,
    Episode,
    HardwareEffects,
    RobotError,
    RobotInfo,
    RobotInterface,
    SimRobot,
    feedback_digest,
)

log = logging.getLogger("planboot")
DEFAULT_TIMEOUT = 60.0  # s a reply may take: an episode's reset and execution, and the network
DEFAULT_RETRIES = 5
HANDSHAKE_TIMEOUT = 5.0  # s the first connection may take: a server that is there answers at once
HANDSHAKE_RETRIES = 1
REPLY_CACHE = 16  # replies the server keeps for retried requests
POLICIES = 4  # feedback policies the server keeps (by digest)


def parse_address(text: str) -> tuple[str, float, int]:
    """``tcp://HOST:PORT[?timeout=S&retries=N&handshake=S&handshake_retries=N]`` as (the ZeroMQ
    endpoint, timeout s, retries); :class:`ConfigError` naming ``--robot`` otherwise."""
    o = address_options(text)
    return o["endpoint"], o["timeout"], o["retries"]


def address_options(text: str) -> dict:
    """Every part of a robot address: ``endpoint``, ``timeout`` and ``retries`` (a request's reply),
    ``handshake`` and ``handshake_retries`` (the first connection's: :meth:`RemoteRobot.connect`);
    :class:`ConfigError` naming ``--robot`` for a bad one."""
    accepted = (
        "tcp://HOST:PORT (a planboot robot-server), optionally "
        "?timeout=SECONDS&retries=N&handshake=SECONDS&handshake_retries=N"
    )
    try:
        u = urlsplit(text)
        port = u.port
    except ValueError:
        raise ConfigError("--robot", text, accepted) from None
    if u.scheme != "tcp" or not u.hostname or port is None or u.path not in ("", "/"):
        raise ConfigError("--robot", text, accepted)
    q = parse_qs(u.query, keep_blank_values=True)
    defaults = {
        "timeout": DEFAULT_TIMEOUT,
        "retries": DEFAULT_RETRIES,
        "handshake": HANDSHAKE_TIMEOUT,
        "handshake_retries": HANDSHAKE_RETRIES,
    }
    unknown = set(q) - set(defaults)
    if unknown:
        raise ConfigError("--robot", text, f"{accepted} (unknown option {sorted(unknown)[0]!r})")
    try:
        o = {k: type(v)(q[k][-1]) if k in q else v for k, v in defaults.items()}
    except ValueError:
        raise ConfigError(
            "--robot", text, f"{accepted} (timeout and handshake a number of seconds, retries a whole number)"
        ) from None
    if not all(0 < o[k] <= 3600 for k in ("timeout", "handshake")) or not all(
        0 <= o[k] <= 100 for k in ("retries", "handshake_retries")
    ):
        raise ConfigError(
            "--robot",
            text,
            f"{accepted} with 0 < timeout, handshake <= 3600 and 0 <= retries, handshake_retries <= 100",
        )
    return {"endpoint": f"tcp://{u.hostname}:{port}", **o}


def endpoint_of(text: str) -> str:
    """The robot's endpoint without the client's options (what a run directory records)."""
    return parse_address(text)[0]


# ------------------------------------------------------------------------------------------------
# Messages
# ------------------------------------------------------------------------------------------------


def _pack(header: dict, arrays: dict[str, np.ndarray | bytes]) -> list[bytes]:
    """A message: ``arrays`` of floats go as float64, ``bytes`` as they are (listed with ``"u1"``)."""
    spec = [[k, [len(a)], "u1"] if isinstance(a, bytes) else [k, list(np.shape(a))] for k, a in arrays.items()]
    header = {**header, "arrays": spec}
    return [json.dumps(header).encode()] + [
        a if isinstance(a, bytes) else np.ascontiguousarray(a, dtype="<f8").tobytes() for a in arrays.values()
    ]


def _unpack(frames: list[bytes]) -> tuple[dict, dict[str, np.ndarray]]:
    """Header and arrays of a message; ValueError for a malformed one."""
    if not frames:
        raise ValueError("an empty message")
    try:
        header = json.loads(frames[0].decode())
    except (UnicodeDecodeError, ValueError):
        raise ValueError("a header that is not JSON") from None
    if not isinstance(header, dict):
        raise ValueError("a header that is not a JSON object")
    spec = header.get("arrays", [])
    if not isinstance(spec, list) or len(spec) != len(frames) - 1:
        raise ValueError(
            f"{len(frames) - 1} array frames for a header that lists {len(spec) if isinstance(spec, list) else '?'}"
        )
    arrays = {}
    for entry, buf in zip(spec, frames[1:]):
        if not isinstance(entry, list) or len(entry) not in (2, 3):
            raise ValueError(f"array entry {entry!r}")
        name, shape = entry[:2]
        if not isinstance(shape, list) or not all(isinstance(s, int) and s >= 0 for s in shape):
            raise ValueError(f"array {name!r} has shape {shape!r}")
        if len(entry) == 3:
            if entry[2] != "u1" or len(shape) != 1 or len(buf) != shape[0]:
                raise ValueError(f"bytes {name!r}: {len(buf)} bytes for {entry[1:]!r}")
            arrays[name] = bytes(buf)
            continue
        if len(buf) != 8 * int(np.prod(shape, dtype=np.int64)):
            raise ValueError(f"array {name!r}: {len(buf)} bytes for shape {shape}")
        arrays[name] = np.frombuffer(buf, dtype="<f8").reshape(shape).astype(float)
    return header, arrays


# ------------------------------------------------------------------------------------------------
# The client
# ------------------------------------------------------------------------------------------------


class RemoteRobot:
    """A :class:`~planboot.robot.interface.RobotInterface` served by ``planboot robot-server`` at
    ``address`` (``tcp://HOST:PORT[?timeout=S&retries=N&handshake=S&handshake_retries=N]``).

    Two timeouts: the first request waits for the connection's handshake (:meth:`connect`:
    ``handshake`` s, ``handshake_retries`` more times), then every request for its reply
    (``timeout`` s, ``retries`` more times)."""

    def __init__(self, address: str):
        import zmq

        self.address = address
        self.endpoint, self.timeout, self.retries = parse_address(address)
        o = address_options(address)
        self.handshake, self.handshake_retries = o["handshake"], o["handshake_retries"]
        self._zmq = zmq
        self._ctx = zmq.Context()
        self._sock = None
        self._info: RobotInfo | None = None
        self.reconnects = 0
        self.handshake_attempts = 0
        self._connected = False
        self._policy_sent: str | None = None  # the digest of the feedback policy the server was sent last

    def connect(self) -> None:
        """The handshake: wait until a ZeroMQ peer at the endpoint has completed the connection's
        handshake (ZMTP; a server's I/O thread answers it even while its robot runs an episode),
        at most ``handshake`` s, on a new socket each of ``handshake_retries + 1`` attempts; then
        :class:`RobotError` in one line naming the address and what to check. Nothing listening
        there, a host that does not answer, or something that is not ZeroMQ: the same line, in
        seconds instead of the ``timeout`` × ``retries`` of a request. Once connected, a no-op."""
        if self._connected:
            return
        zmq = self._zmq
        for attempt in range(self.handshake_retries + 1):
            self.handshake_attempts += 1
            sock = self._ctx.socket(zmq.REQ)
            sock.setsockopt(zmq.LINGER, 0)
            monitor = sock.get_monitor_socket(zmq.EVENT_HANDSHAKE_SUCCEEDED)
            try:
                sock.connect(self.endpoint)
                answered = bool(monitor.poll(int(self.handshake * 1000)))
            finally:
                sock.disable_monitor()
                monitor.close(linger=0)
            if answered:
                self._drop_socket()
                self._sock, self._connected = sock, True
                return
            sock.close(linger=0)
            log.info(
                "planboot: robot %s: no handshake in %.3g s (attempt %d of %d)",
                self.endpoint,
                self.handshake,
                attempt + 1,
                self.handshake_retries + 1,
            )
        raise RobotError(
            f"robot {self.endpoint}: no answer to the connection handshake after {self.handshake_retries + 1} "
            f"attempts of {self.handshake:.3g} s each; check that planboot robot-server is running on that "
            "host and port (its --host and --port) and that this machine reaches it (the address, a firewall)"
        )

    def _socket(self):
        if self._sock is None:
            zmq = self._zmq
            self._sock = self._ctx.socket(zmq.REQ)
            self._sock.setsockopt(zmq.LINGER, 0)
            self._sock.connect(self.endpoint)
        return self._sock

    def _drop_socket(self) -> None:
        if self._sock is not None:
            self._sock.close(linger=0)
            self._sock = None

    def _request(self, header: dict, arrays: dict, timeout: float | None = None) -> tuple[dict, dict]:
        what = header["op"]
        timeout = self.timeout if timeout is None else timeout
        self.connect()
        for attempt in range(self.retries + 1):
            sock = self._socket()
            sock.send_multipart(_pack({**header, "attempt": attempt}, arrays))
            if sock.poll(int(timeout * 1000)):
                try:
                    reply, out = _unpack(sock.recv_multipart())
                except ValueError as e:
                    raise RobotError(f"robot {self.endpoint}: a malformed reply to {what!r} ({e})") from None
                if not reply.get("ok"):
                    raise RobotError(
                        f"robot {self.endpoint}: refused {what!r}: {reply.get('error', 'no reason given')}"
                    )
                return reply, out
            self._drop_socket()  # a REQ socket waits for its reply forever: start a new one
            self.reconnects += 1
            if attempt < self.retries:
                log.warning(
                    "planboot: robot %s: no reply to %r in %.3g s (attempt %d of %d); reconnecting and "
                    "sending it again",
                    self.endpoint,
                    what,
                    timeout,
                    attempt + 1,
                    self.retries + 1,
                )
        raise RobotError(
            f"robot {self.endpoint}: no reply to {what!r} after {self.retries + 1} attempts of "
            f"{timeout:.3g} s each; expected a planboot robot-server there (is it running?)"
        )

    def info(self) -> RobotInfo:
        if self._info is None:
            reply, _ = self._request({"op": "info"}, {})
            try:
                self._info = RobotInfo.from_dict(reply["info"])
            except (KeyError, TypeError) as e:
                raise RobotError(
                    f"robot {self.endpoint}: its info lacks {e}; expected a planboot robot-server"
                ) from None
        return self._info

    def execute(self, command: Command) -> Episode:
        arrays = {"velocities": command.velocities}
        if command.positions is not None:
            arrays["positions"] = command.positions
        if command.start is not None:
            arrays["start"] = command.start
        reply, a = self._request({"op": "execute", "id": uuid.uuid4().hex, "gain": float(command.gain)}, arrays)
        try:
            return Episode(
                a["q_robot"],
                a["q_object"],
                a["actions"],
                int(reply["n_valid"]),
                reply.get("fault"),
                reply.get("left_rest"),
                reply.get("success"),
                float(reply.get("seconds", 0.0)),
            )
        except (KeyError, TypeError, ValueError) as e:
            raise RobotError(f"robot {self.endpoint}: an episode reply without {e}") from None

    def run_feedback(self, policy, noise=None, start=None) -> Episode:
        """One episode of feedback policy ``policy`` (``robot.onnx_policy.ExportedPolicy``) in the
        server's control loop (``SimRobot.run_feedback``); the policy is sent first if the server
        does not hold it (the first episode of a policy, or a restarted server)."""
        arrays = {}
        if noise is not None:
            arrays["noise"] = noise
        if start is not None:
            arrays["start"] = start
        header = {"op": "run_policy", "id": uuid.uuid4().hex, "policy": policy.digest}
        for _ in range(3):
            if self._policy_sent != policy.digest:
                self._request({"op": "policy", "digest": policy.digest, "doc": policy.doc}, {"onnx": policy.onnx})
                self._policy_sent = policy.digest
            reply, a = self._request(header, arrays)
            if reply.get("need") != "policy":
                break
            self._policy_sent = None  # a server that lost it (restarted): send it again
        else:
            raise RobotError(f"robot {self.endpoint}: asked for the policy again after it was sent twice")
        try:
            ep = Episode(
                a["q_robot"],
                a["q_object"],
                a["actions"],
                int(reply["n_valid"]),
                reply.get("fault"),
                reply.get("left_rest"),
                reply.get("success"),
                float(reply.get("seconds", 0.0)),
                a["policy_actions"],
            )
        except (KeyError, TypeError, ValueError) as e:
            raise RobotError(f"robot {self.endpoint}: an episode reply without {e}") from None
        return ep

    def close(self) -> None:
        self._drop_socket()
        self._ctx.term()


# ------------------------------------------------------------------------------------------------
# The server
# ------------------------------------------------------------------------------------------------


class RobotServer:
    """Serves ``robot`` (one episode at a time, as a robot runs them) on ``endpoint``
    (``tcp://HOST:PORT``; port 0 picks a free one: see :attr:`endpoint` after :meth:`bind`).

    ``effects``: the latency before each reply and the reply losses of
    :class:`~planboot.robot.interface.HardwareEffects` (the robot's own effects are the robot's:
    :class:`~planboot.robot.interface.StandInRobot`). ``limits``: the safety limits checked again
    before an episode runs (``robot.safety.SafetyLimits``; None: none)."""

    def __init__(
        self,
        robot: RobotInterface,
        endpoint: str,
        effects: HardwareEffects = HardwareEffects(),
        limits=None,
        on_episode=None,
    ):
        self.robot = robot
        self.requested = endpoint
        self.effects = effects
        self.limits = limits
        self.on_episode = on_episode
        self._replies: OrderedDict[str, list[bytes]] = OrderedDict()
        self._policies: OrderedDict[str, object] = OrderedDict()  # digest: robot.onnx_policy.ExportedPolicy
        self.episodes = 0
        self.dropped = 0
        self._sock = None
        self._ctx = None
        self.endpoint = endpoint

    def bind(self) -> str:
        import zmq

        self._ctx = zmq.Context()
        self._sock = self._ctx.socket(zmq.ROUTER)
        self._sock.setsockopt(zmq.LINGER, 0)
        host, port = self.requested.rsplit(":", 1)
        if port == "0":
            port = self._sock.bind_to_random_port(host)
            self.endpoint = f"{host}:{port}"
        else:
            try:
                self._sock.bind(self.requested)
            except zmq.ZMQError as e:
                self.close()
                raise RobotError(
                    f"robot-server: cannot listen on {self.requested} ({e}); expected a free port"
                ) from None
        return self.endpoint

    def serve(self, stop=None, poll_ms: int = 100) -> None:
        """Answer requests until ``stop`` (a ``threading.Event``) is set, or forever."""
        if self._sock is None:
            self.bind()
        while stop is None or not stop.is_set():
            if not self._sock.poll(poll_ms):
                continue
            frames = self._sock.recv_multipart()
            ident, body = frames[0], frames[2:]  # ROUTER: identity, the REQ's empty delimiter, the message
            reply = self._answer(body)
            if reply is None:
                continue
            if self.effects.latency:
                time.sleep(self.effects.latency)
            self._sock.send_multipart([ident, b"", *reply])

    def _answer(self, body: list[bytes]) -> list[bytes] | None:
        try:
            header, arrays = _unpack(body)
        except ValueError as e:
            return _pack({"ok": False, "error": f"a malformed request ({e})"}, {})
        op = header.get("op")
        if op == "info":
            return _pack({"ok": True, "info": self.robot.info().to_dict()}, {})
        if op == "policy":
            return self._load_policy(header, arrays)
        if any(isinstance(a, bytes) for a in arrays.values()):
            return _pack({"ok": False, "error": f"raw bytes in a request {op!r}; expected float64 arrays"}, {})
        if op not in ("execute", "run_policy"):
            return _pack({"ok": False, "error": f"op {op!r}; expected 'info', 'execute', 'policy' or 'run_policy'"}, {})
        rid = str(header.get("id", ""))
        reply = self._replies.get(rid)
        if reply is None and op == "run_policy":
            if str(header.get("policy")) not in self._policies:  # not kept: a retry must ask again
                return _pack({"ok": True, "need": "policy"}, {})
            reply = self._run_policy(header, arrays)
        elif reply is None:  # (a retried request the robot already ran is answered from its reply)
            reply = self._execute(header, arrays)
        if rid:  # kept before a loss: the retry of a lost reply gets it without running the episode again
            self._replies[rid] = reply
            while len(self._replies) > REPLY_CACHE:
                self._replies.popitem(last=False)
        if self.effects.drop and self._dropped(header, arrays):
            self.dropped += 1
            return None
        return reply

    def _dropped(self, header: dict, arrays: dict) -> bool:
        """Whether this attempt's reply is lost: drawn from (seed, the command, the attempt)."""
        attempt = 1 + int(header.get("attempt", 0))
        if header.get("op") == "run_policy":
            key = feedback_digest(str(header.get("policy")), arrays.get("noise"), arrays.get("start"))
            return bool(self.effects.rng_of(key, attempt).random() < self.effects.drop)
        c = Command(
            arrays.get("velocities", np.zeros(0)),
            arrays.get("positions"),
            float(header.get("gain", 0.0)),
            arrays.get("start"),
        )
        rng = self.effects.rng(c, 1 + int(header.get("attempt", 0)))
        return bool(rng.random() < self.effects.drop)

    def _load_policy(self, header: dict, arrays: dict) -> list[bytes]:
        from planboot.robot.onnx_policy import ExportedPolicy

        onnx, doc, digest = arrays.get("onnx"), header.get("doc"), header.get("digest")
        if not isinstance(onnx, bytes) or not isinstance(doc, dict):
            return _pack(
                {"ok": False, "error": "a policy without its ONNX bytes (onnx, u1) and its document (doc)"}, {}
            )
        policy = ExportedPolicy(onnx, doc)
        if policy.digest != digest:
            return _pack(
                {"ok": False, "error": f"a policy whose digest is {policy.digest[:16]}, not {str(digest)[:16]}"}, {}
            )
        self._policies[digest] = policy
        self._policies.move_to_end(digest)
        while len(self._policies) > POLICIES:
            self._policies.popitem(last=False)
        return _pack({"ok": True, "policy": digest}, {})

    def _run_policy(self, header: dict, arrays: dict) -> list[bytes]:
        info = self.robot.info()
        n, d = info.n_steps, len(info.joint_names)
        noise, start = arrays.get("noise"), arrays.get("start")
        if (noise is not None and (noise.shape != (n, d) or not np.all(np.isfinite(noise)))) or (
            start is not None and start.shape != (d,)
        ):
            return _pack(
                {
                    "ok": False,
                    "error": f"feedback arrays {[(k, list(a.shape)) for k, a in arrays.items()]}; "
                    f"expected finite noise ({n}, {d}) or none, start ({d},) or none",
                },
                {},
            )
        run = getattr(self.robot, "run_feedback", None)
        if run is None:
            return _pack({"ok": False, "error": "this robot does not run feedback policies"}, {})
        try:
            ep = run(self._policies[str(header["policy"])], noise, start)
        except PlanbootError as e:  # a policy this robot cannot run: one line
            return _pack({"ok": False, "error": str(e)}, {})
        return self._episode_reply(ep, {"policy_actions": ep.policy_actions})

    def _episode_reply(self, ep: Episode, extra: dict) -> list[bytes]:
        """The reply of the robot's episode ``ep`` (``extra``: arrays beside the measurements), counted."""
        self.episodes += 1
        if self.on_episode is not None:
            self.on_episode(self.episodes, ep)
        meta = {
            "ok": True,
            "n_valid": ep.n_valid,
            "fault": ep.fault,
            "left_rest": ep.left_rest,
            "success": ep.success,
            "seconds": ep.seconds,
        }
        return _pack(meta, {"q_robot": ep.q_robot, "q_object": ep.q_object, "actions": ep.actions, **extra})

    def _execute(self, header: dict, arrays: dict) -> list[bytes]:
        info = self.robot.info()
        n, d = info.n_steps, len(info.joint_names)
        v, y, start = arrays.get("velocities"), arrays.get("positions"), arrays.get("start")
        shapes_ok = (
            v is not None
            and v.ndim == 2
            and v.shape[1] == d
            and 1 <= len(v) <= n
            and (y is None or y.shape == v.shape)
            and (start is None or start.shape == (d,))
        )
        if not shapes_ok:
            return _pack(
                {
                    "ok": False,
                    "error": f"command arrays {[(k, list(a.shape)) for k, a in arrays.items()]}; "
                    f"expected velocities (at most {n}, {d}), positions of the same shape or none, start ({d},)",
                },
                {},
            )
        try:
            gain = float(header.get("gain", 0.0))
        except (TypeError, ValueError):
            gain = float("nan")
        if not np.isfinite(gain) or gain < 0:
            return _pack({"ok": False, "error": f"gain {header.get('gain')!r}; expected a number >= 0"}, {})
        command = Command(v, y, gain, start)
        if self.limits is not None:
            found = self.limits.violations(v, y, start=np.asarray(info.home if start is None else start, float))
            if found:  # refused with its first violation
                return _pack({"ok": False, "error": str(found[0])}, {})
        return self._episode_reply(self.robot.execute(command), {})

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close(linger=0)
            self._sock = None
        if self._ctx is not None:
            self._ctx.term()
            self._ctx = None


def check_reachable(address: str) -> None:
    """The handshake alone (:meth:`RemoteRobot.connect`; ``sim``: nothing to reach): what ``planboot
    run --robot`` checks before anything is planned or written."""
    if address == "sim":
        return
    robot = RemoteRobot(address)
    try:
        robot.connect()
    finally:
        robot.close()


def connect(address: str, task) -> RobotInterface:
    """The robot at ``address``: ``tcp://...`` a :class:`RemoteRobot`; ``sim`` the task's simulator in
    this process (:class:`~planboot.robot.interface.SimRobot`: the interface without a network)."""
    if address == "sim":
        return SimRobot(task)
    return RemoteRobot(address)

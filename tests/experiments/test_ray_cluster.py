"""The Ray executor on a running cluster (``ray start --head``, as the README's cluster instructions
say): ``--address ray://HEAD:PORT`` (Ray Client) and ``--address auto`` give the rows of a serial
run, and an address where no cluster answers is one line with exit status 2, before Ray is imported.
Without ``--address``, ``--executor ray`` and ``planboot sweep`` start a local instance of their own,
whatever cluster ``ray start`` left a record of."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

import pytest

import planboot

SRC = str(Path(planboot.__file__).resolve().parents[1])  # the planboot these tests import
RUN = ["run", "drawer", "--init", "planner,random", "--seeds", "2", "--iterations", "1", "--rollouts", "2"]


# the cluster's authentication token (ray start enables token authentication since Ray 2.59): its own,
# not whatever ~/.ray/auth_token holds
TOKEN = uuid.uuid4().hex + uuid.uuid4().hex
AUTH = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": TOKEN}


def _env(**extra) -> dict:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("DISPLAY", "WAYLAND_DISPLAY", "RAY_ADDRESS") and not k.startswith("RAY_AUTH")
    }
    env["PYTHONPATH"] = os.pathsep.join([SRC, *filter(None, [os.environ.get("PYTHONPATH")])])
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    return {**env, **extra}


def _cli(*args, cwd, timeout=600, **env):
    return subprocess.run(
        [sys.executable, "-m", "planboot.cli", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=timeout,
        env=_env(**env),
    )


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _listening(port: int) -> bool:
    try:
        socket.create_connection(("127.0.0.1", port), timeout=1.0).close()
        return True
    except OSError:
        return False


def _rows(out: Path) -> list[str]:
    """results.csv's rows as written (workers append in any order: sorted)."""
    lines = (out / "results.csv").read_text().splitlines()
    assert lines[0].startswith("task,init,seed,iteration")
    return sorted(lines[1:])


class _Head:
    """One ``ray start --head --block`` in its own session, and how to stop exactly it."""

    def __init__(self, log_dir: Path):
        self.gcs, self.client = _free_port(), _free_port()
        self.temp = tempfile.mkdtemp(prefix="pbray", dir="/tmp")  # short: Ray's socket paths must fit 107 bytes
        self.log_path = log_dir / f"ray_start_{self.gcs}.log"
        ray = str(Path(sys.executable).with_name("ray"))
        with open(self.log_path, "w") as log:
            self.proc = subprocess.Popen(
                [
                    ray,
                    "start",
                    "--head",
                    "--block",
                    f"--port={self.gcs}",
                    f"--ray-client-server-port={self.client}",
                    "--node-ip-address=127.0.0.1",
                    "--num-cpus=2",
                    "--disable-usage-stats",
                    "--include-dashboard=false",
                    f"--temp-dir={self.temp}",
                ],
                # the head's Ray Client proxy starts a server per client and waits for its channel
                # (Ray's default 30 s): on a loaded CI machine that start took longer once ("Initialization
                # failure from server"); the wait is the cluster's, not what planboot tells its users
                env=_env(**AUTH, RAY_CLIENT_SERVER_CHECK_CHANNEL_TIMEOUT_S="180"),
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )

    def serving(self, seconds: float) -> str | None:
        """None once the head's GCS and Ray Client ports listen and a client has connected once (a
        listening Ray Client port is not yet a server that serves: on a loaded machine the first
        connections failed); else what went wrong, with the head's and the client servers' logs."""
        deadline = time.monotonic() + seconds
        while not (_listening(self.gcs) and _listening(self.client)):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                return "ray start did not come up"
            time.sleep(0.5)
        probe = f"import ray; ray.init(address='ray://127.0.0.1:{self.client}', log_to_driver=False); ray.shutdown()"
        said = ""
        while time.monotonic() < deadline and self.proc.poll() is None:
            left = max(deadline - time.monotonic(), 5.0)
            try:
                r = subprocess.run([sys.executable, "-c", probe], env=_env(**AUTH), capture_output=True, timeout=left)
            except subprocess.TimeoutExpired:
                said = "a client's ray.init did not return"
                break
            if r.returncode == 0:
                return None
            said = r.stderr[-1500:]
            time.sleep(1.0)
        logs = sorted(Path(self.temp).glob("session_*/logs/ray_client_server*.err"))
        servers = "".join(f"\n--- {p.name}:\n{p.read_text(errors='replace')[-800:]}" for p in logs[-3:])
        return (
            f"ray start's client server did not serve:\n{self.log_path.read_text()[-1500:]}\n"
            f"--- the last client said:\n{said}{servers}"
        )

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)  # --block: stops the node's processes and exits
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            pass
        try:  # whatever of its session is left (workers): only what this head started
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()
        shutil.rmtree(self.temp, ignore_errors=True)


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A one-node Ray cluster on 127.0.0.1 (2 CPUs) whose workers import this planboot; yields
    (GCS port, Ray Client port). Started with ``--block`` in its own session, so that the teardown
    stops exactly the processes it started (not every Ray on the machine, as ``ray stop`` would).
    A head whose Ray Client server does not serve within 150 s (seen once on a loaded 2-core CI
    machine, where a fresh head then served at once) is stopped and started again, once."""
    pytest.importorskip("ray")
    pytest.importorskip("grpc")  # ray[client]
    log_dir = tmp_path_factory.mktemp("ray")
    why = None
    for _ in range(2):
        head = _Head(log_dir)
        why = head.serving(150.0)
        if why is None:
            break
        head.stop()
    else:
        pytest.fail(why)
    try:
        yield head.gcs, head.client
    finally:
        head.stop()


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "run"
    r = _cli(*RUN, "--executor", "serial", "--out", str(out), cwd=out.parent)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert len(rows) == 2 * 2 * 2 and {row.split(",")[1] for row in rows} == {"planner", "random"}
    return rows


@pytest.mark.slow
@pytest.mark.parametrize("how", ["ray://", "auto"])
def test_a_running_cluster_gives_the_serial_rows(cluster, serial_rows, tmp_path, how):
    gcs, client = cluster
    if how == "ray://":  # Ray Client: its workers do not share this process's working directory
        address, env = f"ray://127.0.0.1:{client}", {}
    else:  # auto: the cluster of RAY_ADDRESS (not /tmp/ray's newest, which any other Ray may be)
        address, env = "auto", {"RAY_ADDRESS": f"127.0.0.1:{gcs}"}
    # a relative --out: the jobs must get it as an absolute path
    r = _cli(
        *RUN, "--executor", "ray", "--address", address, "--workers", "2", "--out", "run", cwd=tmp_path, **AUTH, **env
    )
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert _rows(tmp_path / "run") == serial_rows
    for init in ("planner", "random"):  # the workers wrote the final checkpoints there too
        for seed in (0, 1):
            assert (tmp_path / "run" / "checkpoints" / f"{init}_seed{seed}" / "iter_0001.npz").exists()


# planboot's command line, and on exit whether it imported Ray
CLI_SAYING_IF_RAY = (
    "import atexit, runpy, sys; atexit.register(lambda: print('ray imported: %s' % ('ray' in "
    "sys.modules))); sys.argv[0] = 'planboot'; runpy.run_module('planboot.cli', run_name='__main__')"
)


def _address_error(tmp_path, address: str, env: dict, timeout: float, cli=("-m", "planboot.cli")) -> tuple[str, str]:
    """``planboot run --executor ray --address ADDRESS``, which must fail: exit status 2, one line on
    stderr and no traceback; returns the line and stdout."""
    r = subprocess.run(
        [sys.executable, *cli, *RUN, "--executor", "ray", "--address", address, "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=timeout,
        env=_env(**env),
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    return lines[0], r.stdout


@pytest.mark.slow
@pytest.mark.parametrize("how", ["ray://", "auto"])
def test_a_cluster_that_wants_a_token_is_named_in_one_line(cluster, tmp_path, how):
    """Without RAY_AUTH_MODE=token, the cluster refuses the connection: one line that says what to set,
    and none of the lines Ray's C++ core logs per retry (``gcs_client.cc: ... Unauthenticated``)."""
    gcs, client = cluster
    if how == "ray://":
        address, env = f"ray://127.0.0.1:{client}", {}
    else:
        address, env = "auto", {"RAY_ADDRESS": f"127.0.0.1:{gcs}"}
    line, _ = _address_error(tmp_path, address, env, timeout=300)
    assert line.startswith(f"planboot: error: --address: got {address!r}; cannot connect to a Ray cluster there (")
    assert "set RAY_AUTH_MODE=token in this environment, with the cluster's token in RAY_AUTH_TOKEN" in line
    if how == "auto":  # the GCS says why (the Ray Client only times out)
        assert "(the cluster requires token authentication: set RAY_AUTH_MODE=token" in line


@pytest.mark.parametrize(
    "address, env, reason",
    [
        ("ray://127.0.0.1:{closed}", {}, "127.0.0.1:{closed} refused the connection"),
        ("ray://nowhere.invalid:10001", {}, "unknown host 'nowhere.invalid'"),
        ("auto", {"RAY_ADDRESS": "127.0.0.1:{closed}"}, "127.0.0.1:{closed} refused the connection"),
        ("ray://127.0.0.1:notaport", {}, None),
    ],
)
def test_an_address_without_a_cluster_is_one_line_and_status_2(tmp_path, address, env, reason):
    pytest.importorskip("grpc")  # ray[client]; else the line says to install it
    closed = _free_port()
    address = address.format(closed=closed)
    env = {k: v.format(closed=closed) for k, v in env.items()}
    line, stdout = _address_error(tmp_path, address, env, timeout=120, cli=("-c", CLI_SAYING_IF_RAY))
    # refused before Ray is imported: not after the Ray Client's half a minute of retries per address
    assert stdout == "ray imported: False\n"
    assert line.startswith(f"planboot: error: --address: got {address!r}; ")
    assert line.endswith(
        "expected the address of a running Ray cluster: ray://HEAD:10001 (its Ray Client server) or auto"
    )
    if reason is not None:
        assert f"cannot connect to a Ray cluster there ({reason.format(closed=closed)}" in line
    assert not (tmp_path / "run").exists()  # refused before the run directory is written


@pytest.fixture
def stale_record():
    """A Ray temporary directory (``RAY_TMPDIR``) whose ``ray/ray_current_cluster``, the record ``ray start``
    leaves of the cluster it started, names one that has stopped (127.0.0.1:1, where nothing listens):
    what ``ray.init()`` without an address would join. Its own directory, not the machine's /tmp/ray; short,
    as Ray's socket paths must fit 107 bytes. Yields the environment that points Ray at it."""
    temp = tempfile.mkdtemp(prefix="pbstale", dir="/tmp")
    record = Path(temp) / "ray" / "ray_current_cluster"
    record.parent.mkdir()
    record.write_text("127.0.0.1:1")
    try:
        yield {"RAY_TMPDIR": temp}
        assert record.read_text() == "127.0.0.1:1"  # planboot's own instance neither joined nor replaced it
    finally:
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
@pytest.mark.parametrize("named_by", ["ray_current_cluster", "RAY_ADDRESS"])
def test_without_an_address_the_ray_executor_starts_its_own_instance(stale_record, serial_rows, tmp_path, named_by):
    """``--executor ray`` without ``--address`` on a machine whose last cluster has stopped: planboot starts
    a local Ray instance of its own (it joined the stopped one before: "ValueError: When connecting to an
    existing cluster, num_cpus and num_gpus must not be provided") and gives the serial rows. The same
    where ``RAY_ADDRESS`` names the stopped cluster (that is for ``--address auto``)."""
    env = {**stale_record, **({"RAY_ADDRESS": "127.0.0.1:1"} if named_by == "RAY_ADDRESS" else {})}
    r = _cli(*RUN, "--executor", "ray", "--workers", "2", "--out", "run", cwd=tmp_path, **env)
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert _rows(tmp_path / "run") == serial_rows


@pytest.mark.slow
def test_without_an_address_a_sweep_starts_its_own_instance(stale_record, tmp_path):
    """``planboot sweep`` (Ray Tune) without ``--address`` beside the same stale record: its own local
    instance, and the trial's rows are a serial ``planboot run --set``'s."""
    point = ["--seeds", "1", "--iterations", "1", "--rollouts", "2"]
    r = _cli(
        "sweep",
        "drawer",
        "--grid",
        "pi2cma.eliteness=10",
        *point,
        "--workers",
        "1",
        "--out",
        "sweep",
        cwd=tmp_path,
        **stale_record,
    )
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    d = _cli(
        "run",
        "drawer",
        "--init",
        "planner",
        *point,
        "--set",
        "pi2cma.eliteness=10",
        "--executor",
        "serial",
        "--out",
        "direct",
        cwd=tmp_path,
    )
    assert d.returncode == 0, d.stderr
    rows = _rows(tmp_path / "direct")
    assert len(rows) == 2 and _rows(tmp_path / "sweep" / "trials" / "eliteness=10") == rows


class _FlakyClientServer:
    """A stand-in for the ``ray`` module whose ``init`` fails as a loaded head's Ray Client proxy does
    when the server it starts for this client dies (the first ``failures`` times), then connects."""

    SERVER_SAID = (
        "Initialization failure from server:\nTraceback (most recent call last):\n"
        '  File "proxier.py", line 772, in Datapath\n    raise RuntimeError(\n'
        "RuntimeError: Starting Ray client server failed. See ray_client_server_23000.err for detailed logs."
    )

    def __init__(self, failures: int):
        self.failures, self.inits, self.shutdowns = failures, 0, 0

    def init(self, **kwargs):
        self.inits += 1
        if self.inits <= self.failures:
            raise ConnectionAbortedError(self.SERVER_SAID)

    def shutdown(self):
        self.shutdowns += 1


@pytest.fixture
def listening_port():
    with socket.socket() as s:  # check_reachable's TCP connection must open
        s.bind(("127.0.0.1", 0))
        s.listen()
        yield s.getsockname()[1]


@pytest.mark.parametrize("failures", [1, 2])
def test_a_client_server_that_did_not_start_is_tried_again(monkeypatch, listening_port, failures):
    from planboot.experiments import executors

    monkeypatch.setattr(executors.time, "sleep", lambda s: None)
    ray = _FlakyClientServer(failures)
    executors.connect_ray(ray, f"ray://127.0.0.1:{listening_port}")
    assert (ray.inits, ray.shutdowns) == (failures + 1, failures)


def test_a_client_server_that_never_starts_is_one_line_naming_its_log(monkeypatch, listening_port):
    from planboot.experiments import executors

    monkeypatch.setattr(executors.time, "sleep", lambda s: None)
    ray = _FlakyClientServer(failures=99)
    address = f"ray://127.0.0.1:{listening_port}"
    with pytest.raises(executors.UnreachableAddress) as e:
        executors.connect_ray(ray, address)
    assert ray.inits == executors.CLIENT_START_ATTEMPTS == 3
    line = str(e.value)
    assert "\n" not in line and "Traceback" not in line
    assert line.startswith(f"--address: got {address!r}; cannot connect to a Ray cluster there (the cluster accepted")
    assert "(RuntimeError: Starting Ray client server failed. See ray_client_server_23000.err" in line
    assert "see ray_client_server_*.err in the head's Ray logs" in line


def test_a_refusal_of_another_kind_is_not_tried_again(monkeypatch, listening_port):
    from planboot.experiments import executors

    class Refusing(_FlakyClientServer):
        def init(self, **kwargs):
            self.inits += 1
            raise ConnectionError("ray client connection timeout")

    ray = Refusing(0)
    with pytest.raises(executors.UnreachableAddress, match="ray client connection timeout"):
        executors.connect_ray(ray, f"ray://127.0.0.1:{listening_port}")
    assert ray.inits == 1

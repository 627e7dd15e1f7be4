"""docs/robot.md ("Running on your robot"): every command of its bash blocks runs, in order, in a
fresh directory, and does what the page says (a bag, a demo file, two arms compared, trajectories
exported, learning through a robot-server in another process)."""

from __future__ import annotations

import csv
import json
import re
import shlex
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from cpu_kind import numpy_avx512, openblas_core

pytest.importorskip("zmq")
pytest.importorskip("rosbags")
pytest.importorskip("onnxruntime")  # the page exports a feedback policy as ONNX
pytest.importorskip("onnxscript")

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "robot.md"


def page_commands() -> list[str]:
    blocks = re.findall(r"```bash\n(.*?)```", PAGE.read_text(), re.S)
    return [line.strip() for b in blocks for line in b.splitlines() if line.strip() and not line.startswith("#")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def argv(command: str, port: int) -> list[str]:
    words = shlex.split(command.replace("5555", str(port)))
    if words[0] == "planboot":
        return [sys.executable, "-m", "planboot.cli", *words[1:]]
    assert words[0] == "python" and words[1].startswith("scripts/"), command
    return [sys.executable, str(ROOT / words[1]), *words[2:]]


def rows(path: Path) -> list[dict]:
    with open(path) as f:
        return list(csv.DictReader(f))


_NUMBER = re.compile(r"-?\d+\.\d+")
_ANY_NUMBER = re.compile(r"-?\d+(\.\d+)?")
PAGE_KIND = (True, "SkylakeX")  # the page's outputs were written with numpy's loops and OpenBLAS on AVX-512


def assert_same_message(got: str, shown: str) -> None:
    """On the page's CPU kind (``tests/cpu_kind.py``): the same words and integers, and each decimal
    within 1 %. The learned policy's floats differ in the last bits between kinds (numpy's loops and
    OpenBLAS's kernels, ``tests/sim/test_reference_rows.py``), which the search amplifies: the page's
    -12.423 is -12.4198 on an AVX2-only machine, and with ``OPENBLAS_CORETYPE=Haswell`` on an AVX-512
    one the worst acceleration is -12.1501 at the worst of 3 points, not 4. On another kind, the same
    words with every number masked."""
    if (numpy_avx512(), openblas_core()) != PAGE_KIND:
        assert _ANY_NUMBER.sub("#", got) == _ANY_NUMBER.sub("#", shown), (got, shown)
        return
    assert _NUMBER.sub("#", got) == _NUMBER.sub("#", shown), (got, shown)
    for a, b in zip(_NUMBER.findall(got), _NUMBER.findall(shown)):
        assert float(a) == pytest.approx(float(b), rel=1e-2), (got, shown)


@pytest.mark.slow
def test_every_command_of_the_page_runs_in_order(tmp_path):
    commands = page_commands()
    assert any(c.startswith("planboot robot-server") and c.endswith("&") for c in commands)
    assert any("--robot tcp://" in c for c in commands) and any(c.startswith("planboot export") for c in commands)
    port = free_port()
    servers = []
    try:
        for command in commands:
            if command.endswith("&"):
                proc = subprocess.Popen(
                    argv(command[:-1], port), cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
                )
                assert "serving microwave" in proc.stdout.readline(), proc.stderr.read()
                servers.append(proc)
                continue
            r = subprocess.run(argv(command, port), cwd=tmp_path, capture_output=True, text=True, timeout=600)
            assert r.returncode == 0, f"{command}\n{r.stdout}\n{r.stderr}"
    finally:
        for proc in servers:
            proc.terminate()
            proc.communicate(timeout=30)
    # 1-2: the bag, imported as a demo file of the iiwa's 7 joints at 60 Hz
    demo = rows(tmp_path / "teleop.csv")
    assert len(demo) > 200 and float(demo[1]["t"]) == pytest.approx(1 / 60)
    # 3-4: both arms learned in simulation, labelled as what they are
    compare = rows(tmp_path / "compare" / "results.csv")
    assert {r["init"] for r in compare} == {"planner", "demo"} and len(compare) == 6
    summary = json.loads((tmp_path / "compare" / "summary.json").read_text())
    assert "demo → LWR → PI²-CMA" in json.dumps(summary, ensure_ascii=False)
    # 5: the exports name the task's joints
    trajectory = json.loads((tmp_path / "policy.json").read_text())
    assert trajectory["joint_names"][0] == "lbr_iiwa_joint_1" and len(trajectory["points"]) == 301
    last = trajectory["points"][-1]["time_from_start"]
    assert last["sec"] + last["nanosec"] * 1e-9 == pytest.approx(1.5 * 5.0)  # --time-scale 1.5 of a 5 s episode
    assert (tmp_path / "policy.json.dmp.json").is_file() and (tmp_path / "demo_trajectory").is_dir()
    # the refusal the page shows is what the unscaled export says
    shown = re.search(r"```text\n(planboot: error: export: .*?)\n```", PAGE.read_text()).group(1)
    r = subprocess.run(
        argv("planboot export compare --seed 0 --format json --out unscaled.json", port),
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and not (tmp_path / "unscaled.json").exists()
    assert_same_message(r.stderr.strip(), shown)
    # 6: learning through the network (a noisy tracker), recorded as such
    on_robot = rows(tmp_path / "on_robot" / "results.csv")
    assert len(on_robot) == 6
    # a feedback policy learned through the same stand-in, and exported as ONNX with its document
    assert len(rows(tmp_path / "mlp_on_robot" / "results.csv")) == 2
    doc = json.loads((tmp_path / "policy.onnx.json").read_text())
    assert doc["format"] == "planboot.onnx-policy" and doc["policy"] == "mlp" and (tmp_path / "policy.onnx").is_file()
    config = json.loads((tmp_path / "on_robot" / "config.json").read_text())
    assert config["experiment"]["robot"] == f"tcp://127.0.0.1:{port}"

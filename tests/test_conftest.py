"""tests/conftest.py's guard of the Ray group: a test outside ``RAY_MODULES`` that starts Ray fails."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

CONFTEST = Path(__file__).with_name("conftest.py")

# two tests outside the Ray group: one leaves (a stand-in for) Ray initialised in its process, the other
# starts a Ray session as a subprocess would (its directory under RAY_TMPDIR); a third touches no Ray
OUTSIDE = """
import os, sys, types
from pathlib import Path

def test_initialises_ray():
    ray = types.ModuleType("ray")
    ray.is_initialized = lambda: True
    ray.shutdown = lambda: setattr(ray, "is_initialized", lambda: False)
    sys.modules["ray"] = ray

def test_starts_a_ray_session():
    (Path(os.environ["RAY_TMPDIR"]) / "ray" / "session_2026-12-24_09-00-00_000000_1").mkdir(parents=True)

def test_without_ray():
    sys.modules.pop("ray", None)
"""


def test_a_test_outside_the_ray_group_that_starts_ray_fails(tmp_path):
    shutil.copy(CONFTEST, tmp_path / "conftest.py")
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_outside.py").write_text(OUTSIDE)
    r = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "tests/test_outside.py"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "3 passed, 2 errors" in r.stdout, r.stdout + r.stderr
    assert (
        "tests/test_outside.py::test_initialises_ray initialised Ray: its module belongs in conftest.RAY_MODULES"
    ) in r.stdout
    assert (
        "tests/test_outside.py::test_starts_a_ray_session started Ray (session_2026-12-24_09-00-00_000000_1 "
        "in RAY_TMPDIR): its module belongs in conftest.RAY_MODULES"
    ) in r.stdout

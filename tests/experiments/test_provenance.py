"""A run directory records what computed it (config.json's ``versions``, ``provenance`` and
``resumed``): the versions, the git checkout with its dirty flag, the CPU kind; a resume appends its
own session and never fails over what an older directory did not record."""

import json
import shutil
import subprocess
from pathlib import Path

import pytest

import planboot
from planboot.cpu_kind import cpu_kind, kind_label
from planboot.experiments.run_config import OPTIONAL_DISTRIBUTIONS, git_state, provenance, versions
from planboot.experiments.runner import make_experiment, run_experiment
from planboot.tasks.spec import load_task

ROOT = Path(__file__).resolve().parents[2]
GIT = shutil.which("git")


def _git(cwd, *args) -> str:
    return subprocess.run(
        ["git", "-c", "user.name=t", "-c", "user.email=t@t", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()


@pytest.mark.skipif(GIT is None, reason="no git")
def test_the_commit_is_the_checkouts_head():
    """Run from this checkout (the tests import its ``src/planboot``), the commit is its HEAD and the
    dirty flag is what ``git status`` says."""
    if Path(planboot.__file__).resolve().parent != ROOT / "src" / "planboot" or not (ROOT / ".git").exists():
        pytest.skip("planboot is not imported from this checkout")
    state = git_state()
    assert state == {"commit": _git(ROOT, "rev-parse", "HEAD"), "dirty": bool(_git(ROOT, "status", "--porcelain"))}


@pytest.mark.skipif(GIT is None, reason="no git")
def test_the_dirty_flag_follows_the_work_tree(tmp_path):
    """A temporary checkout with ``src/planboot``: clean after a commit, dirty with an untracked file
    or a modified one, clean again; a package directory that is not its ``src/planboot`` (a wheel
    installed inside another project's checkout) and a directory outside any checkout record None."""
    pkg = tmp_path / "repo" / "src" / "planboot"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("x = 1\n")
    repo = tmp_path / "repo"
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "commit", "-q", "-m", "one")
    head = _git(repo, "rev-parse", "HEAD")
    assert git_state(pkg) == {"commit": head, "dirty": False}
    (pkg / "new.py").write_text("")
    assert git_state(pkg) == {"commit": head, "dirty": True}
    (pkg / "new.py").unlink()
    assert git_state(pkg) == {"commit": head, "dirty": False}
    (pkg / "__init__.py").write_text("x = 2\n")
    assert git_state(pkg) == {"commit": head, "dirty": True}
    _git(repo, "commit", "-q", "-am", "two")
    assert git_state(pkg) == {"commit": _git(repo, "rev-parse", "HEAD"), "dirty": False} != {"commit": head}
    other = repo / "venv" / "site-packages" / "planboot"
    other.mkdir(parents=True)
    assert git_state(other) is None
    outside = tmp_path / "plain" / "planboot"
    outside.mkdir(parents=True)
    assert git_state(outside) is None or git_state(outside)["commit"] != head  # tmp may sit in a checkout


def test_no_git_records_none(monkeypatch):
    """Without git (or git failing), the record is None and nothing raises."""
    monkeypatch.setenv("PATH", "/nonexistent")
    assert git_state() is None
    assert provenance()["git"] is None


def test_versions_name_the_optional_packages_without_importing_them(monkeypatch):
    """torch, SB3, Gymnasium-Robotics and MuJoCo: each its installed version, None where absent."""
    import importlib.metadata as md

    got = versions()
    for key, dist in OPTIONAL_DISTRIBUTIONS.items():
        try:
            assert got[key] == md.version(dist)
        except md.PackageNotFoundError:
            assert got[key] is None
    real = md.version

    def missing(dist):
        if dist == "torch":
            raise md.PackageNotFoundError(dist)
        return real(dist)

    monkeypatch.setattr("planboot.experiments.run_config.version", missing)
    assert versions()["torch"] is None and versions()["pybullet"] == real("pybullet")


def test_cpu_kind_in_words():
    assert kind_label({"numpy_avx512": True, "openblas": "Haswell"}) == "numpy AVX-512, OpenBLAS Haswell"
    assert kind_label({"numpy_avx512": False, "openblas": None}) == "numpy without AVX-512, OpenBLAS none"
    assert set(cpu_kind()) == {"numpy_avx512", "openblas"}


def _run(out, iterations=1):
    exp = make_experiment(load_task("tball"), ["random"], seeds=1, iterations=iterations, rollouts=2)
    run_experiment(exp, out, workers=1, executor="serial", log=lambda *a: None)
    return json.loads((out / "config.json").read_text())


def test_a_run_records_its_session_and_a_resume_appends_its_own(tmp_path):
    out = tmp_path / "run"
    first = _run(out)
    assert first["provenance"]["git"] == git_state() and first["provenance"]["cpu"] == cpu_kind()
    assert first["versions"] == versions() and "resumed" not in first
    again = _run(out)
    assert again["provenance"] == first["provenance"] and len(again["resumed"]) == 1
    session = again["resumed"][0]
    assert session["versions"] == versions() and session["git"] == git_state() and session["cpu"] == cpu_kind()
    assert _run(out)["resumed"][1].keys() == session.keys()


def test_a_directory_written_without_provenance_resumes(tmp_path):
    """config.json of before provenance (no ``provenance``, the old ``versions`` keys), its last row
    and checkpoint lost: the same command resumes it, recomputes that row as it was and records the
    resuming session."""
    out = tmp_path / "run"
    _run(out, iterations=2)
    cfg = json.loads((out / "config.json").read_text())
    old = {"experiment": cfg["experiment"], "versions": {k: cfg["versions"][k] for k in ("planboot", "numpy")}}
    (out / "config.json").write_text(json.dumps(old))
    full = (out / "results.csv").read_text()
    (out / "results.csv").write_text("".join(full.splitlines(keepends=True)[:-1]))
    (last,) = (out / "checkpoints").glob("*/iter_0002.npz")
    last.unlink()
    now = _run(out, iterations=2)
    assert (out / "results.csv").read_text() == full
    assert now["versions"] == old["versions"] and "provenance" not in now
    assert [s["git"] for s in now["resumed"]] == [git_state()]

"""The tutorial's own door with the tutorial's ``[variation]`` example (docs/tutorial.md, "Scenes that
vary"): the task file as printed there loads, and Algorithm 2 plans both of its training scenes, the
cupboard moved and turned in the second, each executed demo pushing the door most of the way shut."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import own_objects as oo
import pytest

from planboot.experiments.ppb import collect_demos, training_contexts
from planboot.tasks import variation
from planboot.tasks.spec import load_task

TUTORIAL = Path(__file__).resolve().parents[2] / "docs" / "tutorial.md"


def tutorial_door(tmp: Path) -> Path:
    """panda_door.toml as the tutorial prints it (its first TOML block) with the [variation] example
    appended, next to the tutorial's cupboard (the plain-bar door of tests/own_objects.py)."""
    blocks = re.findall(r"```toml\n(.*?)```", TUTORIAL.read_text(), re.S)
    door = blocks[0]
    assert 'name = "panda-door"' in door and 'urdf = "cupboard.urdf"' in door
    varied = [b for b in blocks if "[variation]" in b]
    assert len(varied) == 1
    oo.write(tmp, "cupboard.urdf", oo.bar_door_urdf())
    return oo.write(tmp, "panda_door.toml", door + "\n" + varied[0])


@pytest.mark.slow
def test_the_tutorials_door_plans_in_two_of_its_scenes(tmp_path):
    # the coarser planning a user short of time sets (as tests/experiments/test_bar_handles.py)
    task = load_task(tutorial_door(tmp_path), ["planning.object_resolution=0.02", "planning.ik_restarts=3"])
    v = task.variation
    assert v.object_position == ((-0.03, 0.03), (-0.05, 0.05), (0.0, 0.0)) and v.object_yaw == (-0.1, 0.1)
    assert variation.feature_names(v) == ["object_position.x", "object_position.y", "object_yaw"]
    assert task.demos.contexts == 2
    ds = collect_demos(task, log=lambda *a: None)
    contexts = training_contexts(task)
    assert ds.report["contexts"] == contexts and contexts[0] == variation.nominal(v, task)
    moved = contexts[1]
    assert (
        variation.in_range(v, moved)
        and abs(moved["object_yaw"]) > 0.01
        and max(map(abs, moved["object_position"])) > 0.01
    )
    assert [d.report["context_index"] for d in ds.demos] == [0, 1]  # both kept
    # measured: the door pushed 79 % (the file's scene) and 71 % (the moved one) of the way shut
    assert [e["context_index"] for e in ds.report["executed"]] == [0, 1]
    assert min(e["executed_progress"] for e in ds.report["executed"]) > 0.5
    # the second demo is planned in the moved scene: another pre-grasp, in the same arm configuration
    a, b = (np.asarray(d.report["stages"]["robot_path"]["pregrasp_q"]) for d in ds.demos)
    assert 0.01 < np.abs(a - b).max() < 1.0

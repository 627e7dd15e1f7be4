"""The engine seam changed no number: tiny runs give the rows the code gave before it existed.

The reference files (``tests/data/reference_rows/*.csv``) are the ``results.csv`` of
``planboot run TASK --init planner,random --seeds 1 --iterations 2 --rollouts 3 --executor serial``
written at the branch point of issue 15, when the env still built PyBullet's ``World`` itself.
Here the same experiment runs through ``make_engine`` (``[sim] engine = "bullet"``) and the rows
must be the same text, every digit of every float.
"""

from pathlib import Path

import pytest

from planboot.experiments.runner import make_experiment, run_experiment
from planboot.tasks.spec import load_task

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "reference_rows"


@pytest.mark.parametrize("name", ["drawer", "tball", "microwave"])
def test_rows_equal_the_branch_point_rows(name, tmp_path):
    task = load_task(name)
    assert task.sim.engine == "bullet"
    exp = make_experiment(task, ["planner", "random"], seeds=1, iterations=2, rollouts=3)
    run_experiment(exp, tmp_path, workers=1, executor="serial", log=lambda *a: None)
    assert (tmp_path / "results.csv").read_text() == (REFERENCE / f"{name}.csv").read_text()

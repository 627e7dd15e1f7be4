"""Learning-curve figures: normalised return against environment samples (each arm against its own
mean episodes), each seed's trace under the mean ± s.e., the success rate under it, and a second
panel of where the object ended."""

import struct

import numpy as np
import pytest

from planboot.experiments.plots import COLORS, SEED_ALPHA, SPARE_COLORS, colors_of, curves, make_curves, object_axis
from planboot.tasks.spec import load_task


def _png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


ARMS = ("planner", "random", "ppo")


def _rows():
    """3 seeds x 4 iterations per arm; the planner starts after 5 + seed demo episodes and spends 3
    per iteration, random 3, ppo 10; the planner's seeds s succeed from iteration 3 - s."""
    start = {"planner": lambda s: 5 + s, "random": lambda s: 1, "ppo": lambda s: 1}
    per = {"planner": 3, "random": 3, "ppo": 10}
    return [
        {
            "task": "tball",
            "init": init,
            "seed": s,
            "iteration": i,
            "episodes": start[init](s) + per[init] * i,
            "normalized_return": 0.1 * i * (init == "planner") + 0.02 * s,
            "success": init == "planner" and i >= 3 - s,
            "object_final": 0.2 + 0.3 * i * (init == "planner") + 0.01 * s,
        }
        for init in ARMS
        for s in range(3)
        for i in range(4)
    ]


def test_object_panel_adds_a_column_and_the_file_is_written_atomically(tmp_path):
    one = curves(_rows(), tmp_path / "one.png")
    label, goal = object_axis(load_task("tball").to_dict())
    two = curves(_rows(), tmp_path / "two.png", object_label=label, goal=goal, steps_per_episode=240)
    assert _png_size(one) == (720, 720) and _png_size(two) == (1440, 720)  # return + success; and the object's
    assert not list(tmp_path.glob(".*"))  # written atomically, no temporary left behind
    assert (label, goal) == ("distance along (0, 1, 0) at the end, m", 3.0)
    assert object_axis(load_task("drawer").to_dict()) == ("drawer_slide at the end of the episode", 0.30)


def _mean_line(ax, label_start):
    (line,) = [line for line in ax.get_lines() if line.get_label().startswith(label_start)]
    return line


def test_each_arm_is_drawn_against_its_own_samples_with_its_seeds_and_its_success_rate():
    import matplotlib.pyplot as plt

    labels = {"planner": "planner → LWR → PI²-CMA"}
    label, goal = object_axis(load_task("tball").to_dict())
    fig = make_curves(_rows(), labels=labels, object_label=label, goal=goal, steps_per_episode=240)
    ret, obj, ok, legend_slot = fig.axes
    # per arm: three thin, faint seed traces at the seeds' own episodes, and the mean at the mean episodes
    assert len(ret.get_lines()) == 3 * 4
    planner = _mean_line(ret, "planner → LWR → PI²-CMA (n=3)")
    assert np.allclose(planner.get_xdata(), [6, 9, 12, 15])  # 5 + mean seed 1, then 3 per iteration
    assert np.allclose(planner.get_ydata(), [0.02, 0.12, 0.22, 0.32])
    assert np.allclose(_mean_line(ret, "ppo (n=3)").get_xdata(), [1, 11, 21, 31])  # its own x, not the planner's
    traces = [line for line in ret.get_lines() if line.get_label().startswith("_")]
    assert len(traces) == 9 and all(t.get_alpha() == SEED_ALPHA and t.get_linewidth() < 1 for t in traces)
    seed2 = [t for t in traces if t.get_color() == COLORS["planner"] and t.get_xdata()[0] == 7]
    assert len(seed2) == 1 and np.allclose(seed2[0].get_ydata(), [0.04, 0.14, 0.24, 0.34])
    # under it, the fraction of seeds that succeeded, per iteration, against the same samples
    success = {line.get_color(): line for line in ok.get_lines()}
    assert np.allclose(success[COLORS["planner"]].get_xdata(), [6, 9, 12, 15])
    assert np.allclose(success[COLORS["planner"]].get_ydata(), [0, 1 / 3, 2 / 3, 1])
    assert np.allclose(success[COLORS["ppo"]].get_ydata(), 0)
    assert ok.get_ylabel() == "success rate" and ok.get_xlabel().startswith("environment samples")
    # the object panel: the mean object_final per arm, the goal line; the legend in the slot under it
    assert np.allclose(_mean_line(obj, "planner").get_ydata(), [0.21, 0.51, 0.81, 1.11])
    assert [t.get_text() for t in legend_slot.get_legend().get_texts()] == [
        "planner → LWR → PI²-CMA (n=3)",
        "ppo (n=3)",
        "random (n=3)",
        "goal q_O* = 3",
    ]
    assert not legend_slot.axison
    plt.close(fig)


def test_every_arm_has_its_own_colour():
    assert (COLORS["ppo"], COLORS["sac"], COLORS["bc-ppo"]) == ("tab:orange", "tab:purple", "tab:brown")
    c = colors_of(["planner", "mystery", "sac", "other"])
    assert c == {"planner": "tab:blue", "mystery": SPARE_COLORS[0], "sac": "tab:purple", "other": SPARE_COLORS[1]}
    assert len(set(COLORS.values()) | set(SPARE_COLORS)) == len(COLORS) + len(SPARE_COLORS)


@pytest.mark.parametrize("steps", [None, 240])
def test_a_top_axis_in_env_steps_only_with_the_steps_per_episode(steps):
    import matplotlib.pyplot as plt

    fig = make_curves(_rows(), steps_per_episode=steps)
    ret = fig.axes[0]
    assert len(ret.child_axes) == (0 if steps is None else 1)
    if steps:
        assert ret.child_axes[0].get_xlabel() == "environment steps (thousands; 240 per episode)"
    plt.close(fig)


def test_an_arm_whose_seeds_stop_early_says_how_many_the_last_iterations_mean_is_over():
    """A run in progress (reproduce --report): ppo's seed 2 stopped after iteration 1, so its mean
    at iterations 2-3 is over 2 seeds, and the legend says so."""
    import matplotlib.pyplot as plt

    rows = [r for r in _rows() if not (r["init"] == "ppo" and r["seed"] == 2 and r["iteration"] >= 2)]
    fig = make_curves(rows)
    ret = fig.axes[0]
    texts = (
        [t.get_text() for t in ret.get_legend().get_texts()]
        if ret.get_legend()
        else [line.get_label() for line in ret.get_lines() if not line.get_label().startswith("_")]
    )
    assert "ppo (n=3, 2 at the last iteration)" in texts and "planner (n=3)" in texts, texts
    plt.close(fig)

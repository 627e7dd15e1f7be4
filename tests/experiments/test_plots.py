"""Learning-curve figures: one panel of normalised return, and a second of where the object ended."""

import struct

import numpy as np

from planboot.experiments.plots import curves, object_axis
from planboot.tasks.spec import load_task


def _png_size(path):
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", head[16:24])


def _rows():
    return [{"task": "tball", "init": init, "seed": s, "iteration": i, "normalized_return": 0.1 * i * (init == "planner"),
             "object_final": 0.2 + 0.3 * i * (init == "planner") + 0.01 * s}
            for init in ("planner", "random") for s in range(3) for i in range(4)]


def test_object_panel_doubles_the_figure_and_names_the_axis(tmp_path):
    one = curves(_rows(), tmp_path / "one.png")
    label, goal = object_axis(load_task("tball").to_dict())
    two = curves(_rows(), tmp_path / "two.png", object_label=label, goal=goal)
    (w1, h1), (w2, h2) = _png_size(one), _png_size(two)
    assert h1 == 480 and w1 == 720 and w2 == 1440 and h2 == 528  # two panels side by side, legend below
    assert not list(tmp_path.glob(".*"))  # written atomically, no temporary left behind
    assert (label, goal) == ("distance along (0, 1, 0) at the end, m", 3.0)
    # the second panel draws the object curves: it has the lines' colours, as many as the first
    import matplotlib.image as mpimg

    img = mpimg.imread(two)[:, :, :3]
    left, right = img[:, : w2 // 2], img[:, w2 // 2:]
    blue = lambda a: int(np.sum((a[:, :, 2] > 0.6) & (a[:, :, 0] < 0.3) & (a[:, :, 1] < 0.55)))  # noqa: E731
    red = lambda a: int(np.sum((a[:, :, 0] > 0.7) & (a[:, :, 1] < 0.3) & (a[:, :, 2] < 0.3)))  # noqa: E731
    assert blue(right) > 0.5 * blue(left) > 100 and red(right) > 0.5 * red(left) > 100
    assert object_axis(load_task("drawer").to_dict()) == ("drawer_slide at the end of the episode", 0.30)

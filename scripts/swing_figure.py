"""docs/tball_swing.png (and the kitchen's figures): frames of a planner demo (top) and of the
learned policy (bottom), at ``--times`` seconds into the episode.

    python scripts/swing_figure.py RUN_DIR OUT.png --seed S [--times 0.5,1,2]

RUN_DIR is a `planboot run tball ...` directory; the demo is seed S's own planned demonstration and
the swing is seed S's policy after its last stored iteration, both rendered headless by
`planboot render` (the same episodes results.csv scored).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import imageio.v3 as iio
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from planboot.experiments.render import render_run  # noqa: E402
from planboot.planning.ompl_planner import quiet_ompl  # noqa: E402

TIMES = (0.5, 1.0, 1.5, 2.0, 2.5, 3.5)  # s into the episode
FPS = 30


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("out", type=Path)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--times",
        type=lambda v: tuple(float(x) for x in v.split(",")),
        default=TIMES,
        help="comma-separated seconds into the episode (default 0.5,1,1.5,2,2.5,3.5)",
    )
    args = ap.parse_args()
    times = args.times
    quiet_ompl()
    with tempfile.TemporaryDirectory() as tmp:
        demo, _ = render_run(args.run_dir, seed=args.seed, demo=True, out=Path(tmp) / "demo.mp4", fps=FPS)
        swing, info = render_run(args.run_dir, seed=args.seed, out=Path(tmp) / "swing.mp4", fps=FPS)
        fps = float(info.split(" fps")[0].rsplit(" at ", 1)[1])  # the video's rate: the task's control rate at most
        rows = [
            (f"planner demo (seed {args.seed})", iio.imread(demo)),
            (f"seed {args.seed} after {info.split('iteration ')[1].split(';')[0]} updates", iio.imread(swing)),
        ]
    fig, axes = plt.subplots(2, len(times), figsize=(2.1 * len(times), 3.6), dpi=100)
    for r, (label, frames) in enumerate(rows):
        for c, t in enumerate(times):
            ax = axes[r, c]
            ax.imshow(frames[min(int(round(t * fps)), len(frames) - 1)])
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(f"t = {t} s", fontsize=9)
            if c == 0:
                ax.set_ylabel(label, fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out} ({info})")


if __name__ == "__main__":
    main()

"""Learning-curve plots (matplotlib is imported here only, never by the core modules)."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np


def object_axis(task: dict) -> tuple[str, float]:
    """Label and goal of the object panel, from a task's dict form (``TaskSpec.to_dict()``, or the
    ``experiment.task`` entry of a run's config.json)."""
    o = task["object"]
    if o.get("kind") == "free":
        axis = ", ".join(f"{v:g}" for v in o["axis"])
        return f"distance along ({axis}) at the end, m", float(o["goal"])
    return f"{o['joint']} at the end of the episode", float(o["goal"])


def save_figure(fig, *paths: str | Path) -> list[Path]:
    """Save ``fig`` to each path (the format from its suffix) atomically, then close it."""
    import matplotlib.pyplot as plt

    from planboot.io import atomic_path

    written = []
    for path in map(Path, paths):
        with atomic_path(path) as tmp:
            fig.savefig(tmp)
        written.append(path)
    plt.close(fig)
    return written


COLORS = {"planner": "tab:blue", "random": "tab:red", "demo": "tab:green"}


def mean_se(per_iteration: dict[int, dict[int, float]]):
    its = sorted(per_iteration)
    vals = [list(per_iteration[i].values()) for i in its]
    mean = np.array([np.mean(v) for v in vals])
    n = np.array([len(v) for v in vals])
    se = np.array([np.std(v, ddof=1) / np.sqrt(len(v)) if len(v) > 1 else 0.0 for v in vals])
    return its, mean, se, n


def curves(rows: Iterable[dict], path: str | Path, title: str | None = None,
           labels: dict[str, str] | None = None, object_label: str | None = None,
           goal: float | None = None) -> Path:
    """Normalised return vs iteration, mean ± standard error over seeds, one line per init
    (``labels`` names each init in the legend, e.g. ``{"planner": "planner → BC → DAPG"}``).

    With ``object_label`` (e.g. ``"ball's distance along +y (m)"``) a second panel shows where the
    object ended in each evaluation episode (``object_final``), mean ± s.e., with the ``goal`` line.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    data: dict[str, dict[int, dict[int, float]]] = {}
    obj: dict[str, dict[int, dict[int, float]]] = {}
    tasks = set()
    for r in rows:
        tasks.add(r["task"])
        data.setdefault(r["init"], {}).setdefault(r["iteration"], {})[r["seed"]] = r["normalized_return"]
        obj.setdefault(r["init"], {}).setdefault(r["iteration"], {})[r["seed"]] = r["object_final"]
    panels = [(data, "normalised return  1 - R / R_idle")]
    if object_label:
        panels.append((obj, object_label))
    fig, axes = plt.subplots(1, len(panels), figsize=(6 * len(panels), 4 + 0.4 * (len(panels) - 1)),
                             dpi=120, squeeze=False)
    for ax, (values, ylabel) in zip(axes[0], panels):
        for init in sorted(values):
            its, mean, se, n = mean_se(values[init])
            c = COLORS.get(init)
            ax.plot(its, mean, label=f"{(labels or {}).get(init, init)} (n={n.max()})", color=c)
            ax.fill_between(its, mean - se, mean + se, alpha=0.25, color=c)
        ax.set_xlabel("iteration (policy updates)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if object_label and goal is not None:
        axes[0][1].axhline(goal, color="0.4", ls="--", lw=1, label=f"goal q_O* = {goal:g}")
        axes[0][1].set_title("where the object ended, mean ± s.e.")
    axes[0][0].set_title(title or f"{', '.join(sorted(tasks))}: normalised return, mean ± s.e. over seeds")
    if object_label:  # one legend for both panels, below them, so that it hides no curve
        handles, names = axes[0][0].get_legend_handles_labels()
        h2, n2 = axes[0][1].get_legend_handles_labels()
        handles += [h for h, n in zip(h2, n2) if n not in names]
        names += [n for n in n2 if n not in names]
        fig.legend(handles, names, loc="lower center", ncol=len(names), frameon=False)
        fig.tight_layout(rect=(0, 0.07, 1, 1))
    else:
        axes[0][0].legend(loc="best")
        fig.tight_layout()
    return save_figure(fig, path)[0]

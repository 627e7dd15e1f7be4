"""Learning-curve plots (matplotlib is imported here only, never by the core modules)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planboot.experiments.stats import standard_error
from planboot.io import atomic_path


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

    written = []
    for path in map(Path, paths):
        with atomic_path(path) as tmp:
            fig.savefig(tmp)
        written.append(path)
    plt.close(fig)
    return written


# one colour per arm, the same in every figure; an arm not listed gets the next of SPARE_COLORS
COLORS = {
    "planner": "tab:blue",
    "random": "tab:red",
    "demo": "tab:green",
    "ppo": "tab:orange",
    "sac": "tab:purple",
    "bc-ppo": "tab:brown",
    "expert": "tab:olive",
}
SPARE_COLORS = ("tab:cyan", "tab:pink", "tab:gray")
SEED_ALPHA = 0.25  # the per-seed traces under each arm's mean ± s.e.


def colors_of(inits: Iterable[str]) -> dict[str, str]:
    """Each init's colour: :data:`COLORS`, then :data:`SPARE_COLORS` in the order the others come."""
    out, spare = {}, iter(SPARE_COLORS * 4)
    for init in inits:
        out[init] = COLORS.get(init) or next(spare, "black")
    return out


def mean_se(per_iteration: dict[int, dict[int, float]]):
    """``(iterations, mean, s.e., n)`` over seeds of ``{iteration: {seed: value}}`` (s.e.:
    ``stats.standard_error``)."""
    its = sorted(per_iteration)
    vals = [list(per_iteration[i].values()) for i in its]
    mean = np.array([np.mean(v) for v in vals])
    n = np.array([len(v) for v in vals])
    se = np.array([standard_error(v) for v in vals])
    return its, mean, se, n


@dataclass(frozen=True)
class ArmSeries:
    """One arm's curves over iterations, for plotting against environment samples.

    ``episodes`` is the mean over seeds of the ``episodes`` column (cumulative simulator episodes)
    at each iteration: arms spend different numbers of episodes per iteration, so each arm is drawn
    against its own. ``success`` is the fraction of seeds whose evaluation succeeded. ``seeds``
    holds each seed's own trace: ``{seed: (episodes, values)}``.
    """

    iterations: np.ndarray
    episodes: np.ndarray
    mean: np.ndarray
    se: np.ndarray
    n: np.ndarray
    success: np.ndarray
    seeds: dict[int, tuple[np.ndarray, np.ndarray]]


def arm_series(rows: Iterable[dict], value: str = "normalized_return") -> dict[str, ArmSeries]:
    """Per init (sorted), :class:`ArmSeries` of ``value`` (a results.csv column)."""
    by: dict[str, dict[int, dict[int, dict]]] = {}
    for r in rows:
        by.setdefault(r["init"], {}).setdefault(r["iteration"], {})[r["seed"]] = r
    out = {}
    for init, per_it in sorted(by.items()):
        its, mean, se, n = mean_se({i: {s: r[value] for s, r in v.items()} for i, v in per_it.items()})
        eps = np.array([np.mean([r["episodes"] for r in per_it[i].values()]) for i in its], dtype=float)
        ok = np.array([np.mean([float(r.get("success", False)) for r in per_it[i].values()]) for i in its])
        seeds: dict[int, tuple[list, list]] = {}
        for i in its:
            for seed, r in sorted(per_it[i].items()):
                seeds.setdefault(seed, ([], []))
                seeds[seed][0].append(float(r["episodes"]))
                seeds[seed][1].append(float(r[value]))
        out[init] = ArmSeries(
            np.array(its), eps, mean, se, n, ok, {s: (np.array(x), np.array(y)) for s, (x, y) in sorted(seeds.items())}
        )
    return out


def draw_arm(ax, s: ArmSeries, color, label: str) -> None:
    """One arm on ``ax`` against environment samples: each seed's trace thin and faint
    (alpha :data:`SEED_ALPHA`), the mean over seeds with a ± s.e. band; the legend entry is
    ``"label (n=N)"``, or, for an arm whose seeds stop at different iterations (a run in progress),
    ``"label (n=N, M at the last iteration)"``: the mean is over the seeds each iteration has."""
    for x, y in s.seeds.values():
        ax.plot(x, y, color=color, lw=0.7, alpha=SEED_ALPHA)
    n, last = int(s.n.max()), int(s.n[-1])
    ax.plot(
        s.episodes,
        s.mean,
        color=color,
        lw=1.8,
        label=f"{label} (n={n})"
        if last == n and int(s.n.min()) == n
        else f"{label} (n={n}, {last} at the last iteration)",
    )
    ax.fill_between(s.episodes, s.mean - s.se, s.mean + s.se, color=color, alpha=0.25, lw=0)


def draw_success(ax, s: ArmSeries, color) -> None:
    """The fraction of seeds whose evaluation succeeded, per iteration, against the arm's samples."""
    ax.plot(s.episodes, s.success, color=color, lw=1.5, marker=".", ms=4)


SAMPLES_LABEL = "environment samples (simulator episodes, mean over seeds)"


def samples_axes(ax, ax_success, steps_per_episode: int | None = None) -> None:
    """Label a return panel and the success panel under it (sharing its x-axis); with
    ``steps_per_episode`` (the task's fixed horizon) a top axis in thousands of env steps."""
    ax_success.set_xlabel(SAMPLES_LABEL)
    ax_success.set_ylabel("success rate")
    ax_success.set_ylim(-0.05, 1.05)
    ax_success.grid(alpha=0.3)
    ax.grid(alpha=0.3)
    ax.tick_params(labelbottom=False)
    if steps_per_episode:
        per = float(steps_per_episode)
        sec = ax.secondary_xaxis("top", functions=(lambda e, per=per: e * per / 1e3, lambda k, per=per: k * 1e3 / per))
        sec.set_xlabel(f"environment steps (thousands; {steps_per_episode} per episode)")


def make_curves(
    rows: Iterable[dict],
    title: str | None = None,
    labels: dict[str, str] | None = None,
    object_label: str | None = None,
    goal: float | None = None,
    steps_per_episode: int | None = None,
):
    """The figure of :func:`curves`, not yet saved."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(rows)
    tasks = sorted({r["task"] for r in rows})
    ret = arm_series(rows)
    colors = colors_of(ret)
    ncols = 2 if object_label else 1
    fig, axes = plt.subplots(
        2, ncols, figsize=(6 * ncols, 6), dpi=120, squeeze=False, sharex="col", gridspec_kw={"height_ratios": (3, 1.2)}
    )
    name = lambda init: (labels or {}).get(init, init)  # noqa: E731
    for init, s in ret.items():
        draw_arm(axes[0][0], s, colors[init], name(init))
        draw_success(axes[1][0], s, colors[init])
    axes[0][0].set_ylabel("normalised return  1 - R / R_idle")
    axes[0][0].set_title(
        title or f"{', '.join(tasks)}: normalised return, mean ± s.e. over seeds (thin: each seed)", fontsize=10
    )
    samples_axes(axes[0][0], axes[1][0], steps_per_episode)
    if object_label:
        for init, s in arm_series(rows, "object_final").items():
            draw_arm(axes[0][1], s, colors[init], name(init))
        if goal is not None:
            axes[0][1].axhline(goal, color="0.4", ls="--", lw=1, label=f"goal q_O* = {goal:g}")
        axes[0][1].set_ylabel(object_label)
        axes[0][1].set_title("where the object ended, mean ± s.e.", fontsize=10)
        axes[0][1].grid(alpha=0.3)
        axes[0][1].set_xlabel(SAMPLES_LABEL)
        axes[0][1].tick_params(labelbottom=True)
        # the slot under the object panel holds the legend of both panels, so that it hides no curve
        handles, names = axes[0][0].get_legend_handles_labels()
        h2, n2 = axes[0][1].get_legend_handles_labels()
        handles += [h for h, n in zip(h2, n2) if n not in names]
        names += [n for n in n2 if n not in names]
        axes[1][1].axis("off")
        axes[1][1].legend(handles, names, loc="center", frameon=False, fontsize=8)
    else:
        axes[0][0].legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def curves(
    rows: Iterable[dict],
    path: str | Path,
    title: str | None = None,
    labels: dict[str, str] | None = None,
    object_label: str | None = None,
    goal: float | None = None,
    steps_per_episode: int | None = None,
) -> Path:
    """A run's curves.png: normalised return against environment samples (each arm against its
    own mean ``episodes`` per iteration), mean ± standard error over seeds with each seed's trace
    thin beneath, one colour per init (``labels`` names each init in the legend, e.g.
    ``{"planner": "planner → BC → DAPG"}``, with its number of seeds n); under it the success rate
    (fraction of seeds whose evaluation succeeded) per iteration. ``steps_per_episode`` adds a
    top axis in environment steps.

    With ``object_label`` (e.g. ``"ball's distance along +y (m)"``) a second panel shows where the
    object ended in each evaluation episode (``object_final``), mean ± s.e., with the ``goal`` line.
    """
    return save_figure(make_curves(rows, title, labels, object_label, goal, steps_per_episode), path)[0]
